"""`validate(source)`: the problems of a manifest's files and route folders, or of a dataset root's.

A manifest is checked against the manifest contract (datacur.contract.check_manifest) first; a
dataset root is indexed into a temporary manifest (removed afterwards), which is then checked the
same way. Every file a `*_path` column names is checked in worker processes (datacur.validation.files,
started as the index starts its workers); the per-route checks run on the manifest's rows
(datacur.validation.routes).
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from datacur._version import __version__
from datacur.atomic import atomic_path, check_replaceable_file
from datacur.contract import check_manifest
from datacur.errors import DatacurError, ManifestError
from datacur.indexing import available_cores, index_dataset
from datacur.manifest import path_expr, read_metadata
from datacur.parquet_footer import FooterError, read_footer
from datacur.pool import run_tasks
from datacur.validation import PROBLEM_COLUMNS, PROBLEM_KINDS
from datacur.validation.files import FileTask, check_files
from datacur.validation.routes import (
    empty_problems,
    gap_problems,
    invalid_frame_problems,
    problems_frame,
    route_error_problems,
    sensor_problems,
)
from datacur.wording import plural

#: Files per worker task; a worker process per this many files at most (a dataset with fewer
#: files is checked in this process: starting a worker costs more).
FILES_PER_TASK = 2048
#: Rows of the problem table `format()` prints (all of them are in `-o` and `--json`).
PRINTED_ROWS = 50
#: The Parquet key-value metadata key of a problems file (source, deep, counts).
METADATA_KEY = b"datacur_validate"
PROBLEM_ARROW_SCHEMA = pa.schema(
    [
        ("kind", pa.string()),
        ("route", pa.string()),
        ("frame", pa.int64()),
        ("file", pa.string()),
        ("message", pa.string()),
    ]
)


@dataclass(frozen=True)
class ValidationResult:
    """What `validate` found: the problem table (PROBLEM_COLUMNS, one row per problem) and counts."""

    source: Path
    problems: pl.DataFrame
    routes: int = 0
    frames: int = 0
    files: int = 0
    deep: bool = False
    output: Path | None = None
    seconds: float = 0.0

    def counts(self) -> dict[str, int]:
        """Problems per kind, in PROBLEM_KINDS order; kinds without problems left out."""
        found = dict(self.problems.group_by("kind").len().iter_rows())
        return {kind: int(found[kind]) for kind in PROBLEM_KINDS if kind in found}

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": str(self.source),
            "deep": self.deep,
            "routes": self.routes,
            "frames": self.frames,
            "files": self.files,
            "problems": self.problems.height,
            "counts": self.counts(),
            "output": None if self.output is None else str(self.output),
            "seconds": round(self.seconds, 3),
            "rows": self.problems.to_dicts(),
        }

    def to_json(self) -> str:
        return orjson.dumps(self.to_dict(), option=orjson.OPT_INDENT_2).decode()

    def format(self) -> str:
        """The problem table (its first PRINTED_ROWS rows), then the summary per kind."""
        check = "deep check" if self.deep else "header check"
        lines = [
            f"validated {self.source}: {plural(self.routes, 'route')}, {plural(self.frames, 'frame')}, "
            f"{plural(self.files, 'file')} ({check}) in {self.seconds:.1f} s"
        ]
        if self.problems.is_empty():
            return "\n".join([*lines, "no problems found"])
        lines += _table(self.problems.head(PRINTED_ROWS))
        if self.problems.height > PRINTED_ROWS:
            lines.append(f"... and {self.problems.height - PRINTED_ROWS:,} more (all of them: -o or --json)")
        kinds = ", ".join(f"{kind} {count:,}" for kind, count in self.counts().items())
        lines.append(f"{self.problems.height:,} problems: {kinds}")
        if self.output is not None:
            lines.append(f"wrote the problems to {self.output}")
        return "\n".join(lines)


def _table(problems: pl.DataFrame) -> list[str]:
    rows = [
        ["" if value is None else str(value) for value in row]
        for row in problems.select(PROBLEM_COLUMNS).iter_rows()
    ]
    widths = [max(len(name), *(len(row[i]) for row in rows)) for i, name in enumerate(PROBLEM_COLUMNS)]
    widths[-1] = 0  # the message is last: not padded
    return [
        "  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)).rstrip()
        for row in [list(PROBLEM_COLUMNS), *rows]
    ]


def validate(
    source: str | os.PathLike[str],
    deep: bool = False,
    output: str | os.PathLike[str] | None = None,
    workers: int | None = None,
    fmt: str = "auto",
    progress: Callable[[str, int, int], None] | None = None,
) -> ValidationResult:
    """Check a manifest (a file) or a dataset root (a folder; indexed with the `fmt` scanner into a
    temporary manifest first) and return every problem found; with `output`, also write the problem
    table there as Parquet. `deep` decodes every file instead of reading its first 8 bytes.
    progress(unit, done, total) follows the work: ("route", ...) while a root is indexed, then
    ("file", ...) as the files are checked.

    ManifestError when `source` is a file that is not a datacur manifest.
    """
    started = time.perf_counter()
    source = Path(source)
    target = None
    if output is not None:
        target = check_replaceable_file(
            output, "problems.parquet", is_problem_table, "a datacur problem table"
        )
    if source.is_dir():
        with tempfile.TemporaryDirectory(prefix="datacur-validate-") as folder:
            manifest = Path(folder) / "index.parquet"
            per_route = None if progress is None else lambda done, total, _: progress("route", done, total)
            index_dataset([source], manifest, fmt=fmt, workers=workers, progress=per_route)
            found = _check_manifest(manifest, deep, workers, progress)
    elif source.is_file():
        found = _check_manifest(source, deep, workers, progress)
    else:
        raise DatacurError(f"{source}: no such manifest file or dataset folder")
    problems, routes, frames, files = found
    result = ValidationResult(source, problems, routes, frames, files, deep, target)
    if target is not None:
        write_problems(result, target)
    return dataclasses.replace(result, seconds=time.perf_counter() - started)


def is_problem_table(path: Path) -> bool:
    """Whether `path` is a problem table `datacur validate -o` wrote (its footer's metadata key)."""
    try:
        return METADATA_KEY in read_footer(path).key_value
    except (FooterError, OSError):
        return False


def write_problems(result: ValidationResult, path: Path) -> None:
    """The problem table as Parquet (plain string and int64 columns), atomically; its key-value
    metadata `datacur_validate` holds the source, `deep` and the counts per kind."""
    table = result.problems.select(PROBLEM_COLUMNS).to_arrow().cast(PROBLEM_ARROW_SCHEMA)
    metadata = {
        "source": str(result.source),
        "deep": result.deep,
        "counts": result.counts(),
        "datacur_version": __version__,
    }
    table = table.replace_schema_metadata({METADATA_KEY: json.dumps(metadata)})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def _check_manifest(
    path: Path, deep: bool, workers: int | None, progress: Callable[[str, int, int], None] | None = None
) -> tuple[pl.DataFrame, int, int, int]:
    """(problems, routes, frames, files checked) of the manifest at `path`."""
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, OSError) as error:
        raise ManifestError(
            f"{path}: not a Parquet file ({error}); give a manifest or a dataset root"
        ) from None
    metadata = read_metadata(path)  # ManifestError for a Parquet file that is not a manifest
    contract = problems_frame([("contract", None, None, None, text) for text in check_manifest(path)])
    route_infos = [info for info in metadata.get("routes") or [] if isinstance(info, dict)]
    routes = route_error_problems(route_infos)
    if not {"route", "frame"} <= set(schema.names):  # the contract rows say which is missing
        return pl.concat([contract, routes]), len(route_infos), 0, 0
    path_columns = [name for name in schema.names if name.endswith("_path")]
    roots = metadata.get("roots") or [metadata.get("root")]
    wanted = ["route", "frame", *(["root"] if len(roots) > 1 else [])]
    wanted += [name for name in ("valid", "error") if name in schema.names] + path_columns
    frame = pl.read_parquet(path, columns=wanted)
    absolute = {column: path_expr(column, metadata) for column in path_columns}

    files = _file_problems(frame, path_columns, absolute, deep, workers, progress)
    checks = [sensor_problems(frame, path_columns), files.problems]
    per_frame = pl.concat(checks)
    invalid = invalid_frame_problems(frame, absolute[path_columns[0]] if path_columns else None)
    invalid = invalid.join(per_frame.select("route", "frame").unique(), on=["route", "frame"], how="anti")
    found = pl.concat([contract, routes, per_frame, invalid, gap_problems(frame)])
    rank = {kind: position for position, kind in enumerate(PROBLEM_KINDS)}
    ordered = found.with_columns(_rank=pl.col("kind").replace_strict(rank, return_dtype=pl.Int32))
    ordered = ordered.sort(["route", "frame", "_rank", "file"], nulls_last=False, maintain_order=True)
    return ordered.drop("_rank"), len(route_infos), frame.height, files.checked


