"""`export_packs`: a manifest's label columns as one HDF5 pack per route plus an index (docs/hdf5.md)."""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from datacur._version import __version__
from datacur.atomic import make_output_folder, write_bytes_atomically
from datacur.errors import OutputError
from datacur.manifest import lineage_step, read_metadata, with_lineage
from datacur.packs.layout import (
    CHECKPOINTS,
    CHECKPOINTS_COUNT,
    CHUNK_FRAMES,
    INDEX_NAME,
    LABELS,
    NULLS,
    PACK_ATTRIBUTE,
    PACK_SCHEMA_VERSION,
    SUFFIX,
    encode_schema,
    pack_name,
    packable,
)
from datacur.wording import plural

FORMATS = ("hdf5",)


@dataclass(frozen=True)
class ExportSummary:
    """What `export_packs` wrote."""

    output: Path
    routes: int
    frames: int
    columns: list[str]
    skipped: list[str]
    bytes: int
    seconds: float

    def format(self) -> str:
        skipped = f"; not packed: {', '.join(self.skipped)}" if self.skipped else ""
        return (
            f"packed {plural(self.routes, 'route')}, {plural(self.frames, 'frame')}, {plural(len(self.columns), 'column')} "
            f"({self.bytes / 1e6:.2f} MB) in {self.seconds:.1f} s -> {self.output}/{INDEX_NAME}{skipped}"
        )


def _prepare_folder(output: Path) -> list[str]:
    """Create `output`; the packs a previous export listed there (to remove those not rewritten).
    OutputError for a non-empty folder that is not a pack folder: an -o typo must not mix data."""
    make_output_folder(output)
    index = output / INDEX_NAME
    if index.is_file():
        try:
            listed = json.loads(index.read_text())
            return [str(entry["file"]) for entry in listed.get("packs", [])]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            raise OutputError(
                f"{index} exists and is not a datacur pack index; choose another output"
            ) from None
    if any(not name.startswith(".") for name in os.listdir(output)):
        raise OutputError(
            f"{output} is not empty and holds no {INDEX_NAME}; export into an empty or new folder"
        )
    return []


def _numbers(column: pa.ChunkedArray | pa.Array, arrow_type: pa.DataType) -> npt.NDArray[Any]:
    """A column of numbers or booleans as numpy, nulls filled (with 0 / false; the mask says which)."""
    filler = False if pa.types.is_boolean(arrow_type) else 0
    return np.asarray(pc.fill_null(column, pa.scalar(filler, type=arrow_type)).to_numpy(zero_copy_only=False))


def _column_arrays(
    field: pa.Field, column: pa.ChunkedArray, points: int
) -> dict[str, npt.NDArray[Any]] | None:
    """The datasets of one column (name -> array, frame first); None when it cannot be packed exactly."""
    column = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    kind = field.type
    if field.name == CHECKPOINTS:
        counts = pc.fill_null(pc.list_value_length(column), 0).to_numpy(zero_copy_only=False).astype(np.int32)
        flat = pc.list_flatten(pc.list_flatten(column))
        if flat.null_count or pc.list_flatten(column).null_count:
            return None
        # The manifest's float type (float32 since manifest schema version 2), so packs read back exactly.
        dtype = np.float32 if pa.types.is_float32(kind.value_type.value_type) else np.float64
        coordinates = flat.to_numpy(zero_copy_only=False).astype(dtype).reshape(-1, 2)
        padded = np.zeros((len(column), max(points, 1), 2), dtype=dtype)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        slots = np.arange(padded.shape[1])
        # Slot k of a frame holds its point min(k, count - 1): padded by repeating the last point, as TF++.
        source = starts[:, None] + np.minimum(slots[None, :], np.maximum(counts - 1, 0)[:, None])
        has_points = counts > 0
        padded[has_points] = coordinates[source[has_points]]
        return {CHECKPOINTS: padded, CHECKPOINTS_COUNT: counts}
    if pa.types.is_string(kind) or pa.types.is_large_string(kind):
        encoded = [s.encode() for s in pc.fill_null(column, "").to_numpy(zero_copy_only=False)]
        if any(text.endswith(b"\0") for text in encoded):
            return None  # fixed-length HDF5 strings drop trailing NUL bytes
        return {field.name: np.array(encoded, dtype=np.bytes_)}
    if pa.types.is_fixed_size_list(kind):
        size = kind.list_size
        values = pc.list_flatten(column.fill_null(pa.scalar([None] * size, type=kind)))
        if values.null_count > column.null_count * size:
            return None  # a null inside a row: not representable exactly
        filled = _numbers(values, kind.value_type)
        return {field.name: filled.reshape(len(column), size)}
    return {field.name: _numbers(column, kind)}


