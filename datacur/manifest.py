"""The manifest: one Parquet file, one row per frame, with a JSON document of metadata.

The columns and metadata keys are the stable contract (docs/manifest.md). A manifest is readable
with plain pyarrow, polars or pandas; this module adds validation, atomic writes and lineage.
"""

from __future__ import annotations

import base64
import io
import json
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.parquet as pq

from datacur._version import __version__
from datacur.atomic import atomic_path
from datacur.errors import ManifestError
from datacur.manifest_metadata import METADATA_KEY as METADATA_KEY  # re-exported, as the rest
from datacur.manifest_metadata import SCHEMA_DIGEST_KEY as SCHEMA_DIGEST_KEY
from datacur.manifest_metadata import SCHEMA_VERSION as SCHEMA_VERSION
from datacur.manifest_metadata import SUPPORTED_SCHEMA_VERSIONS as SUPPORTED_SCHEMA_VERSIONS
from datacur.manifest_metadata import check_replaceable as check_replaceable
from datacur.manifest_metadata import parse_metadata
from datacur.parquet_footer import parse_footer
from datacur.scanners.walk import disk_path as disk_path  # re-exported: datacur.disk_path
from datacur.schema import POINT, POINTS, base_fields  # noqa: F401  (re-exported)

if TYPE_CHECKING:  # polars is imported where it is used: `datacur index` and its workers do without it
    import polars as pl

#: The [x, y] point of schema version 1, which `upgrade_schema` turns into POINT.
POINT_V1 = pa.list_(pa.float64(), 2)

#: Rows per Parquet row group of every manifest writer.
ROW_GROUP_ROWS = 20_000
#: zstd level of both writers: pyarrow's default (ManifestWriter), given to polars' sink, whose own
#: default (3) writes 306k filtered rows 20% slower for a file 1% smaller (docs/performance.md).
ZSTD_LEVEL = 1

#: Columns every manifest has, whatever the scanner (contract.md).
REQUIRED_COLUMNS = (
    "route",
    "scenario",
    "town",
    "repetition",
    "frame",
    "valid",
    "error",
    "speed",
    "target_speed",
    "brake",
    "checkpoints",
    "route_status",
    "route_score",
)


def new_metadata(
    fmt: str, roots: Sequence[str], fps: float, routes: list[dict[str, Any]], lineage: list[dict[str, Any]]
) -> dict[str, Any]:
    """The `datacur` metadata document of a freshly indexed manifest (`roots`: absolute paths)."""
    return {
        "schema_version": SCHEMA_VERSION,
        "datacur_version": __version__,
        "format": fmt,
        "root": roots[0] if len(roots) == 1 else list(roots),
        "roots": list(roots),
        "fps": fps,
        "lineage": lineage,
        "routes": routes,
    }


def lineage_step(
    command: str, parameters: dict[str, Any], rows_in: int | None, rows_out: int, **extra: Any
) -> dict[str, Any]:
    """One lineage entry: what was run, with which parameters, and rows in and out."""
    return {
        "command": command,
        "parameters": parameters,
        "rows_in": rows_in,
        "rows_out": rows_out,
        "datacur_version": __version__,
        **extra,
    }


def with_lineage(metadata: dict[str, Any], step: dict[str, Any]) -> dict[str, Any]:
    """A copy of `metadata` with `step` appended to its lineage."""
    return {**metadata, "lineage": [*metadata.get("lineage", []), step]}


# --- paths --------------------------------------------------------------------------------------


def path_expr(column: str, metadata: dict[str, Any]) -> pl.Expr:
    """A polars expression for the absolute paths of the `*_path` column `column`, named `column`.

    The path columns are relative to the row's dataset root; `datacur index` records the roots as
    absolute paths, so the result does not depend on the working folder. With one root the frame
    needs only `column`; with several it also needs the `root` column. Null where `column` is null.
    `metadata` is the manifest's metadata (`read_metadata`). Example::

        frame.with_columns(path_expr("rgb_path", read_metadata(path)))

    Paths are as the manifest writes them: a name that is not valid UTF-8 has its undecodable bytes
    as `\\xHH`, and a backslash doubled; `disk_path(text)` gives the path to open (the same text
    for every other name). ManifestError for a manifest whose roots are not absolute (indexed
    before datacur recorded absolute roots): re-index it.
    """
    import polars as pl

    roots = metadata.get("roots") or [metadata.get("root")]
    if not all(isinstance(root, str) and os.path.isabs(root) for root in roots):
        raise ManifestError(
            f"the manifest records its dataset root(s) {roots} as given, not as absolute paths; "
            "re-index it with `datacur index` to resolve its paths from any folder"
        )
    if len(roots) == 1:
        return pl.concat_str([pl.lit(roots[0].rstrip("/") + "/"), pl.col(column)]).alias(column)
    return pl.concat_str([pl.col("root"), pl.lit("/"), pl.col(column)]).alias(column)


