"""Benchmarks (`make bench`): datacur against the baseline a user would write, timed in the same run.

Absolute times on shared machines are noisy; the ratios are what to compare. Usage:
    python bench/run.py [--frames 50000] [--repeat 3]
The synthetic dataset is kept in bench/out/ between runs (`make clean` removes it).
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"
FRAMES_PER_ROUTE = 200


def baseline_index(root: Path, output: Path) -> int:
    """The hand-written indexer: walk, gzip.open + json.load per file, one process, pandas, to_parquet."""
    rows = []
    for folder, _, files in os.walk(root):
        if os.path.basename(folder) != "measurements":
            continue
        route = os.path.relpath(os.path.dirname(folder), root)
        for name in sorted(files):
            if not name.endswith(".json.gz"):
                continue
            try:
                with gzip.open(os.path.join(folder, name), "rt") as handle:
                    measurements = json.load(handle)
            except (OSError, EOFError, ValueError):
                continue
            rows.append({"route_folder": route, "frame": int(name.split(".")[0]), **measurements})
    pd.DataFrame(rows).to_parquet(output)
    return len(rows)


def datacur_index(root: Path, output: Path) -> int:
    """`datacur index` as a user runs it: a fresh process, all cores."""
    command = [sys.executable, "-m", "datacur", "index", str(root), "-o", str(output), "--quiet"]
    subprocess.run(command, check=True)
    import pyarrow.parquet as pq

    return pq.read_metadata(output).num_rows


def timed(function, *args) -> tuple[float, int]:
    started = time.perf_counter()
    rows = function(*args)
    return time.perf_counter() - started, rows


def make_dataset(frames: int) -> Path:
    from datacur.synth import synthesize

    root = OUT / f"data-{frames}"
    stamp = root / ".complete"
    if not stamp.exists():
        shutil.rmtree(root, ignore_errors=True)
        routes = max(1, frames // FRAMES_PER_ROUTE)
        print(f"synthesizing {routes} routes x {FRAMES_PER_ROUTE} frames into {root} ...", flush=True)
        synthesize(root, routes=routes, seed=0, faults=False, frames=(FRAMES_PER_ROUTE, FRAMES_PER_ROUTE))
        stamp.touch()
    return root


def warm(root: Path) -> None:
    """Read every measurements file once so that both contenders start with a warm page cache."""
    for folder, _, files in os.walk(root):
        if os.path.basename(folder) == "measurements":
            for name in files:
                Path(folder, name).read_bytes()


def bench_index(frames: int, repeat: int) -> None:
    root = make_dataset(frames)
    warm(root)
    base_times, ours_times = [], []
    for _ in range(repeat):  # interleaved, so drifting machine load hits both alike
        base_seconds, base_rows = timed(baseline_index, root, OUT / "baseline.parquet")
        ours_seconds, ours_rows = timed(datacur_index, root, OUT / "datacur.parquet")
        (OUT / "datacur.parquet").unlink()  # no incremental reuse between repeats
        base_times.append(base_seconds)
        ours_times.append(ours_seconds)
    base, ours = statistics.median(base_times), statistics.median(ours_times)
    print(f"index, {frames:,} frames ({os.cpu_count()} cores), median of {repeat}:")
    print(f"  baseline (gzip+json+pandas, 1 process): {base:6.2f} s  ({base_rows:,} rows)")
    print(f"  datacur index (all cores):              {ours:6.2f} s  ({ours_rows:,} rows)")
    print(f"  speed-up: {base / ours:.1f}x")


def baseline_label_change(frame) -> int:
    """The paper's label-change rule as a lab would script it: pandas rows, a Python loop per frame."""
    import math

    table = frame.to_pandas()
    changes = 0
    previous = {}
    for route, number, valid, target, brake, points in zip(
        table["route"],
        table["frame"],
        table["valid"],
        table["target_speed"],
        table["brake"],
        table["checkpoints"],
        strict=True,
    ):
        if not valid:
            continue
        points = list(points)[:10]
        points += [points[-1]] * (10 - len(points))
        label = (0.0 if brake else target, [math.degrees(math.atan2(p[1], p[0])) for p in points])
        before = previous.get((route, number - 1))
        if (
            before is None
            or abs(label[0] - before[0]) > 0.1
            or max(abs((a - b + 180) % 360 - 180) for a, b in zip(label[1], before[1], strict=True)) > 0.5
        ):
            changes += 1
        previous[(route, number)] = label
    return changes


def million_rows(frames: int) -> Path:
    """A ~1M-row manifest: the bench dataset's index repeated with renamed routes (real synthetic labels)."""
    import polars as pl

    from datacur.manifest import read_metadata, write_manifest

    path = OUT / "million.parquet"
    if path.exists():
        return path
    source = OUT / "index.parquet"
    datacur_index(make_dataset(frames), source)
    base = pl.read_parquet(source)
    copies = max(1, 1_000_000 // base.height)
    big = pl.concat([base.with_columns(pl.col("route") + f"_copy{k}") for k in range(copies)])
    write_manifest(big, path, read_metadata(source))
    return path


def bench_pipeline(frames: int) -> None:
    import polars as pl

    from datacur.filters.label_change import label_change_mask

    path = million_rows(frames)
    rows = pl.scan_parquet(path).select(pl.len()).collect().item()
    print(f"filter / weights / report on {rows:,} rows (datacur CLI, one run each):")
    for name, args in [
        ("filter (paper recipe)", ["filter", str(path), "-o", str(OUT / "million.filtered.parquet")]),
        ("weights", ["weights", str(OUT / "million.filtered.parquet"), "-o", str(OUT / "weights.json")]),
        (
            "report --compare",
            [
                "report",
                str(path),
                "--compare",
                str(OUT / "million.filtered.parquet"),
                "-o",
                str(OUT / "report.html"),
            ],
        ),
    ]:
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "datacur", *args], check=True, stdout=subprocess.DEVNULL)
        print(f"  datacur {name:24s} {time.perf_counter() - started:6.2f} s")
    sample = pl.read_parquet(path).head(100_000)
    base_seconds, base_changes = timed(baseline_label_change, sample)
    ours_seconds, ours_mask = timed(label_change_mask, sample)
    assert base_changes == int(ours_mask.sum()), (base_changes, int(ours_mask.sum()))
    print(
        f"label-change rule on {sample.height:,} rows: per-row Python baseline {base_seconds:.2f} s, "
        f"label_change_mask {ours_seconds:.3f} s, speed-up {base_seconds / ours_seconds:.0f}x "
        f"(same {base_changes:,} label changes)"
    )


def bench_arguments(doc: str | None) -> argparse.Namespace:
    """The options every benchmark takes: --frames (dataset size) and --repeat (interleaved runs)."""
    parser = argparse.ArgumentParser(description=(doc or "").splitlines()[0])
    parser.add_argument("--frames", type=int, default=50_000)
    parser.add_argument("--repeat", type=int, default=3)
    return parser.parse_args()


def main() -> None:
    args = bench_arguments(__doc__)
    OUT.mkdir(exist_ok=True)
    bench_index(args.frames, args.repeat)
    bench_pipeline(args.frames)


if __name__ == "__main__":
    main()
