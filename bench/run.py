"""Benchmarks (`make bench`): datacur against its yardsticks (issue 13), each timed in the same run.

Rows (docs/performance.md, "How to run the issue-13 benchmarks"):
  index    `datacur index` vs the read floor (read + gunzip every measurements file on all cores),
           the floor with the boxes files the index reads, and what decoding those files costs,
           and vs the hand-written one-process baseline (gzip + json + pandas); its max RSS
  filter   `datacur filter` on a 1M-row manifest vs the IO floor (pyarrow read + write of as many
           rows) and vs a per-row Python loop deciding the same rows; its max RSS
  pipeline `weights` and `report --compare` on the filtered 1M rows, the label-change rule per row
  short    `datacur index` vs the read floor on 5,000 short routes (10-30 frames, with faults):
           where the per-route costs weigh most (docs/performance.md, "Many short routes")
Every contender is a whole command in a fresh process (bench/yardsticks.py holds the yardsticks),
runs are interleaved and the median is printed. Absolute times on shared machines are noisy; the
ratios are what to compare. Usage:
    python bench/run.py [--frames 50000|500000] [--repeat 3] [--no-baseline] [--only index,filter,pipeline,short]
                        [--rss-1m]
The synthetic datasets are kept in bench/out/ between runs (`make clean` removes them).
"""

from __future__ import annotations

import argparse
import contextlib
import gzip
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"
YARDSTICKS = HERE / "yardsticks.py"
FRAMES_PER_ROUTE = 200
#: Dataset shapes other than frames // FRAMES_PER_ROUTE routes x FRAMES_PER_ROUTE frames.
SHAPES = {500_000: (2_000, 250)}
#: The 1M-row manifest of the filter rows is built from this dataset, whatever --frames says.
FILTER_SOURCE_FRAMES = 50_000
#: Above this many frames the one-process baseline runs once, not --repeat times (it takes minutes).
BASELINE_REPEAT_FRAMES = 100_000
GROUPS = ("index", "filter", "pipeline", "short")
#: The many-short-routes set of the `short` row: routes, frames per route (uniform), seed.
SHORT_ROUTES, SHORT_FRAMES, SHORT_SEED = 5_000, (10, 30), 3
#: GNU time, for the max resident set size of a command (else a getrusage wrapper, see measure()).
GNU_TIME = "/usr/bin/time"
#: Runs a command and writes its children's max RSS (KiB) to the file named first, like `time -f %M -o`.
RUSAGE_WRAPPER = (
    "import resource, subprocess, sys\n"
    "code = subprocess.call(sys.argv[2:])\n"
    "open(sys.argv[1], 'w').write(str(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss))\n"
    "sys.exit(code)\n"
)


class DatasetNotReady(SystemExit):
    """A bench dataset folder without its `.complete` stamp: another process is still writing it."""


def baseline_index(root: Path, output: Path) -> int:
    """The hand-written indexer: walk, gzip.open + json.load per file, one process, pandas, to_parquet."""
    import pandas as pd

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
    return parquet_rows(output)


def parquet_rows(path: Path) -> int:
    import pyarrow.parquet as pq

    return int(pq.read_metadata(path).num_rows)


def timed(function, *args) -> tuple[float, int]:
    started = time.perf_counter()
    rows = function(*args)
    return time.perf_counter() - started, rows


@dataclass
class Run:
    """One command's wall time, max resident set size (MB) and standard output."""

    seconds: float
    rss_mb: float
    stdout: str


def measure(command: Sequence[str | os.PathLike[str]]) -> Run:
    """Run `command` in a fresh process; wall seconds, max RSS of its largest process (the main
    one or any worker: GNU time's %M, or getrusage(RUSAGE_CHILDREN) in a wrapper process when
    /usr/bin/time is missing) and its stdout. CalledProcessError (with its stderr shown) on failure."""
    with tempfile.NamedTemporaryFile("r", suffix=".rss") as rss:
        if os.access(GNU_TIME, os.X_OK):
            wrapper = [GNU_TIME, "-f", "%M", "-o", rss.name]
        else:
            wrapper = [sys.executable, "-c", RUSAGE_WRAPPER, rss.name]
        started = time.perf_counter()
        done = subprocess.run([*wrapper, *map(str, command)], capture_output=True, text=True)
        seconds = time.perf_counter() - started
        if done.returncode:
            sys.stderr.write(done.stderr)
            raise subprocess.CalledProcessError(done.returncode, command, done.stdout, done.stderr)
        kib = int(rss.read().split()[-1])
    return Run(seconds, kib / 1024, done.stdout)