# --- reading ------------------------------------------------------------------------------------


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The `datacur` metadata of a manifest; ManifestError if the file is not a manifest we can read."""
    return read_schema_and_metadata(path)[1]


def read_schema_and_metadata(path: str | os.PathLike[str]) -> tuple[pa.Schema, dict[str, Any]]:
    """The Arrow schema and the `datacur` metadata of a manifest, from one read of its footer (which
    holds the routes table: megabytes at thousands of routes); ManifestError as read_metadata."""
    path = Path(path)
    if not path.is_file():
        raise ManifestError(f"{path}: no such manifest file")
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, OSError) as error:
        raise ManifestError(
            f"{path}: not a Parquet file ({error}); give a manifest written by datacur index"
        ) from None
    return schema, parse_metadata(path, (schema.metadata or {}).get(METADATA_KEY))


def scan_manifest(path: str | os.PathLike[str]) -> pl.LazyFrame:
    """A lazy polars frame over a manifest (validated first), like `pl.scan_parquet`."""
    import polars as pl

    read_metadata(path)
    return pl.scan_parquet(Path(path))


def read_manifest(path: str | os.PathLike[str], columns: Sequence[str] | None = None) -> pl.DataFrame:
    """A manifest as a polars DataFrame (validated first), like `pl.read_parquet`."""
    import polars as pl

    read_metadata(path)
    try:
        return pl.read_parquet(Path(path), columns=list(columns) if columns is not None else None)
    except pl.exceptions.ColumnNotFoundError as error:
        raise ManifestError(f"{path}: {error}") from None


def require_columns(
    columns: Iterable[str], needed: Iterable[str], purpose: str, hint: str | None = None
) -> None:
    """ManifestError naming every column of `needed` that `columns` lacks (and what to do, if `hint`)."""
    missing = [name for name in needed if name not in set(columns)]
    if missing:
        advice = f"; {hint}" if hint else ""
        raise ManifestError(
            f"{purpose} needs column(s) {', '.join(missing)}, which the manifest lacks{advice}"
        )


def no_rows(source: str | os.PathLike[str] | None = None) -> str:
    """The one wording for a manifest without rows, `[SOURCE: ]the manifest has no rows`: `filter`
    warns with it (and writes the empty manifest), `weights` and `report` refuse with it."""
    return f"{source}: the manifest has no rows" if source is not None else "the manifest has no rows"


def require_rows(rows: int, action: str, source: str | os.PathLike[str] | None = None) -> None:
    """ManifestError `[SOURCE: ]the manifest has no rows; there is nothing to ACTION` when `rows` is 0."""
    if rows == 0:
        raise ManifestError(f"{no_rows(source)}; there is nothing to {action}")


# --- writing ------------------------------------------------------------------------------------


def _plain_type(arrow_type: pa.DataType) -> pa.DataType:
    """Map polars' export types (large_string, string_view, large_list) to the plain ones of the contract."""
    if pa.types.is_large_string(arrow_type) or pa.types.is_string_view(arrow_type):
        return pa.string()
    if pa.types.is_large_list(arrow_type) or pa.types.is_list(arrow_type):
        return pa.list_(_plain_type(arrow_type.value_type))
    if pa.types.is_fixed_size_list(arrow_type):
        return pa.list_(_plain_type(arrow_type.value_type), arrow_type.list_size)
    return arrow_type


def to_arrow(frame: pl.DataFrame | pa.Table) -> pa.Table:
    """An Arrow table with the contract's plain types, from polars or Arrow."""
    table = frame if isinstance(frame, pa.Table) else frame.to_arrow()  # a polars DataFrame
    schema = pa.schema([pa.field(f.name, _plain_type(f.type), f.nullable) for f in table.schema])
    return table.cast(schema) if schema != table.schema.remove_metadata() else table


def upgrade_schema(schema: pa.Schema) -> pa.Schema:
    """The schema a manifest of SCHEMA_VERSION stores for rows of `schema`: version 1's float64 [x, y]
    points (POINT_V1, and lists of them such as `checkpoints`) as float32 (POINT, POINTS); every other
    column as it is. Every writer goes through it (ManifestWriter), so a command that reads a version 1
    manifest writes version 2; casting rounds each value to the nearest float32."""

    def upgraded(arrow_type: pa.DataType) -> pa.DataType:
        if arrow_type.equals(POINT_V1):
            return POINT
        if (
            pa.types.is_list(arrow_type) or pa.types.is_large_list(arrow_type)
        ) and arrow_type.value_type.equals(POINT_V1):
            return POINTS
        return arrow_type

    return pa.schema([field.with_type(upgraded(field.type)) for field in schema], metadata=schema.metadata)


