"""Label packs vs measurements files: random access to N frames' labels, and the bytes on disk.

    python bench/packs.py [--routes 60] [--frames 10000] [--seed 0]

One run measures both sides on the same synthetic PDM-Lite dataset (kept in bench/out/packs/):
- json.gz: per frame, gzip.open + json.load of its measurements file (what a loader does today);
- packs: per frame, datacur.packs.PackReader.labels(route, frame) (every packed column).
"new process" runs each side in a fresh interpreter (imports included, files in the OS cache);
"warm" repeats the same frames in the process that just read them. Prints times and ratios.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / "out" / "packs"


def prepare(routes: int, seed: int) -> tuple[Path, Path, Path]:
    from datacur.indexing import index_dataset
    from datacur.packs import PACK_SCHEMA_VERSION, export_packs
    from datacur.synth import synthesize

    data, manifest, packs = (
        OUT / f"data-{routes}-{seed}",
        OUT / f"m-{routes}-{seed}.parquet",
        OUT / f"packs-{routes}-{seed}",
    )
    if not data.is_dir():
        synthesize(data, routes=routes, seed=seed, sensors=())
    if not manifest.is_file():
        index_dataset([data], manifest)
    index = packs / "index.json"
    if not index.is_file() or json.loads(index.read_text()).get("datacur_packs") != PACK_SCHEMA_VERSION:
        export_packs(manifest, packs)  # new, or written with another pack layout
    return data, manifest, packs


def sample(manifest: Path, frames: int, seed: int) -> list[tuple[str, int, str]]:
    import polars as pl

    table = pl.read_parquet(manifest, columns=["route", "frame", "valid", "measurements_path"])
    valid = table.filter(pl.col("valid"))
    rows = valid.sample(frames, with_replacement=frames > valid.height, seed=seed).rows()
    return [(route, frame, path) for route, frame, _, path in rows]


def read_json(root: str, picks: list[list]) -> float:
    started = time.perf_counter()
    for _, _, path in picks:
        with gzip.open(os.path.join(root, path), "rt") as handle:
            json.load(handle)
    return time.perf_counter() - started


def read_packs(packs: str, picks: list[list]) -> float:
    from datacur.packs import PackReader

    started = time.perf_counter()
    reader = PackReader(packs)
    for route, frame, _ in picks:
        reader.labels(route, frame)
    return time.perf_counter() - started


def child(kind: str, source: str, picks_file: str, warm: bool) -> None:
    """In a fresh process: read the frames (twice when warm) and print the seconds as JSON."""
    picks = json.loads(Path(picks_file).read_text())
    if kind == "json":
        first = read_json(source, picks)
        second = read_json(source, picks) if warm else None
    else:
        from datacur.packs import PackReader

        reader_started = time.perf_counter()
        reader = PackReader(source)
        for route, frame, _ in picks:
            reader.labels(route, frame)
        first = time.perf_counter() - reader_started
        second = None
        if warm:
            started = time.perf_counter()
            for route, frame, _ in picks:
                reader.labels(route, frame)
            second = time.perf_counter() - started
    print(json.dumps({"first": first, "second": second}))


def fresh(kind: str, source: Path, picks_file: Path) -> tuple[float, float, float]:
    """(wall time of the whole fresh process, its first pass, its warm second pass)."""
    started = time.perf_counter()
    command = [sys.executable, __file__, "--child", kind, str(source), str(picks_file)]
    output = subprocess.run(command, check=True, capture_output=True, text=True).stdout
    wall = time.perf_counter() - started
    times = json.loads(output)
    return wall, times["first"], times["second"]


def folder_bytes(folder: Path, suffix: str) -> int:
    return sum(p.stat().st_size for p in folder.rglob(f"*{suffix}"))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--routes", type=int, default=60)
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(*args.child, warm=True)
        return
    data, manifest, packs = prepare(args.routes, args.seed)
    picks = sample(manifest, args.frames, args.seed)
    random.Random(args.seed).shuffle(picks)
    picks_file = OUT / "picks.json"
    picks_file.write_text(json.dumps(picks))
    read_json(str(data), picks[:200]), read_packs(str(packs), picks[:200])  # the OS file cache warmed
    json_wall, json_first, json_warm = fresh("json", data, picks_file)
    pack_wall, pack_first, pack_warm = fresh("packs", packs, picks_file)
    raw = folder_bytes(data, ".json.gz")
    measurements = sum(1 for _ in data.rglob("measurements/*.json.gz"))
    packed = folder_bytes(packs, ".h5")
    print(f"{len(picks):,} random frames of {measurements:,} ({args.routes} routes), labels per frame:")
    print(
        f"  new process (wall, incl. start-up): json.gz {json_wall:.2f} s, packs {pack_wall:.2f} s, ratio {json_wall / pack_wall:.1f}x"
    )
    print(
        f"  new process (reads only):           json.gz {json_first:.2f} s, packs {pack_first:.2f} s, ratio {json_first / pack_first:.1f}x"
    )
    print(
        f"  warm (same frames again):           json.gz {json_warm:.2f} s, packs {pack_warm:.2f} s, ratio {json_warm / pack_warm:.1f}x"
    )
    print(
        f"  per frame: json.gz {1e6 * json_first / len(picks):.0f} us, packs {1e6 * pack_first / len(picks):.0f} us (first pass)"
    )
    print(
        f"size: measurements .json.gz {raw / 1e6:.1f} MB, packs {packed / 1e6:.1f} MB, ratio {raw / packed:.1f}x"
    )


if __name__ == "__main__":
    main()