def _routes(table: pa.Table) -> list[tuple[str, pa.Table]]:
    """(route, its rows sorted by frame) for every route, routes in sorted order."""
    if table.num_rows == 0:
        return []
    table = table.take(pc.sort_indices(table, [("route", "ascending"), ("frame", "ascending")]))
    routes = table["route"].combine_chunks()
    changed = pc.not_equal(routes.slice(1), routes.slice(0, len(routes) - 1)).to_numpy(zero_copy_only=False)
    starts = np.concatenate([[0], np.flatnonzero(changed) + 1, [table.num_rows]])
    return [
        (str(routes[int(a)].as_py()), table.slice(int(a), int(b - a)))
        for a, b in zip(starts[:-1], starts[1:], strict=True)
    ]


def _write_pack(
    path: Path,
    table: pa.Table,
    fields: list[pa.Field],
    points: int,
    attributes: dict[str, Any],
) -> None:
    import h5py

    arrays: dict[str, npt.NDArray[Any]] = {}
    masks: dict[str, npt.NDArray[np.bool_]] = {}
    for field in fields:
        column_arrays = _column_arrays(field, table[field.name], points)
        assert column_arrays is not None  # checked for the whole manifest before writing
        arrays.update(column_arrays)
        if table[field.name].null_count:
            masks[field.name] = np.asarray(table[field.name].is_null().to_numpy(zero_copy_only=False))
    checkpoints = arrays.pop(CHECKPOINTS, None)
    # Built in memory (the core driver, no backing file) and written by Python: a failed write (a
    # full disk) is then an OSError like any other, where HDF5 failing on a file of its own leaves
    # objects that crash the interpreter at exit.
    with h5py.File(path.name, "w", driver="core", backing_store=False) as file:
        frames = max(1, min(CHUNK_FRAMES, table.num_rows))
        options: dict[str, Any] = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
        labels = np.empty(table.num_rows, dtype=[(name, a.dtype, a.shape[1:]) for name, a in arrays.items()])
        for name, array in arrays.items():
            labels[name] = array
        file.create_dataset(LABELS, data=labels, chunks=(frames,), **options)
        if checkpoints is not None:
            file.create_dataset(
                CHECKPOINTS, data=checkpoints, chunks=(frames, *checkpoints.shape[1:]), **options
            )
        if masks:
            nulls = np.empty(table.num_rows, dtype=[(name, np.bool_) for name in masks])
            for name, mask in masks.items():
                nulls[name] = mask
            file.create_dataset(NULLS, data=nulls, chunks=(frames,), **options)
        for key, value in attributes.items():
            file.attrs[key] = value
        file.flush()
        image = file.id.get_file_image()
    write_bytes_atomically(image, path)


def _remove_packs(output: Path, names: list[str]) -> None:
    """Remove the packs `names` (paths inside `output`) of a failed export into a new folder, and the
    folders their writes created that are left empty, deepest first."""
    folders: set[Path] = set()
    for name in names:
        (output / name).unlink(missing_ok=True)
        folders.update(parent for parent in Path(name).parents if parent != Path("."))
    for folder in sorted(folders, key=lambda path: len(path.parts), reverse=True):
        with contextlib.suppress(OSError):  # not empty: it holds something this export did not write
            (output / folder).rmdir()


