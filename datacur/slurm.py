"""`index_on_slurm`: index a dataset as a SLURM job array (through submitit), then merge the shards.

Each array task runs `index_dataset(..., shard=Shard(i, n))` into its own shard manifest; once
every task has finished, `merge_manifests` joins them into the output. The shard manifests and
submitit's logs stay in `<output folder>/.<output name>.slurm/`, so a re-run re-indexes each shard
incrementally (unchanged routes are copied, docs/commands/index.md). submitit is an optional
dependency (`pip install 'datacur[slurm]'`); docs/slurm.md also has a plain `sbatch --array` script.
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from datacur.errors import ScanError
from datacur.indexing import IndexSummary, Progress, default_output, index_dataset
from datacur.manifest import check_replaceable
from datacur.merging import MergeSummary, merge_manifests
from datacur.sharding import Shard
from datacur.wording import plural

#: The environment variable choosing submitit's executor: `slurm` (the default) or `local`
#: (the array's tasks as local processes, to try a run without a cluster; the tests use it).
CLUSTER_VARIABLE = "DATACUR_SLURM_CLUSTER"
_RAISED = re.compile(r"^[A-Za-z_][\w.]*(Error|Exception|Interrupt|Exit): ")
_TIME = re.compile(r"^(?:(?P<days>\d+)-)?(?P<hours>\d+):(?P<minutes>\d{2})(?::(?P<seconds>\d{2}))?$")


def parse_time(text: str) -> int:
    """A SLURM time limit in whole minutes: `90`, `1:30:00`, `2-00:00` (days-hours:minutes)."""
    text = text.strip()
    if text.isdigit() and int(text) > 0:
        return int(text)
    match = _TIME.match(text)
    if match is None:
        raise ScanError(f"expected minutes or [D-]HH:MM[:SS] (e.g. 90, 1:30:00, 2-00:00), got {text!r}")
    days, hours, minutes, seconds = (
        int(match.group(k) or 0) for k in ("days", "hours", "minutes", "seconds")
    )
    total = days * 24 * 60 + hours * 60 + minutes + (seconds > 0)
    if total < 1:
        raise ScanError(f"a time limit of at least one minute, got {text!r}")
    return total


@dataclass(frozen=True)
class SlurmIndexSummary:
    """What `index_on_slurm` did: the shard tasks' summaries and the merge's."""

    shards: list[IndexSummary]
    merge: MergeSummary
    folder: Path

    @property
    def warning(self) -> str | None:
        """Names that are not valid UTF-8, as `datacur index` warns (from the shards' counts)."""
        names = sum(summary.undecodable_names for summary in self.shards)
        routes = sum(summary.undecodable_routes for summary in self.shards)
        return IndexSummary(self.merge.output, "", undecodable_names=names, undecodable_routes=routes).warning

    def format(self) -> str:
        read = sum(summary.routes_read for summary in self.shards)
        reused = sum(summary.routes_reused for summary in self.shards)
        return (
            f"{plural(len(self.shards), 'array task')} ({plural(read, 'route')} read, {reused:,} unchanged; "
            f"shards and logs in {self.folder}); {self.merge.format()}"
        )


def _reason(error: BaseException) -> str:
    """The task's own exception line out of submitit's report (which holds the remote traceback)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    raised = [line for line in lines if _RAISED.match(line)]
    return raised[-1] if raised else (lines[0] if lines else type(error).__name__)


def index_shard(roots: list[str], output: str, fmt: str, shard: str, workers: int | None) -> IndexSummary:
    """One array task: index shard `shard` (`I/N`) of `roots` into `output`."""
    index, count = (int(part) for part in shard.split("/"))
    return index_dataset(roots, output, fmt=fmt, workers=workers, shard=Shard(index, count))


def index_on_slurm(
    roots: Sequence[str | os.PathLike[str]],
    output: str | os.PathLike[str] | None = None,
    fmt: str = "auto",
    shards: int = 8,
    partition: str | None = None,
    time_minutes: int = 60,
    workers: int | None = None,
    cluster: str | None = None,
    progress: Progress | None = None,
) -> SlurmIndexSummary:
    """Index `roots` as `shards` array tasks (submitted, then waited for), merged into `output`.

    Each task asks for `workers` CPUs (default 4) and `time_minutes`; `partition` as sbatch's
    `--partition`. `cluster` is submitit's executor (`slurm`; `local` runs the tasks as local
    processes), by default from DATACUR_SLURM_CLUSTER or `slurm`. `progress(tasks done, tasks,
    frames)` is called as the array tasks finish, in order. A task that fails is a ScanError
    naming its shard and its log; the shards that finished are kept, so a re-run redoes only the rest.
    """
    try:
        import submitit
    except ImportError:
        raise ScanError(
            "--slurm needs submitit: pip install 'datacur[slurm]' (or pip install submitit)"
        ) from None
    absolute = [os.path.abspath(os.fsdecode(root)) for root in roots]
    if not absolute:
        raise ScanError("give at least one dataset root")
    target = Path(output) if output is not None else default_output(absolute)
    check_replaceable(target)  # before the array runs, not at its merge
    cluster = cluster or os.environ.get(CLUSTER_VARIABLE) or "slurm"
    if cluster == "slurm" and shutil.which("srun") is None:
        raise ScanError(
            "--slurm: no SLURM here (srun is not on the PATH); run it where jobs are submitted "
            f"(a login node), or set {CLUSTER_VARIABLE}=local to run the array as local processes"
        )
    folder = target.parent / f".{target.name}.slurm"
    try:
        executor = submitit.AutoExecutor(folder=folder / "logs", cluster=cluster)
    except (RuntimeError, ValueError) as error:  # submitit: no such cluster, or its tools missing
        raise ScanError(f"--slurm: {error} ({CLUSTER_VARIABLE}={cluster})") from None
    folder.mkdir(parents=True, exist_ok=True)
    parameters: dict[str, Any] = {
        "name": "datacur-index",
        "timeout_min": time_minutes,
        "cpus_per_task": workers or 4,
        "slurm_array_parallelism": shards,
    }
    if partition:
        parameters["slurm_partition"] = partition
    executor.update_parameters(**parameters)
    outputs = [str(folder / f"shard-{index:04d}-of-{shards:04d}.parquet") for index in range(shards)]
    labels = [f"{index}/{shards}" for index in range(shards)]
    jobs = executor.map_array(
        index_shard, [absolute] * shards, outputs, [fmt] * shards, labels, [workers] * shards
    )
    summaries: list[IndexSummary] = []
    failed: list[str] = []
    for label, job in zip(labels, jobs, strict=True):
        try:
            summaries.append(job.result())
            if progress is not None:
                progress(len(summaries), shards, sum(summary.frames for summary in summaries))
        except Exception as error:  # submitit's FailedJobError / UncompletedJobError, or the task's own
            failed.append(f"{label} (job {job.job_id}: {_reason(error)})")
    if failed:
        raise ScanError(
            f"{len(failed)} of {shards} array tasks failed: {'; '.join(failed)}; logs in {folder / 'logs'}. "
            "Nothing was merged; re-run the command (finished shards are reused)"
        )
    merged = merge_manifests(outputs, target)
    return SlurmIndexSummary(summaries, merged, folder)