def dataset_shape(frames: int) -> tuple[int, int]:
    """(routes, frames per route) of the bench dataset of `frames` frames."""
    return SHAPES.get(frames, (max(1, frames // FRAMES_PER_ROUTE), FRAMES_PER_ROUTE))


def make_dataset(frames: int) -> Path:
    """bench/out/data-<frames>, synthesized (no faults) unless it exists with its `.complete` stamp."""
    routes, per_route = dataset_shape(frames)
    return synthesized(
        OUT / f"data-{frames}",
        f"{routes:,} routes x {per_route} frames",
        routes=routes,
        seed=0,
        faults=False,
        frames=(per_route, per_route),
    )


def make_short_dataset() -> Path:
    """bench/out/short-5000: SHORT_ROUTES routes of SHORT_FRAMES frames, with faults, as
    `datacur synth ROOT --routes 5000 --frames 10 30 --seed 3` writes it (~1.2M files, ~95 s)."""
    return synthesized(
        OUT / f"short-{SHORT_ROUTES}",
        f"{SHORT_ROUTES:,} short routes",
        routes=SHORT_ROUTES,
        seed=SHORT_SEED,
        faults=True,
        frames=SHORT_FRAMES,
    )


def synthesized(root: Path, what: str, routes: int, **options: Any) -> Path:
    """`root`, synthesized (`routes` routes, datacur.synth.synthesize's `options`) unless it exists
    with its `.complete` stamp.

    DatasetNotReady when the folder exists without the stamp: a synth is still writing it (or was
    interrupted: then remove the folder), so it is never synthesized over.
    """
    from datacur.synth import synthesize

    stamp = root / ".complete"
    if not stamp.exists():
        if root.exists():
            written = sum(len(os.listdir(s)) for s in root.iterdir() if s.is_dir())
            raise DatasetNotReady(
                f"{root} is still being written ({written:,} of {routes:,} route folders so far, no "
                ".complete stamp yet); wait for it, or remove the folder if no synth is running"
            )
        print(f"synthesizing {what} into {root} ...", flush=True)
        synthesize(root, routes=routes, **options)
        stamp.touch()
    return root


def warm(root: Path) -> None:
    """Read every measurements file once so that both contenders start with a warm page cache."""
    for folder, _, files in os.walk(root):
        if os.path.basename(folder) == "measurements":
            for name in files:
                Path(folder, name).read_bytes()


def median(runs: list[Run]) -> float:
    return statistics.median(run.seconds for run in runs)


def paired(runs: list[Run], yardsticks: list[Run], digits: int = 2) -> str:
    """The median of the ratios of the runs made side by side (run k of each), and their range:
    steadier than the ratio of the medians when the machine's speed drifts during the bench."""
    ratios = sorted(a.seconds / b.seconds for a, b in zip(runs, yardsticks, strict=True))
    spread = f", {ratios[0]:.{digits}f}-{ratios[-1]:.{digits}f}" if len(ratios) > 1 else ""
    return f"paired runs: {statistics.median(ratios):.{digits}f}x{spread}"


def goal(met: bool) -> str:
    return "met" if met else "NOT met"


def index_runs(root: Path, repeat: int, base_runs: int = 0) -> IndexRuns:
    """The runs of the read floor, of the floor with the boxes files the index reads and of
    `datacur index` on `root`, interleaved, after one untimed run of the floor and the index; the
    baseline's times (in the first `base_runs` rounds)."""
    warm(root)
    output = OUT / "datacur.parquet"
    floors, ours, base_times = [], [], []
    # One untimed run of each first: the index also lists every sensor folder, stats some of their
    # files and reads the boxes files, which `warm` leaves alone (after other disk work, a first 500k
    # index run measured 28.2 s against 17.5 s warm).
    measure([sys.executable, YARDSTICKS, "read-floor", root])
    output.unlink(missing_ok=True)
    measure([sys.executable, "-m", "datacur", "index", root, "-o", output, "-q"])
    boxes = boxes_listing(output, OUT / f"{root.name}.boxes.json")
    with_boxes = []
    for run in range(repeat):  # interleaved, so drifting machine load hits all alike
        floors.append(measure([sys.executable, YARDSTICKS, "read-floor", root]))
        with_boxes.append(measure([sys.executable, YARDSTICKS, "read-floor", root, boxes]))
        output.unlink(missing_ok=True)  # no incremental reuse between repeats
        ours.append(measure([sys.executable, "-m", "datacur", "index", root, "-o", output, "-q"]))
        if run < base_runs:
            base_seconds, _ = timed(baseline_index, root, OUT / "baseline.parquet")
            base_times.append(base_seconds)
    return IndexRuns(floors, with_boxes, ours, base_times, output, boxes)


@dataclass
class IndexRuns:
    """index_runs' results: the runs of the read floor, of the floor with the boxes files the index
    reads, of `datacur index`, the baseline's times, the index's output and the boxes listing."""

    floors: list[Run]
    with_boxes: list[Run]
    ours: list[Run]
    base_times: list[float]
    output: Path
    boxes: Path


def boxes_listing(manifest: Path, listing: Path) -> Path:
    """Write {measurements folder: [boxes file, ...]} of the frames whose boxes file the index read
    (a reaction to an object id of a kind with LiDAR points, and a boxes file: the scanner's rule,
    datacur.scanners.pdm_lite_scan._reactions) to `listing`; returns it."""
    import polars as pl

    from datacur.scanners.pdm_lite_scan import REACTION_POINT_KINDS

    rows = pl.read_parquet(
        manifest, columns=["root", "route", "reaction_kind", "reaction_object_id", "boxes_path"]
    ).filter(
        pl.col("reaction_object_id").is_not_null()
        & pl.col("reaction_kind").is_in(sorted(REACTION_POINT_KINDS))
        & pl.col("boxes_path").is_not_null()
    )
    folders: dict[str, list[str]] = {}
    for root, route, path in rows.select("root", "route", "boxes_path").iter_rows():
        folder = os.path.abspath(os.path.join(root, route, "measurements"))
        folders.setdefault(folder, []).append(os.path.abspath(os.path.join(root, path)))
    listing.write_text(json.dumps(folders), encoding="utf-8")
    return listing


def decode_cpu_seconds(root: Path, listing: Path) -> tuple[float, int]:
    """CPU seconds datacur's decoders (msgspec, into the scanner's structs) take for every valid
    measurements file under `root` and the boxes files of `listing`, in this process (each file
    read and gunzipped first, untimed); and the documents decoded."""
    import zlib

    from datacur.scanners.pdm_lite_scan import DECODE_BOXES, DECODE_MEASUREMENTS

    boxes = json.loads(listing.read_text(encoding="utf-8"))
    seconds, documents = 0.0, 0
    for folder, _, files in os.walk(root):
        if os.path.basename(folder) != "measurements":
            continue
        jobs = [(DECODE_MEASUREMENTS, os.path.join(folder, n)) for n in files if n.endswith(".json.gz")]
        jobs += [(DECODE_BOXES, path) for path in boxes.get(os.path.abspath(folder), [])]
        for decode, path in jobs:
            try:
                text = zlib.decompress(Path(path).read_bytes(), 31)
            except zlib.error:
                continue
            started = time.process_time()
            with contextlib.suppress(ValueError):  # a broken document (synth's faults): its time counts
                decode(text)
            seconds += time.process_time() - started
            documents += 1
    return seconds, documents


def print_index_runs(runs: IndexRuns, root: Path, goal_ratio: float | None) -> float:
    """The read floor's and the index's lines (with the goal, if any), and what reading and decoding
    the files the index must read costs against the floor; the index's median time."""
    rows, files = parquet_rows(runs.output), json.loads(runs.floors[-1].stdout)["files"]
    floor, index, with_boxes = median(runs.floors), median(runs.ours), median(runs.with_boxes)
    cores = os.cpu_count() or 1
    print(f"  read floor (read + gunzip, {cores} processes):  {floor:6.2f} s  ({files:,} files)")
    print(
        f"  datacur index (fresh process, all cores): {index:6.2f} s  ({rows:,} rows, "
        f"max RSS {max(r.rss_mb for r in runs.ours):,.0f} MB)"
    )
    ratio = index / floor
    target = f"goal <= {goal_ratio}x: {goal(ratio <= goal_ratio)}; " if goal_ratio else ""
    print(f"  datacur index / read floor: {ratio:.2f}x  ({target}{paired(runs.ours, runs.floors)})")
    boxes_files = json.loads(runs.with_boxes[-1].stdout)["files"] - files
    print(
        f"  read floor + the {boxes_files:,} boxes files the index reads: {with_boxes:6.2f} s = "
        f"{with_boxes / floor:.2f}x the floor  ({paired(runs.with_boxes, runs.floors)})"
    )
    decode, documents = decode_cpu_seconds(root, runs.boxes)
    bound = (with_boxes + decode / cores) / floor
    print(
        f"  decoding those {documents:,} documents (datacur's msgspec decoders, 1 process): {decode:.2f} s CPU; "
        f"reading + decoding them on {cores} cores: >= {bound:.2f}x the floor, before any listing, "
        "column or Parquet write"
    )
    return index


def bench_index(frames: int, repeat: int, baseline: bool) -> None:
    """Rows 1-2 of issue 13: datacur index / read floor, baseline / datacur index."""
    root = make_dataset(frames)
    base_runs = (repeat if frames <= BASELINE_REPEAT_FRAMES else 1) if baseline else 0
    runs = index_runs(root, repeat, base_runs)
    base_times = runs.base_times
    routes, per_route = dataset_shape(frames)
    print(
        f"index, {frames:,} frames ({routes:,} routes x {per_route}), {os.cpu_count()} cores, median of {repeat}:"
    )
    index = print_index_runs(runs, root, 1.5)
    if not base_times:
        print("  baseline: not run (--no-baseline)")
        return
    base = statistics.median(base_times)
    runs = f"median of {len(base_times)}" if len(base_times) > 1 else "1 run"
    print(f"  baseline (gzip+json+pandas, 1 process, {runs}): {base:6.2f} s")
    print(f"  baseline / datacur index: {base / index:.1f}x  (goal >= 4x: {goal(base / index >= 4)})")


def bench_short_routes(repeat: int) -> None:
    """`datacur index` / read floor on many short routes (no goal in issue 13; docs/performance.md)."""
    root = make_short_dataset()
    runs = index_runs(root, repeat)
    low, high = SHORT_FRAMES
    print(
        f"index, {SHORT_ROUTES:,} short routes ({low}-{high} frames, with faults), "
        f"{os.cpu_count()} cores, median of {repeat}:"
    )
    print_index_runs(runs, root, None)


def million_tree() -> Path:
    """bench/out/data-1m: two hard-link copies (`cp -al`) of the 500k set, 4,000 routes, 1M frames."""
    source = make_dataset(500_000)
    root = OUT / "data-1m"
    stamp = root / ".complete"
    if not stamp.exists():
        shutil.rmtree(root, ignore_errors=True)
        root.mkdir()
        print(f"hard-linking two copies of {source} into {root} ...", flush=True)
        for half in ("a", "b"):
            subprocess.run(["cp", "-al", str(source), str(root / half)], check=True)
        stamp.touch()
    return root


def descendants_rss_bytes(pid: int) -> int:
    """Resident bytes of all descendants of process `pid` now, summed (from /proc/*/stat)."""
    parents, resident = {}, {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as handle:
                stat = handle.read()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()  # fields[0] is field 3 (state) of proc(5)
        parents[int(entry)], resident[int(entry)] = int(fields[1]), int(fields[21])
    tree, grew = {pid}, True
    while grew:
        more = {child for child, parent in parents.items() if parent in tree} - tree
        tree |= more
        grew = bool(more)
    return sum(resident.get(p, 0) for p in tree - {pid}) * os.sysconf("SC_PAGE_SIZE")


def peak_tree_rss(command: Sequence[str | os.PathLike[str]], every: float = 0.1) -> tuple[Run, float]:
    """measure(command), and the peak of the summed RSS of its whole process tree (MB), sampled
    every `every` seconds by a thread of this process (which runs nothing else meanwhile)."""
    peak, done = [0], threading.Event()

    def sample() -> None:
        while not done.is_set():
            peak[0] = max(peak[0], descendants_rss_bytes(os.getpid()))
            done.wait(every)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    try:
        run = measure(command)
    finally:
        done.set()
        sampler.join()
    return run, peak[0] / 2**20


def bench_index_rss_1m() -> None:
    """Row 6, index half: one `datacur index` of the 1M-frame tree; max and summed RSS."""
    root = million_tree()
    warm(root)
    output = OUT / "data-1m.parquet"
    output.unlink(missing_ok=True)
    run, tree = peak_tree_rss([sys.executable, "-m", "datacur", "index", root, "-o", output, "-q"])
    import pyarrow.parquet as pq

    routes = len(json.loads(pq.read_metadata(output).metadata[b"datacur"])["routes"])
    where = root.relative_to(HERE.parent)
    print(
        f"index, {parquet_rows(output):,} frames ({where}, {routes:,} routes), one run: {run.seconds:.2f} s"
    )
    print(
        f"  peak RSS: {run.rss_mb:,.0f} MB largest process (goal < 2 GB: {goal(run.rss_mb < 2048)}), "
        f"{tree:,.0f} MB summed over the main process and its workers (sampled every 0.1 s)"
    )
    output.unlink()


def schema_version(path: Path) -> int | None:
    """The `schema_version` in a manifest's datacur metadata (read without datacur's checks)."""
    import pyarrow.parquet as pq

    raw = (pq.read_metadata(path).metadata or {}).get(b"datacur")
    return json.loads(raw).get("schema_version") if raw else None


def million_rows(frames: int = FILTER_SOURCE_FRAMES) -> Path:
    """A ~1M-row manifest: the bench dataset's index repeated with renamed routes (real synthetic
    labels). Rebuilt when its schema_version is not the one this datacur writes."""
    import polars as pl

    from datacur.manifest import SCHEMA_VERSION, read_metadata, write_manifest

    path = OUT / "million.parquet"
    if path.exists() and schema_version(path) == SCHEMA_VERSION:
        return path
    print(f"building {path} (schema_version {SCHEMA_VERSION}) ...", flush=True)
    source = OUT / "index.parquet"
    source.unlink(missing_ok=True)  # a fresh index in the current layout, not an incremental one
    datacur_index(make_dataset(frames), source)
    base = pl.read_parquet(source)
    copies = max(1, 1_000_000 // base.height)
    big = pl.concat([base.with_columns(pl.col("route") + f"_copy{k}") for k in range(copies)])
    write_manifest(big, path, read_metadata(source))
    return path


def same_rows(ours: Path, theirs: Path) -> int:
    """The number of rows when both manifests keep the same (route, frame, keep_reason) rows;
    AssertionError (with counts) when not."""
    import polars as pl

    columns = ["route", "frame", "keep_reason"]
    a, b = (pl.read_parquet(p, columns=columns).sort("route", "frame") for p in (ours, theirs))
    if not a.equals(b):
        only_ours = a.join(b, on=columns, how="anti").height
        only_theirs = b.join(a, on=columns, how="anti").height
        raise AssertionError(
            f"the per-row loop decided differently: {only_ours:,} rows only in datacur's output, "
            f"{only_theirs:,} only in the loop's ({ours} vs {theirs})"
        )
    return a.height


def bench_filter(repeat: int) -> Path:
    """Rows 4-5 of issue 13 and the filter half of row 6; returns datacur's filtered manifest."""
    path = million_rows()
    path.read_bytes()  # warm the page cache for all contenders
    rows = parquet_rows(path)
    output, floor_output, loop_output = (
        OUT / f"million.{name}.parquet" for name in ("filtered", "floor", "loop")
    )
    ours, floors, loops, parts = [], [], [], []
    for _ in range(repeat):  # interleaved; the floor writes as many rows as datacur's output has
        output.unlink(missing_ok=True)
        ours.append(measure([sys.executable, "-m", "datacur", "filter", path, "-o", output]))
        kept = parquet_rows(output)
        floors.append(measure([sys.executable, YARDSTICKS, "io-floor", path, floor_output, kept]))
        parts.append(json.loads(floors[-1].stdout))
        loops.append(measure([sys.executable, YARDSTICKS, "loop", path, loop_output]))
        same = same_rows(output, loop_output)
    filtered, floor, loop = median(ours), median(floors), median(loops)
    read, write = (statistics.median(part[key] for part in parts) for key in ("read", "write"))
    size = path.stat().st_size / 1e6
    print(
        f"filter, {rows:,}-row manifest ({path.name}: {size:,.0f} MB, schema_version {schema_version(path)}), "
        f"{os.cpu_count()} cores, median of {repeat}:"
    )
    print(f"  IO floor (read_table + write_table zstd of {kept:,} rows): {floor:6.2f} s")
    print(f"      its parts, inside the process: read {read:.2f} s, write {write:.2f} s")
    print(
        f"  datacur filter (CLI):                     {filtered:6.2f} s  ({kept:,} rows kept, "
        f"max RSS {max(r.rss_mb for r in ours):,.0f} MB: goal < 2 GB {goal(max(r.rss_mb for r in ours) < 2048)})"
    )
    print(
        f"  per-row Python loop:                      {loop:6.2f} s  (the same {same:,} route/frame/keep_reason rows)"
    )
    print(
        f"  datacur filter / IO floor: {filtered / floor:.2f}x  (goal <= 1.2x: {goal(filtered / floor <= 1.2)}; "
        f"{paired(ours, floors)})"
    )
    print(
        f"  loop / datacur filter:     {loop / filtered:.1f}x  (goal >= 15x: {goal(loop / filtered >= 15)}; "
        f"{paired(loops, ours, digits=1)})"
    )
    floor_output.unlink()
    loop_output.unlink()
    return output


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


def bench_pipeline(filtered: Path | None = None) -> None:
    """`weights` and `report --compare` on the 1M-row manifest (one run each), and the label-change
    rule on 100k rows against a per-row pandas loop. `filtered`: bench_filter's output (else made)."""
    import polars as pl

    from datacur.filters.label_change import label_change_mask

    path = million_rows()
    if filtered is None or not filtered.exists():
        filtered = OUT / "million.filtered.parquet"
        subprocess.run(
            [sys.executable, "-m", "datacur", "filter", str(path), "-o", str(filtered)], check=True
        )
    print(f"weights / report on {parquet_rows(path):,} rows (datacur CLI, one run each):")
    for name, args in [
        ("weights", ["weights", str(filtered), "-o", str(OUT / "weights.json")]),
        (
            "report --compare",
            ["report", str(path), "--compare", str(filtered), "-o", str(OUT / "report.html")],
        ),
    ]:
        run = measure([sys.executable, "-m", "datacur", *args])
        print(f"  datacur {name:24s} {run.seconds:6.2f} s  (max RSS {run.rss_mb:,.0f} MB)")
    sample = pl.read_parquet(path).head(100_000)
    base_seconds, base_changes = timed(baseline_label_change, sample)
    ours_seconds, ours_mask = timed(label_change_mask, sample)
    assert base_changes == int(ours_mask.sum()), (base_changes, int(ours_mask.sum()))
    print(
        f"label-change rule on {sample.height:,} rows: per-row Python baseline {base_seconds:.2f} s, "
        f"label_change_mask {ours_seconds:.3f} s, speed-up {base_seconds / ours_seconds:.0f}x "
        f"(same {base_changes:,} label changes)"
    )


def bench_parser(doc: str | None) -> argparse.ArgumentParser:
    """The options every benchmark takes: --frames (dataset size) and --repeat (interleaved runs)."""
    parser = argparse.ArgumentParser(
        description=(doc or "").splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--frames", type=int, default=50_000, help="dataset size (500000: 2,000 routes x 250)"
    )
    parser.add_argument("--repeat", type=int, default=3, help="interleaved runs of each contender")
    return parser


def bench_arguments(doc: str | None) -> argparse.Namespace:
    """bench_parser's options, parsed."""
    return bench_parser(doc).parse_args()


def groups(text: str) -> list[str]:
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in GROUPS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"give some of {', '.join(GROUPS)} (comma-separated), not {text!r}")
    return names


def main() -> None:
    parser = bench_parser(__doc__)
    parser.add_argument("--no-baseline", action="store_true", help="skip the one-process baseline index")
    parser.add_argument(
        "--only", type=groups, default=list(GROUPS), help=f"rows to run, comma-separated: {','.join(GROUPS)}"
    )
    parser.add_argument(
        "--rss-1m",
        action="store_true",
        help="also the peak RSS of datacur index on 1M frames (hard-link copies of the 500k set)",
    )
    args = parser.parse_args()
    OUT.mkdir(exist_ok=True)
    rows: list[Callable[[], object]] = []
    filtered: list[Path] = []
    if "index" in args.only:
        rows.append(lambda: bench_index(args.frames, args.repeat, not args.no_baseline))
    if "filter" in args.only:
        rows.append(lambda: filtered.append(bench_filter(args.repeat)))
    if "pipeline" in args.only:
        rows.append(lambda: bench_pipeline(filtered[0] if filtered else None))
    if "short" in args.only:
        rows.append(lambda: bench_short_routes(args.repeat))
    if args.rss_1m:
        rows.append(bench_index_rss_1m)
    skipped = []
    for row in rows:
        try:
            row()
        except DatasetNotReady as error:
            print(f"skipped: {error}", flush=True)
            skipped.append(error)
        print(flush=True)
    if skipped:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
