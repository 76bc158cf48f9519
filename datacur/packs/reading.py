"""Reading label packs: a whole pack back as an Arrow table (`read_pack`, for the `hdf5` scanner), and
one frame's labels by (route, frame) for training loaders (`PackReader`, `read_labels`)."""

from __future__ import annotations

import json
import os
import stat
from collections import OrderedDict
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from datacur.errors import DatacurError
from datacur.packs.layout import (
    CHECKPOINTS,
    CHECKPOINTS_COUNT,
    CHUNK_FRAMES,
    INDEX_NAME,
    LABELS,
    NULLS,
    PACK_ATTRIBUTE,
    PACK_SCHEMA_VERSION,
    PACKED_STRINGS,
    decode_schema,
)


class PackError(DatacurError):
    """A file is not a datacur label pack, has another pack schema version, or cannot be read."""


def _regular_file(path: str | os.PathLike[str]) -> bool:
    """Whether `path` is a regular file (links followed); one that cannot be stat-ed (missing,
    not allowed) counts as one, for HDF5's own message about it."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return True


def open_pack(path: str | os.PathLike[str], in_memory: bool = False) -> Any:
    """The pack at `path` as an open h5py File, checked: PackError naming the file otherwise.
    `in_memory` reads the whole file at once (HDF5's core driver): one read instead of one per object."""
    import h5py

    if not os.path.lexists(path):
        raise PackError(f"{path}: no such pack file")
    if not _regular_file(path):  # HDF5 would wait on a FIFO for a writer
        raise PackError(f"{path}: not a regular file")
    try:
        file = h5py.File(path, "r", **({"driver": "core", "backing_store": False} if in_memory else {}))
    except (OSError, ValueError) as error:
        raise PackError(f"{path}: cannot be read as HDF5 (truncated or corrupt?): {error}") from None
    version = file.attrs.get(PACK_ATTRIBUTE)
    problem = None
    if version is None:
        problem = (
            f"not a datacur label pack (no '{PACK_ATTRIBUTE}' attribute); write packs with `datacur export`"
        )
    elif int(version) != PACK_SCHEMA_VERSION:
        problem = (
            f"label pack schema version {int(version)} is not supported (supported: {PACK_SCHEMA_VERSION}); "
            "re-export it with this datacur"
        )
    elif LABELS not in file:
        problem = f"label pack without its '{LABELS}' dataset (incomplete?)"
    if problem is not None:
        file.close()
        raise PackError(f"{path}: {problem}")
    return file


def pack_attributes(file: Any) -> dict[str, Any]:
    """The pack's attributes, JSON ones decoded (manifest, lineage, route_info) and its schema."""
    attributes: dict[str, Any] = {}
    for key, value in file.attrs.items():
        if key in ("manifest", "lineage", "route_info"):
            value = json.loads(value)
        elif key == "arrow_schema":
            value = decode_schema(value)
        elif isinstance(value, np.generic):
            value = value.item()
        attributes[key] = value
    return attributes


def _arrow_column(
    field: pa.Field, data: dict[str, npt.NDArray[Any]], mask: npt.NDArray[np.bool_] | None
) -> pa.Array:
    kind = field.type
    if field.name == CHECKPOINTS:
        counts = data[CHECKPOINTS_COUNT].astype(np.int64)
        padded = data[CHECKPOINTS]
        keep = np.arange(padded.shape[1])[None, :] < counts[:, None]
        flat = padded[keep].reshape(-1)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        points = pa.FixedSizeListArray.from_arrays(pa.array(flat, type=kind.value_type.value_type), 2)
        lists = pa.ListArray.from_arrays(
            pa.array(offsets), points, mask=None if mask is None else pa.array(mask)
        )
        return lists.cast(kind)
    values = data[field.name]
    if pa.types.is_string(kind) or pa.types.is_large_string(kind):
        text = [v.decode() if isinstance(v, bytes) else str(v) for v in values]
        return pa.array(text, type=kind, mask=mask)
    if pa.types.is_fixed_size_list(kind):
        flat = pa.array(values.reshape(-1), type=kind.value_type)
        array = pa.FixedSizeListArray.from_arrays(flat, kind.list_size)
        return (
            array
            if mask is None
            else pa.FixedSizeListArray.from_arrays(flat, kind.list_size, mask=pa.array(mask))
        )
    return pa.array(values, type=kind, mask=mask)


def read_pack(path: str | os.PathLike[str]) -> tuple[pa.Table, dict[str, Any]]:
    """Every packed column of the pack at `path`, with the manifest's Arrow types, and its
    attributes. PackError naming the file for anything that is not a readable pack."""
    file = open_pack(path)
    try:
        attributes = pack_attributes(file)
        schema: pa.Schema = attributes["arrow_schema"]
        labels = file[LABELS][()]
        checkpoints = file[CHECKPOINTS][()] if CHECKPOINTS in file else None
        nulls = file[NULLS][()] if NULLS in file else None
        null_names = set(nulls.dtype.names) if nulls is not None else set()
        arrays = []
        for field in schema:
            if field.name == CHECKPOINTS:
                data = {CHECKPOINTS: checkpoints, CHECKPOINTS_COUNT: labels[CHECKPOINTS_COUNT]}
            else:
                data = {field.name: np.ascontiguousarray(labels[field.name])}
            mask = (
                np.ascontiguousarray(nulls[field.name])
                if nulls is not None and field.name in null_names
                else None
            )
            arrays.append(_arrow_column(field, data, mask))
        table = pa.Table.from_arrays(arrays, schema=schema)
    except PackError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError, TypeError, pa.ArrowException) as error:
        raise PackError(f"{path}: cannot be read (truncated or corrupt label pack?): {error}") from None
    finally:
        file.close()
    if table.num_rows != attributes.get("frames"):
        raise PackError(f"{path}: {table.num_rows} rows, but the pack says {attributes.get('frames')} frames")
    return table, attributes


