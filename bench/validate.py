"""Benchmark `datacur validate` against the loop a user would write, timed in the same run.

The baseline: one process walks the dataset (os.walk), opens every file, reads its first 8 bytes
and compares them with the magic bytes of its suffix. datacur: `datacur validate MANIFEST` as a
user runs it (a fresh process, all cores), which also checks the manifest contract and the
routes. Also timed once each: `validate ROOT` (indexes into a temporary manifest first) and
`validate MANIFEST --deep`. Usage:
    python bench/validate.py [--frames 50000] [--repeat 3]
The dataset is bench/run.py's (every sensor folder), kept in bench/out/ between runs.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from run import OUT, bench_arguments, make_dataset, timed

MAGIC = {".jpg": b"\xff\xd8\xff", ".png": b"\x89PNG\r\n\x1a\n", ".laz": b"LASF", ".gz": b"\x1f\x8b"}


def baseline_validate(root: Path) -> int:
    """The hand-written check: walk, open every file, read 8 bytes, compare the magic; one process."""
    files = problems = 0
    for folder, _, names in os.walk(root):
        for name in names:
            if name.startswith("."):
                continue
            with open(os.path.join(folder, name), "rb") as handle:
                head = handle.read(8)
            files += 1
            magic = MAGIC.get(os.path.splitext(name)[1])
            problems += not head or (magic is not None and not head.startswith(magic))
    return files


def datacur_validate(source: Path, *flags: str) -> int:
    """`datacur validate` in a fresh process, all cores; the number of files it checked."""
    command = [sys.executable, "-m", "datacur", "validate", str(source), "--json", *flags]
    output = subprocess.run(command, check=True, capture_output=True, text=True).stdout
    import json

    return int(json.loads(output)["files"])


def main() -> None:
    args = bench_arguments(__doc__)
    OUT.mkdir(exist_ok=True)
    root = make_dataset(args.frames)
    manifest = OUT / f"validate-{args.frames}.parquet"
    if not manifest.exists():
        subprocess.run(
            [sys.executable, "-m", "datacur", "index", str(root), "-o", str(manifest), "-q"], check=True
        )
    baseline_validate(root)  # warm the page cache for both contenders
    base_times, ours_times = [], []
    for _ in range(args.repeat):  # interleaved, so drifting machine load hits both alike
        base_seconds, base_files = timed(baseline_validate, root)
        ours_seconds, ours_files = timed(datacur_validate, manifest)
        base_times.append(base_seconds)
        ours_times.append(ours_seconds)
    base, ours = statistics.median(base_times), statistics.median(ours_times)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"validate, {args.frames:,} frames ({cores} cores), median of {args.repeat}:")
    print(f"  baseline (walk, open + read 8 bytes, 1 process): {base:6.2f} s  ({base_files:,} files)")
    print(f"  datacur validate MANIFEST (all cores):           {ours:6.2f} s  ({ours_files:,} files)")
    print(f"  speed-up: {base / ours:.2f}x")
    for label, source, flags in (
        ("datacur validate ROOT (indexes first)", root, ()),
        ("datacur validate MANIFEST --deep", manifest, ("--deep",)),
    ):
        started = time.perf_counter()
        files = datacur_validate(source, *flags)
        seconds = time.perf_counter() - started
        print(f"  {label + ':':48s} {seconds:6.2f} s  ({files:,} files, {base / seconds:.2f}x the baseline)")


if __name__ == "__main__":
    main()
