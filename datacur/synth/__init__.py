"""Realistic synthetic PDM-Lite datasets: `synthesize` writes route folders like the real expert does.

Each route is a simulated drive (datacur.synth.motion) on a random road (datacur.synth.road), saved
at 4 Hz with every measurements key of the real data, boxes, sensor placeholders and a leaderboard
record. The same seed gives the same bytes. See docs/synthetic-data.md.
"""

from __future__ import annotations

import contextlib
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from datacur.atomic import make_output_folder
from datacur.errors import DatacurError, OutputError
from datacur.synth.faults import FAULT_KINDS, Fault, FaultPlan, plan_faults
from datacur.synth.records import frame_records
from datacur.synth.results import results_record
from datacur.synth.routes import RouteSpec, plan_routes, simulate
from datacur.synth.writing import ALL_FOLDERS, write_empty_route, write_results, write_route, write_strays
from datacur.wording import plural

__all__ = [
    "ALL_FOLDERS",
    "DEFAULT_FRAMES",
    "FAULT_KINDS",
    "SENSOR_FOLDERS",
    "Fault",
    "SynthRoute",
    "SynthSummary",
    "parse_sensors",
    "synthesize",
]

DEFAULT_FRAMES = (100, 400)


@dataclass(frozen=True)
class SynthRoute:
    """One written route folder: where it is, what it is, and the frame indices on disk per folder."""

    route: str  # path relative to the root, "/"-separated
    scenario: str
    town: str
    repetition: int
    status: str | None  # results.json.gz status; None when the route has no results file
    failed_folder: bool  # the folder name starts with FAILED_
    frames: dict[str, list[int]]  # sensor folder -> frame indices written there

    @property
    def frame_indices(self) -> list[int]:
        """Every frame index present in any folder of the route."""
        return sorted(set().union(*self.frames.values())) if self.frames else []


@dataclass(frozen=True)
class SynthSummary:
    """What `synthesize` wrote: routes, injected faults, stray files, totals and the time it took."""

    root: Path
    seed: int
    routes: list[SynthRoute]
    faults: list[Fault]
    strays: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def frames(self) -> int:
        """Total frame indices on disk, over all routes."""
        return sum(len(route.frame_indices) for route in self.routes)

    @property
    def fault_kinds(self) -> set[str]:
        return {fault.kind for fault in self.faults}

    def format(self) -> str:
        """A one-line account, as `datacur synth` prints it."""
        return (
            f"wrote {plural(len(self.routes), 'route')}, {plural(self.frames, 'frame')}, {plural(len(self.faults), 'fault')} "
            f"to {self.root} in {self.seconds:.1f} s"
        )


#: The folders `sensors` may name (every folder besides measurements/, which is always written).
SENSOR_FOLDERS = tuple(folder for folder in ALL_FOLDERS if folder != "measurements")


def parse_sensors(text: str) -> tuple[str, ...] | None:
    """`--sensors` as `synthesize` takes it: 'all' -> None (every folder), 'none' -> (), else a
    comma-separated list of SENSOR_FOLDERS. DatacurError naming the choices for anything else."""
    if text == "all":
        return None
    if text == "none":
        return ()
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    unknown = [name for name in names if name not in SENSOR_FOLDERS]
    if unknown or not names:
        raise DatacurError(
            f"unknown folder(s) {unknown}; use 'all', 'none' or some of: {', '.join(SENSOR_FOLDERS)}"
        )
    return names


def _check(routes: int, seed: int, frames: tuple[int, int], nested: float, folders: Sequence[str]) -> None:
    if routes < 1:
        raise DatacurError(f"routes must be at least 1, got {routes}")
    if seed < 0:
        raise DatacurError(f"seed must be a non-negative integer, got {seed}")
    low, high = frames
    if low < 1 or high < low:
        raise DatacurError(f"frames must be a range (min, max) with 1 <= min <= max, got {frames}")
    if not 0.0 <= nested <= 1.0:
        raise DatacurError(f"nested must be a fraction in [0, 1], got {nested}")
    unknown = sorted(set(folders) - set(ALL_FOLDERS))
    if unknown:
        raise DatacurError(f"unknown sensor folder(s) {unknown}; choose from {list(ALL_FOLDERS)}")