def upgrade_metadata(metadata: dict[str, Any]) -> dict[str, Any]:
    """`metadata` with `schema_version` SCHEMA_VERSION when it records a version this datacur reads
    (the rows were written through upgrade_schema); any other version is left as it is."""
    if metadata.get("schema_version") in SUPPORTED_SCHEMA_VERSIONS:
        return {**metadata, "schema_version": SCHEMA_VERSION}
    return metadata


def _dictionary_worthy(field: pa.Field) -> bool:
    """Dictionary-encode strings, integers and flags, which repeat; not floats (it costs time and
    space) and not the file paths, which are unique per frame (measured on 306k filtered rows:
    without dictionaries on the 11 path columns, writing is 12% faster and reading 2x faster)."""
    if field.name.endswith("_path"):
        return False
    return bool(
        pa.types.is_string(field.type) or pa.types.is_integer(field.type) or pa.types.is_boolean(field.type)
    )


def _encode_metadata(metadata: dict[str, Any]) -> bytes:
    return json.dumps(metadata, default=str, allow_nan=False).encode()


class ManifestWriter:
    """Stream tables into a manifest atomically (datacur.atomic): nothing appears at `path` until the end.

    Use as a context manager; metadata can be set until the end (e.g. the routes table). On an
    exception the temp file is removed and an existing manifest at `path` is left untouched.

    What it writes is a manifest of SCHEMA_VERSION whatever it is given: the schema goes through
    `upgrade_schema` (tables are cast to it) and the metadata through `upgrade_metadata`. zstd, no
    byte-stream-split: it would save 12% of the file but doubles polars' decode of the float columns
    (1M rows, bench/layout.py; docs/manifest.md, "Schema versions").

    Each full row group is encoded and written in a thread behind the caller (pyarrow releases the
    GIL), so the next one is gathered (routes received, or read from another manifest) meanwhile;
    one row group at a time is in flight. A write error is raised by the next `write` or at the end.
    """

    def __init__(
        self, path: str | os.PathLike[str], schema: pa.Schema, row_group_size: int = ROW_GROUP_ROWS
    ) -> None:
        self.path = Path(path)
        self.schema = upgrade_schema(schema.remove_metadata())
        self.row_group_size = row_group_size
        self.metadata: dict[str, Any] | None = None
        self.rows = 0
        self._writer: pq.ParquetWriter | None = None
        self._pending: list[pa.Table] = []  # small tables (one route each) gathered into one row group
        self._pending_rows = 0
        self._target = atomic_path(self.path)
        self._thread: ThreadPoolExecutor | None = None
        self._in_flight: Future[None] | None = None  # the row group being written in the thread

    def __enter__(self) -> ManifestWriter:
        check_replaceable(self.path)
        tmp = self._target.__enter__()
        # The Arrow schema (which carries our metadata) is stored by hand at close, once the metadata is known.
        self._writer = _parquet_writer(tmp, self.schema)
        self._thread = ThreadPoolExecutor(1, thread_name_prefix="manifest-writer")
        return self

    def write(self, table: pa.Table | pl.DataFrame) -> None:
        if not (isinstance(table, pa.Table) and table.schema.equals(self.schema, check_metadata=False)):
            table = to_arrow(table).select(self.schema.names).cast(self.schema)
        if table.num_rows == 0:
            return
        self._pending.append(table)
        self._pending_rows += table.num_rows
        self.rows += table.num_rows
        if self._pending_rows >= self.row_group_size:
            self._flush()

    def _parquet(self) -> pq.ParquetWriter:
        """The Parquet writer `__enter__` opened; ValueError outside the `with` block."""
        if self._writer is None:
            raise ValueError("ManifestWriter used outside its `with` block")
        return self._writer

    def _flush(self) -> None:
        if self._pending:
            self._parquet()  # ValueError outside the `with` block
            pending, self._pending, self._pending_rows = self._pending, [], 0
            self._wait()  # the row group before this one is written (or its error raised)
            assert self._thread is not None
            self._in_flight = self._thread.submit(self._write_group, pending)

    def _write_group(self, tables: list[pa.Table]) -> None:
        # One chunk per column: the Parquet writer is ~1.5x slower on a table of many small chunks.
        self._parquet().write_table(pa.concat_tables(tables).combine_chunks(), self.row_group_size)

    def _wait(self) -> None:
        """Wait for the row group in flight; its write error, if any, is raised here."""
        in_flight, self._in_flight = self._in_flight, None
        if in_flight is not None:
            in_flight.result()

    def _stop_thread(self) -> None:
        """Let the row group in flight finish (a write cannot be interrupted) and end the thread."""
        if self._thread is not None:
            self._thread.shutdown(wait=True)
            self._thread = None

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            if exc_type is None:
                self._flush()
                self._wait()
                if self.metadata is None:
                    raise ValueError("ManifestWriter closed without metadata")
                encoded = _encode_metadata(upgrade_metadata(self.metadata))
                arrow_schema = self.schema.with_metadata({METADATA_KEY: encoded}).serialize().to_pybytes()
                self._parquet().add_key_value_metadata(
                    {
                        b"ARROW:schema": base64.b64encode(arrow_schema),
                        METADATA_KEY: encoded,
                        SCHEMA_DIGEST_KEY: schema_digest(self.schema).encode(),
                    }
                )
            self._stop_thread()  # after an error: the row group in flight ends before the file is closed
            self._parquet().close()
        except BaseException as error:
            self._stop_thread()
            self._target.__exit__(type(error), error, error.__traceback__)
            raise
        self._target.__exit__(exc_type, exc, tb)


