"""Memory of forked DataLoader-style readers over a 1M-row manifest: ManifestDataset vs per-row lists.

A torch DataLoader with workers forks the process; each worker reads its share of the items. A
dataset that holds one Python object per row has the objects' reference counts written on every
access, so each worker copies the pages it touches (pytorch/pytorch#13246). This benchmark forks
READERS processes (plain os.fork, no torch needed), each reading a random 1/READERS share of the
rows, and reports per reader: RSS (which counts shared pages too), USS (private pages: what the
reader really added) and the sum of PSS over parent + readers (the machine's real cost).

    python bench/training_memory.py [--rows 1000000] [--readers 8] [--baseline]

--baseline also runs the same readers over a naive dataset (lists of path strings and label tuples,
what a hand-written loader keeps). docs/training.md records a run.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import polars as pl

FRAMES_PER_ROUTE = 200


def make_manifest(rows: int, folder: Path) -> Path:
    """A manifest of `rows` rows with the label and path columns of PDM-Lite (no files on disk)."""
    from datacur.manifest import new_metadata, write_manifest

    rng = np.random.default_rng(0)
    index = np.arange(rows)
    frame = index % FRAMES_PER_ROUTE
    route = index // FRAMES_PER_ROUTE
    points = rng.normal(size=(rows, 10, 2)) * 10
    table = pl.DataFrame(
        {
            "root": pl.repeat("/data/pdm_lite", rows, eager=True),
            "route_number": route,
            "frame": frame.astype(np.int32),
            "valid": np.ones(rows, dtype=bool),
            "speed": rng.random(rows) * 15,
            "target_speed": rng.choice([0.0, 4.0, 8.0, 10.0, 13.9], rows),
            "brake": rng.random(rows) < 0.4,
            "steer": rng.normal(size=rows) * 0.1,
            "throttle": rng.random(rows),
            "command": rng.integers(1, 7, rows).astype(np.int32),
            "checkpoints": pl.Series(points, dtype=pl.Array(pl.Float64, (10, 2))),
        }
    ).with_columns(pl.col("checkpoints").arr.to_list())
    route_name = pl.format(
        "Scenario{}/Town12_Rep0_{}_route{}",
        pl.col("route_number") % 40,
        pl.col("route_number"),
        pl.col("route_number"),
    )
    frame_name = pl.col("frame").cast(pl.String).str.zfill(4)
    table = (
        table.with_columns(route=route_name)
        .with_columns(
            measurements_path=pl.format("{}/measurements/{}.json.gz", pl.col("route"), frame_name),
            rgb_path=pl.format("{}/rgb/{}.jpg", pl.col("route"), frame_name),
            lidar_path=pl.format("{}/lidar/{}.laz", pl.col("route"), frame_name),
        )
        .drop("route_number")
    )
    path = folder / "million.parquet"
    write_manifest(table, path, new_metadata("pdm-lite", ["/data/pdm_lite"], 4.0, [], []))
    return path


class ListDataset:
    """The naive layout: Python lists with one str / tuple per row (what per-row objects cost)."""

    def __init__(self, path: Path):
        frame = pl.read_parquet(path)
        root = frame["root"][0]
        self.routes = frame["route"].to_list()
        self.frames = frame["frame"].to_list()
        self.paths = [
            [f"{root}/{p}" for p in frame[name].to_list()]
            for name in ("measurements_path", "rgb_path", "lidar_path")
        ]
        self.labels = list(
            zip(
                frame["speed"].to_list(),
                frame["target_speed"].to_list(),
                frame["brake"].to_list(),
                strict=True,
            )
        )
        self.checkpoints = frame["checkpoints"].to_list()

    def __len__(self) -> int:
        return len(self.routes)

    def __getitem__(self, i: int) -> dict:
        return {
            "route": self.routes[i],
            "frame": self.frames[i],
            "paths": [column[i] for column in self.paths],
            "labels": self.labels[i],
            "checkpoints": np.asarray(self.checkpoints[i], dtype=np.float32),
        }


def memory(pid: int | str = "self") -> dict[str, int]:
    """RSS, USS (private) and PSS in bytes from /proc (Linux)."""
    values = {}
    with open(f"/proc/{pid}/smaps_rollup") as handle:
        for line in handle:
            parts = line.split()
            if parts[0] in ("Rss:", "Pss:", "Private_Clean:", "Private_Dirty:"):
                values[parts[0][:-1]] = int(parts[1]) * 1024
    return {
        "rss": values["Rss"],
        "uss": values["Private_Clean"] + values["Private_Dirty"],
        "pss": values["Pss"],
    }


def run_readers(dataset, readers: int) -> dict:
    """Fork `readers` processes; each reads its share of the rows in random order, reports its memory."""
    gc.collect()
    gc.freeze()  # as torch's workers would see it: the parent's objects are old, not collected in the child
    order = np.random.default_rng(1).permutation(len(dataset))
    shares = np.array_split(order, readers)
    pipes, pids = [], []
    for share in shares:
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the reader
            os.close(read)
            started = time.perf_counter()
            for i in share.tolist():
                dataset[i]
            seconds = time.perf_counter() - started
            m = memory()
            os.write(write, f"{m['rss']} {m['uss']} {m['pss']} {seconds}".encode())
            os.close(write)
            time.sleep(600)  # until the parent has measured everyone's PSS and kills it
            os._exit(0)
        os.close(write)
        pipes.append(read)
        pids.append(pid)
    results = []
    for read in pipes:
        data = b""
        while chunk := os.read(read, 256):
            data += chunk
        os.close(read)
        rss, uss, pss, seconds = data.split()
        results.append((int(rss), int(uss), int(pss), float(seconds)))
    total_pss = memory()["pss"] + sum(memory(pid)["pss"] for pid in pids)
    for pid in pids:
        os.kill(pid, 9)
        os.waitpid(pid, 0)
    gc.unfreeze()
    return {"readers": results, "total_pss": total_pss, "parent": memory()}


def report(name: str, build_seconds: float, size: str, outcome: dict) -> None:
    mb = 1 / 2**20
    readers = outcome["readers"]
    rss = [r[0] * mb for r in readers]
    uss = [r[1] * mb for r in readers]
    print(f"{name}: built in {build_seconds:.1f} s, {size}")
    print(
        f"  per reader: RSS {np.mean(rss):,.0f} MB (max {max(rss):,.0f}), private (USS) {np.mean(uss):,.0f} MB "
        f"(max {max(uss):,.0f}); all readers done in {max(r[3] for r in readers):.1f} s"
    )
    print(f"  parent + {len(readers)} readers, sum of PSS: {outcome['total_pss'] * mb:,.0f} MB")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--readers", type=int, default=8)
    parser.add_argument("--baseline", action="store_true", help="also measure the per-row-lists dataset")
    args = parser.parse_args(argv)
    from datacur.training import ManifestDataset

    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        path = make_manifest(args.rows, Path(folder))
        print(
            f"{args.rows:,}-row manifest written in {time.perf_counter() - started:.1f} s; {args.readers} readers"
        )
        candidates = [("ManifestDataset", lambda: ManifestDataset(path))]
        if args.baseline:
            candidates.append(("per-row lists (baseline)", lambda: ListDataset(path)))
        for name, build in candidates:
            gc.collect()
            started = time.perf_counter()
            dataset = build()
            seconds = time.perf_counter() - started
            size = (
                f"{dataset.nbytes / 2**20:,.0f} MB of numpy buffers"
                if hasattr(dataset, "nbytes")
                else "lists"
            )
            report(name, seconds, size, run_readers(dataset, args.readers))
            del dataset
    return 0


if __name__ == "__main__":
    sys.exit(main())
