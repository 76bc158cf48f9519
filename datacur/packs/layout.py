"""The label-pack layout (docs/hdf5.md): names, the schema version, which columns go in, and where
a route's pack lives. Only the standard library at import (pyarrow in the functions that need it),
so every scanner can import it cheaply (format detection loads them all)."""

from __future__ import annotations

import base64
from typing import TYPE_CHECKING
from urllib.parse import quote

if TYPE_CHECKING:
    import pyarrow as pa

#: Version of the pack layout; a pack of another version is refused with a message.
PACK_SCHEMA_VERSION = 2
#: Root attribute that marks a datacur label pack; its value is PACK_SCHEMA_VERSION.
PACK_ATTRIBUTE = "datacur_pack"
#: The index of a pack folder: one JSON document listing the packs.
INDEX_NAME = "index.json"
SUFFIX = ".h5"
#: The pack's three datasets, frame as the first axis, so one frame's labels are one read of each:
#: every per-frame column except `checkpoints` as one field of the compound `labels` dataset (a
#: numpy structured array, each field of the column's exact dtype), the padded checkpoints, and one
#: bool field per column with nulls in the compound `nulls` dataset (absent when nothing is null).
LABELS = "labels"
NULLS = "nulls"
#: The variable-length `checkpoints` column: padded points (their own dataset) and the true count
#: per frame (a field of `labels`).
CHECKPOINTS = "checkpoints"
CHECKPOINTS_COUNT = "checkpoints_count"
#: Per-frame strings packed as well, so an invalid frame keeps its reason.
PACKED_STRINGS = ("error", "error_kind")
#: Rows per chunk along the frame axis (a chunk is the unit HDF5 decompresses).
CHUNK_FRAMES = 256


def packable(field: pa.Field) -> bool:
    """Whether a manifest column goes into the packs: numeric, boolean, a fixed-size list of
    numbers or booleans, `checkpoints` (list of [x, y]), or one of PACKED_STRINGS."""
    import pyarrow as pa

    kind = field.type
    if field.name == CHECKPOINTS:
        return bool(pa.types.is_list(kind) and pa.types.is_fixed_size_list(kind.value_type))
    if field.name in PACKED_STRINGS:
        return bool(pa.types.is_string(kind) or pa.types.is_large_string(kind))
    if pa.types.is_fixed_size_list(kind):
        kind = kind.value_type
    return bool(pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_boolean(kind))


def pack_name(route: str) -> str:
    """The pack's path inside the pack folder, `<route>.h5`: the route's `/`-separated parts become
    sub-folders; a part that is empty, `.` or `..`, or holds `%` or `\\`, is percent-escaped."""
    parts = []
    for part in route.split("/"):
        if part in ("", ".", "..") or "%" in part or "\\" in part:
            part = quote(part, safe="") if part not in ("", ".", "..") else part.replace(".", "%2E") or "%"
        parts.append(part)
    return "/".join(parts) + SUFFIX


def encode_schema(schema: pa.Schema) -> str:
    return base64.b64encode(schema.remove_metadata().serialize().to_pybytes()).decode()


def decode_schema(text: str) -> pa.Schema:
    import pyarrow as pa

    return pa.ipc.read_schema(pa.py_buffer(base64.b64decode(text)))