def _parquet_writer(where: str | os.PathLike[str] | io.BytesIO, schema: pa.Schema) -> pq.ParquetWriter:
    """The Parquet writer of ManifestWriter: zstd, dictionaries where values repeat, no stored schema."""
    return pq.ParquetWriter(
        where,
        schema,
        compression="zstd",
        compression_level=ZSTD_LEVEL,
        store_schema=False,
        use_dictionary=[f.name for f in schema if _dictionary_worthy(f)],
    )


def schema_digest(schema: pa.Schema) -> str:
    """The `schema_digest` (datacur.parquet_footer) of the Parquet schema ManifestWriter writes for
    `schema`: that of an empty file written the same way (~1 ms), recorded under SCHEMA_DIGEST_KEY."""
    buffer = io.BytesIO()
    _parquet_writer(buffer, schema).close()
    data = buffer.getvalue()
    length = int.from_bytes(data[-8:-4], "little")
    return parse_footer(data[-8 - length : -8]).schema_digest


def write_manifest(
    frame: pl.DataFrame | pa.Table, path: str | os.PathLike[str], metadata: dict[str, Any]
) -> Path:
    """Write `frame` with `metadata` to `path` atomically; returns the path. A polars frame is
    written by sink_manifest (every core encoding), an Arrow table by ManifestWriter."""
    if not isinstance(frame, pa.Table):
        return sink_manifest(frame.lazy(), path, frame.head(0).to_arrow().schema, metadata)  # no cast
    table = to_arrow(frame)
    with ManifestWriter(path, table.schema) as writer:
        writer.write(table)
        writer.metadata = metadata
    return Path(path)


def sink_manifest(
    query: pl.LazyFrame,
    path: str | os.PathLike[str],
    schema: pa.Schema,
    metadata: dict[str, Any],
    before_replace: Callable[[], None] | None = None,
) -> Path:
    """Stream the rows of the polars `query` into a manifest at `path` atomically, as ManifestWriter
    would write them (the same Arrow schema, upgraded, with the contract's plain types, and the
    same metadata); returns the path. `schema`: the Arrow schema of the rows, in column order.
    `before_replace` runs once the rows are written, before they replace `path`: an error it raises
    leaves `path` as it was.

    polars' streaming Parquet sink encodes the columns on every core (pyarrow's writer encodes one
    column at a time): 306k filtered rows are written in 0.41 s instead of 0.92 s (docs/performance.md).
    Its own stored Arrow schema (large_string, large_list) is replaced by ours, so pyarrow readers
    get the same types from every datacur command.
    """
    import polars as pl

    check_replaceable(Path(path))
    schema = upgrade_schema(pa.schema([f.with_type(_plain_type(f.type)) for f in schema.remove_metadata()]))
    dtypes = pl.from_arrow(schema.empty_table()).schema  # type: ignore[union-attr]
    encoded = _encode_metadata(upgrade_metadata(metadata))
    stored = base64.b64encode(schema.with_metadata({METADATA_KEY: encoded}).serialize().to_pybytes())
    keys = {"ARROW:schema": stored.decode(), METADATA_KEY.decode(): encoded.decode()}
    with atomic_path(path) as tmp:
        try:
            query.select(schema.names).cast(dtypes).sink_parquet(
                tmp,
                compression="zstd",
                compression_level=ZSTD_LEVEL,
                row_group_size=ROW_GROUP_ROWS,
                metadata=keys,
            )
        except pl.exceptions.ComputeError as error:  # polars reports a failed write as a ComputeError
            message = str(error)
            if "IO error: " not in message:
                raise
            raise OSError(message.split("IO error: ", 1)[1]) from None  # atomic_path: OutputError
        if before_replace is not None:
            before_replace()
    return Path(path)
