"""Where the time of `datacur index` and `datacur filter` goes: a sampling profile of the whole command.

Runs the command under py-spy (`pip install py-spy`; not a datacur dependency) with its worker
processes (`--subprocesses`), and prints the share of samples per process kind and per function
(self time: the function on top of the stack; inclusive time: the function anywhere on it).
Usage:
    python bench/profile.py index  ROOT             # e.g. bench/out/data-50000
    python bench/profile.py filter MANIFEST         # e.g. bench/out/million.parquet
The outputs go to bench/out/profile/ and are removed afterwards; the raw samples (collapsed stacks,
flamegraph.pl input) stay in bench/out/profile/<command>.txt.
"""

from __future__ import annotations

import argparse
import collections
import re
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / "out" / "profile"
LINE = re.compile(r":\d+\)")  # py-spy frames are "function (file:line)"; lines are merged


def record(command: str, target: str, rate: int) -> Path:
    py_spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    if not Path(py_spy).exists():
        raise SystemExit("py-spy is not installed: pip install py-spy")
    OUT.mkdir(parents=True, exist_ok=True)
    output = OUT / f"{command}.parquet"
    output.unlink(missing_ok=True)
    samples = OUT / f"{command}.txt"
    datacur = [sys.executable, "-m", "datacur", command, target, "-o", str(output)]
    subprocess.run(
        [py_spy, "record", "--subprocesses", "--rate", str(rate), "--format", "raw", "-o", str(samples)]
        + ["--", *datacur, *(["-q"] if command == "index" else [])],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    output.unlink(missing_ok=True)
    return samples


def summarize(samples: Path, top: int) -> None:
    total = 0
    by_process: collections.Counter[str] = collections.Counter()
    own: collections.Counter[str] = collections.Counter()
    inclusive: collections.Counter[str] = collections.Counter()
    for line in samples.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        n = int(count)
        total += n
        frames = [LINE.sub(")", frame) for frame in stack.split(";")]
        by_process["worker" if "spawn_main" in stack else "main"] += n
        own[frames[-1]] += n
        for frame in set(frames[1:]):
            inclusive[frame] += n
    print(f"{total:,} samples")
    for kind, n in by_process.most_common():
        print(f"  {100 * n / total:5.1f}%  {kind} process(es)")
    print("self time (the function on top of the stack):")
    for frame, n in own.most_common(top):
        print(f"  {100 * n / total:5.1f}%  {frame[:110]}")
    print("inclusive time, datacur functions:")
    for frame, n in [item for item in inclusive.most_common() if "datacur/" in item[0]][:top]:
        print(f"  {100 * n / total:5.1f}%  {frame[:110]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("command", choices=["index", "filter"])
    parser.add_argument("target", help="dataset root (index) or manifest (filter)")
    parser.add_argument("--rate", type=int, default=200, help="samples per second")
    parser.add_argument("--top", type=int, default=20)
    args = parser.parse_args()
    summarize(record(args.command, args.target, args.rate), args.top)


if __name__ == "__main__":
    main()
