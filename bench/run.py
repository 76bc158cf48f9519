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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=50_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    OUT.mkdir(exist_ok=True)
    bench_index(args.frames, args.repeat)


if __name__ == "__main__":
    main()