def synthesize(
    out_dir: str | Path,
    routes: int = 20,
    seed: int = 0,
    faults: bool = True,
    *,
    frames: tuple[int, int] = DEFAULT_FRAMES,
    sensors: Sequence[str] | None = None,
    nested: float = 0.0,
    progress: Callable[[int, int, int], None] | None = None,
) -> SynthSummary:
    """Write a synthetic PDM-Lite dataset of `routes` route folders under `out_dir`.

    frames: (min, max) frames per route, drawn uniformly. sensors: folders to write besides
    measurements/ (default: all of ALL_FOLDERS). nested: fraction of routes placed one level deeper
    (`<root>/<set>/<Scenario>/<route>`). faults: inject the damage real collections have (see
    datacur.synth.faults). `out_dir` must not exist or be empty, so datasets never mix; a write
    that fails (OutputError naming the file) or an interrupt leaves it empty again.
    progress(routes_written, routes, frames_written) is called after each route.
    """
    started = time.perf_counter()
    folders = (
        "measurements",
        *[f for f in ALL_FOLDERS if f != "measurements" and (sensors is None or f in sensors)],
    )
    low, high = frames  # a list from a caller becomes the tuple the checks and the messages show
    frames = (low, high)
    _check(routes, seed, frames, nested, list(sensors or []))
    root = Path(out_dir)
    if root.exists() and not root.is_dir():
        raise OutputError(f"{root} is a file; give a new or empty output directory")
    if root.exists() and any(root.iterdir()):
        raise OutputError(
            f"{root} is not an empty directory; choose a new output directory or empty it first"
        )
    make_output_folder(root)

    specs = plan_routes(np.random.default_rng(seed), routes, frames, nested)
    plan = plan_faults(np.random.default_rng([seed, 7]), [spec.frames for spec in specs], faults)
    try:
        written, injected, strays = _write_dataset(root, specs, plan, folders, seed, progress)
    except BaseException as error:
        # out_dir was new or empty: a failed write (a full disk) or Ctrl-C leaves it empty again
        emptied = _empty(root)
        if isinstance(error, OSError):
            after = (
                f"{root} was emptied again" if emptied else f"remove what is left in {root} before a new run"
            )
            raise OutputError(
                f"cannot write {error.filename or root}: {error.strerror or error}; {after}"
            ) from None
        raise
    return SynthSummary(root, seed, written, injected, strays, time.perf_counter() - started)


def _empty(root: Path) -> bool:
    """Remove everything in `root`, as far as it can be; whether `root` is empty now."""
    with contextlib.suppress(OSError):
        for entry in list(root.iterdir()):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
    try:
        return not any(root.iterdir())
    except OSError:
        return False


def _write_dataset(
    root: Path,
    specs: list[RouteSpec],
    plan: FaultPlan,
    folders: tuple[str, ...],
    seed: int,
    progress: Callable[[int, int, int], None] | None = None,
) -> tuple[list[SynthRoute], list[Fault], list[str]]:
    """Write every route of `specs` (with its faults from `plan`) and the stray files under `root`."""
    written: list[SynthRoute] = []
    injected: list[Fault] = []
    frames = 0
    for spec in specs:
        if progress is not None:
            progress(len(written), len(specs), frames)
        route_dir = root / spec.relative
        if plan.has(spec.number, "empty_route"):
            on_disk = write_empty_route(route_dir, folders)
            written.append(_route(spec, None, on_disk))
            injected.append(Fault(spec.relative, None, "empty_route"))
            continue
        road_rng = np.random.default_rng([seed, 1, int(spec.xml_stem.split("_")[0])])
        sim = simulate(spec, road_rng, np.random.default_rng([seed, 2, spec.number]))
        records_rng = np.random.default_rng([seed, 3, spec.number])
        measurements, boxes = frame_records(sim, records_rng, with_boxes="boxes" in folders)
        frame_faults = plan.frame_faults(spec.number)
        on_disk = write_route(route_dir, measurements, boxes, folders, frame_faults)
        injected += [Fault(spec.relative, frame, kind) for frame, kind in sorted(frame_faults.items())]
        if plan.has(spec.number, "missing_results"):
            injected.append(Fault(spec.relative, None, "missing_results"))
            status = None
        else:
            write_results(route_dir, results_record(spec, sim, np.random.default_rng([seed, 4, spec.number])))
            status = spec.status
        written.append(_route(spec, status, on_disk))
        frames += len(written[-1].frame_indices)
    if progress is not None:
        progress(len(written), len(specs), frames)
    scenario_dirs = {(root / spec.relative).parent for spec in specs}
    strays = write_strays(root, list(scenario_dirs))
    return written, injected, strays


def _route(spec: RouteSpec, status: str | None, on_disk: dict[str, list[int]]) -> SynthRoute:
    return SynthRoute(
        spec.relative, spec.scenario, spec.town, spec.repetition, status, spec.failed_folder, on_disk
    )