class _OpenPack:
    """One open pack: its frame -> row lookup, its datasets, and a cache of decoded chunks."""

    def __init__(self, path: Path) -> None:
        self.file = open_pack(path, in_memory=True)
        self.labels = self.file[LABELS]
        self.checkpoints = self.file.get(CHECKPOINTS)
        self.nulls = self.file.get(NULLS)
        # HDF5 keeps the decoded chunks of this read in its chunk cache: chunk() re-reads them cheaply.
        frames = self.labels.fields("frame")[()]
        self.rows = {int(frame): row for row, frame in enumerate(frames)}
        fields: tuple[str, ...] = self.labels.dtype.names
        self.names = [CHECKPOINTS if name == CHECKPOINTS_COUNT else name for name in fields]
        self.strings = {name for name in self.names if name in PACKED_STRINGS}
        self.chunks: OrderedDict[int, dict[str, npt.NDArray[Any]]] = OrderedDict()

    def chunk(self, number: int, cached: int) -> dict[str, npt.NDArray[Any]]:
        """The decoded frames of chunk `number`: one read of each of the pack's (up to) three datasets."""
        if number in self.chunks:
            self.chunks.move_to_end(number)
            return self.chunks[number]
        window = slice(number * CHUNK_FRAMES, (number + 1) * CHUNK_FRAMES)
        labels = self.labels[window]
        data = {name: labels[name] for name in labels.dtype.names}
        if self.checkpoints is not None:
            data[CHECKPOINTS] = self.checkpoints[window]
        if self.nulls is not None:
            nulls = self.nulls[window]
            data.update({f"\0{name}": nulls[name] for name in nulls.dtype.names})
        self.chunks[number] = data
        if len(self.chunks) > cached:
            self.chunks.popitem(last=False)
        return data


class PackReader:
    """One frame's labels from a pack folder by (route, frame), keeping up to `max_open` packs open
    (least recently used closed first) and up to `cached_chunks` decoded chunks per open pack."""

    def __init__(self, pack_dir: str | os.PathLike[str], max_open: int = 128, cached_chunks: int = 8) -> None:
        self.pack_dir = Path(pack_dir)
        index_path = self.pack_dir / INDEX_NAME
        try:
            index = json.loads(index_path.read_text())
            self.files = {str(entry["route"]): str(entry["file"]) for entry in index["packs"]}
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise PackError(
                f"{index_path}: not a datacur pack index ({error}); write one with `datacur export`"
            ) from None
        self.max_open, self.cached_chunks = max_open, cached_chunks
        self._open: OrderedDict[str, _OpenPack] = OrderedDict()

    def _pack(self, route: str) -> _OpenPack:
        pack = self._open.get(route)
        if pack is not None:
            self._open.move_to_end(route)
            return pack
        if route not in self.files:
            raise PackError(f"{self.pack_dir}: no pack for route {route!r}")
        pack = _OpenPack(self.pack_dir / self.files[route])
        self._open[route] = pack
        if len(self._open) > self.max_open:
            self._open.popitem(last=False)[1].file.close()
        return pack

    def labels(self, route: str, frame: int) -> dict[str, Any]:
        """Every packed column of the frame: numbers as numpy scalars, fixed-size lists as arrays,
        `checkpoints` as an (n, 2) array of its true length, None where the manifest had null."""
        pack = self._pack(route)
        row = pack.rows.get(int(frame))
        if row is None:
            raise PackError(f"{self.pack_dir / self.files[route]}: no frame {frame} in route {route!r}")
        data = pack.chunk(row // CHUNK_FRAMES, self.cached_chunks)
        offset = row % CHUNK_FRAMES
        labels: dict[str, Any] = {}
        for name in pack.names:
            mask = data.get(f"\0{name}")
            if mask is not None and mask[offset]:
                labels[name] = None
            elif name == CHECKPOINTS:
                labels[name] = data[name][offset][: data[CHECKPOINTS_COUNT][offset]]
            elif name in pack.strings:
                labels[name] = data[name][offset].decode()
            else:
                labels[name] = data[name][offset]
        return labels

    def close(self) -> None:
        for pack in self._open.values():
            pack.file.close()
        self._open.clear()


@lru_cache(maxsize=8)
def _reader(pack_dir: str) -> PackReader:
    return PackReader(pack_dir)


def read_labels(pack_dir: str | os.PathLike[str], route: str, frame: int) -> dict[str, Any]:
    """One frame's labels (PackReader.labels) through a per-process reader of `pack_dir` that keeps
    its packs open between calls (each DataLoader worker process gets its own)."""
    return _reader(os.path.abspath(pack_dir)).labels(route, frame)
