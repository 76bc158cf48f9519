"""Re-index benchmark: `datacur index` onto its own manifest, against a full index in the same run.

Rows: nothing changed (the manifest is not rewritten), and one route changed (one frame file added:
one route read, the others copied from the previous manifest). Each is the `datacur index` CLI in a
fresh process, as a user runs it; the ratio to the full index is what to compare. Usage:
    python bench/reindex.py [--frames 50000] [--repeat 3]
The dataset is bench/run.py's (kept in bench/out/). Its folders must be settled (datacur trusts a
route's folder stats once they are SETTLE_SECONDS old: datacur/scanners/fingerprints.py), so a
freshly synthesized set is waited for.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from run import OUT, bench_arguments, make_dataset, warm

from datacur.manifest import read_metadata
from datacur.scanners.fingerprints import SETTLE_SECONDS


def index(root: Path, output: Path) -> tuple[float, str]:
    """Seconds of a `datacur index` run and its summary line."""
    started = time.perf_counter()
    command = [sys.executable, "-m", "datacur", "index", str(root), "-o", str(output)]
    done = subprocess.run(command, check=True, capture_output=True, text=True)
    return time.perf_counter() - started, done.stdout.strip()


def settle(root: Path) -> None:
    """Wait until every folder of `root` is SETTLE_SECONDS old (datacur then trusts its stats)."""
    newest = max(os.stat(folder).st_mtime for folder, _, _ in os.walk(root))
    wait = newest + SETTLE_SECONDS + 1 - time.time()
    if wait > 0:
        print(f"waiting {wait:.0f} s for the fresh dataset to settle ...", flush=True)
        time.sleep(wait)


def main() -> None:
    args = bench_arguments(__doc__)
    OUT.mkdir(exist_ok=True)
    root = make_dataset(args.frames)
    warm(root)
    output = OUT / "reindex.parquet"
    route = next(p.parent for p in sorted(root.rglob("measurements")))
    full, unchanged, one_route = [], [], []
    for repeat in range(args.repeat):  # interleaved, so drifting machine load hits all alike
        settle(root)  # the previous repeat's change: a fresh route is read once more when settled
        output.unlink(missing_ok=True)
        full.append(index(root, output)[0])
        recorded = {r["route"]: r["fingerprint"] for r in read_metadata(output)["routes"]}
        before = os.stat(output)
        seconds, line = index(root, output)
        unchanged.append(seconds)
        after = os.stat(output)
        if (before.st_ino, before.st_mtime_ns) != (after.st_ino, after.st_mtime_ns):
            changed = [r for r in read_metadata(output)["routes"] if recorded[r["route"]] != r["fingerprint"]]
            raise AssertionError(
                f"rewritten: {line}; {[(r['route'], recorded[r['route']]) for r in changed]}"
            )
        extra = route / "rgb" / f"{90_000 + repeat}.jpg"  # a new frame file: the route changed
        extra.write_bytes(b"\xff\xd8\xff")
        seconds, line = index(root, output)
        assert "(1 read, " in line, line
        one_route.append(seconds)
        extra.unlink()
    base = statistics.median(full)
    print(f"re-index, {args.frames:,} frames ({os.cpu_count()} cores), median of {args.repeat}:")
    print(f"  full index (no manifest yet):          {base:6.2f} s")
    for name, times in [("nothing changed (not rewritten)", unchanged), ("one route changed", one_route)]:
        ours = statistics.median(times)
        print(f"  {name + ':':38s} {ours:6.2f} s  = {ours / base:.0%} of the full index")


if __name__ == "__main__":
    main()