@dataclass(frozen=True)
class _Files:
    problems: pl.DataFrame
    checked: int


def _file_problems(
    frame: pl.DataFrame,
    path_columns: Sequence[str],
    absolute: dict[str, pl.Expr],
    deep: bool,
    workers: int | None,
    progress: Callable[[str, int, int], None] | None = None,
) -> _Files:
    """Every named file checked in worker processes; the problems found, one row per file."""
    if not path_columns:
        return _Files(empty_problems(), 0)
    index = ["route", "frame", *(["root"] if "root" in frame.columns else [])]
    listed = pl.concat(
        [
            frame.select(*index, absolute[column].alias("file"))
            .drop_nulls("file")
            .select("route", pl.col("frame").cast(pl.Int64), "file")
            for column in path_columns
        ]
    )
    # One suffix per task (the worker's loop tests one magic), FILES_PER_TASK files at most.
    suffix = pl.col("file").str.extract(r"[^/](\.[^./]*)$", 1).str.to_lowercase().fill_null("")
    listed = listed.with_row_index("_row").with_columns(
        pl.col("_row").cast(pl.Int64), suffix.alias("_suffix")
    )
    tasks: list[FileTask] = []
    task_rows: list[list[int]] = []  # the listed row of each path of each task
    for part in listed.partition_by("_suffix", maintain_order=True):
        paths, numbers, kind = part["file"].to_list(), part["_row"].to_list(), part["_suffix"][0]
        for start in range(0, len(paths), FILES_PER_TASK):
            tasks.append((paths[start : start + FILES_PER_TASK], kind, deep))
            task_rows.append(numbers[start : start + FILES_PER_TASK])
    processes = max(1, min(workers or available_cores(), -(-listed.height // FILES_PER_TASK)))
    found: list[tuple[int, str, str]] = []
    checked = 0
    for rows, task_problems in zip(task_rows, run_tasks(check_files, tasks, processes), strict=True):
        found += [(rows[position], kind, message) for position, kind, message in task_problems]
        checked += len(rows)
        if progress is not None:
            progress("file", checked, listed.height)
    if not found:
        return _Files(empty_problems(), listed.height)
    hits = pl.DataFrame(
        found, schema={"_row": pl.Int64, "kind": pl.String, "message": pl.String}, orient="row"
    )
    problems = hits.join(listed, on="_row", how="left").select("kind", "route", "frame", "file", "message")
    return _Files(problems, listed.height)