def export_packs(
    manifest: str | os.PathLike[str], output: str | os.PathLike[str], fmt: str = "hdf5"
) -> ExportSummary:
    """Write one `<route>.h5` label pack per route of `manifest` into the folder `output`, and its
    index (`index.json`). Only the manifest's rows are packed, sorted by frame within each route."""
    started = time.perf_counter()
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; known: {', '.join(FORMATS)}")
    metadata = read_metadata(manifest)
    output = Path(output)
    previous = _prepare_folder(output)
    table = pq.read_table(manifest)
    checked = [f for f in table.schema if packable(f)]
    fields, skipped = [], []
    points = 0
    for field in checked:
        if _column_arrays(field, table[field.name].slice(0, 0), 0) is None:
            skipped.append(field.name)
            continue
        if field.name == CHECKPOINTS and table.num_rows:
            points = int(pc.max(pc.fill_null(pc.list_value_length(table[CHECKPOINTS]), 0)).as_py() or 0)
        fields.append(field)
    for field in list(fields):  # null items inside a row cannot be packed exactly: checked on the data
        if _column_arrays(field, table[field.name], points) is None:
            fields.remove(field)
            skipped.append(field.name)
    schema = pa.schema(fields)
    step = lineage_step(
        "export",
        {"format": fmt, "manifest": os.fspath(manifest), "output": os.fspath(output)},
        table.num_rows,
        table.num_rows,
        columns=[f.name for f in fields],
        checkpoints_length=points,
    )
    described = with_lineage({k: v for k, v in metadata.items() if k != "routes"}, step)
    infos = {info.get("route"): info for info in metadata.get("routes", [])}
    shared = {  # the attributes every pack has
        PACK_ATTRIBUTE: PACK_SCHEMA_VERSION,
        "datacur_version": __version__,
        "arrow_schema": encode_schema(schema),
        "checkpoints_length": points,
        "manifest": json.dumps(described, default=str),
        "lineage": json.dumps(described["lineage"], default=str),
    }
    packs: list[dict[str, Any]] = []
    names: list[str] = []
    try:
        for route, rows in _routes(table):
            name = pack_name(route)
            names.append(name)  # before the write: a failed one may have made its folder
            attributes = {
                **shared,
                "route": route,
                "frames": rows.num_rows,
                "route_info": json.dumps(infos.get(route, {"route": route}), default=str),
            }
            _write_pack(output / name, rows, fields, points, attributes)
            packs.append({"route": route, "file": name, "frames": rows.num_rows})
        index = {
            "datacur_packs": PACK_SCHEMA_VERSION,
            "datacur_version": __version__,
            "format": metadata.get("format"),
            "fps": metadata.get("fps"),
            "arrow_schema": shared["arrow_schema"],
            "columns": [f.name for f in fields],
            "checkpoints_length": points,
            "lineage": described["lineage"],
            "packs": packs,
        }
        write_bytes_atomically(json.dumps(index, indent=1, default=str).encode(), output / INDEX_NAME)
    except BaseException:
        if not (output / INDEX_NAME).exists():  # a new pack folder: left as empty as it was found
            _remove_packs(output, names)
        raise
    # The packs of routes no longer in the manifest go once the new index no longer lists them: an
    # index never lists a pack that is not there.
    for stale in set(previous) - {pack["file"] for pack in packs}:
        if stale.endswith(SUFFIX) and (output / stale).is_file():
            with contextlib.suppress(OSError):  # one that cannot be removed is listed nowhere
                (output / stale).unlink()
    written = sum((output / pack["file"]).stat().st_size for pack in packs)
    return ExportSummary(
        output,
        len(packs),
        table.num_rows,
        [f.name for f in fields],
        skipped,
        written,
        time.perf_counter() - started,
    )
