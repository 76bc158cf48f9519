"""The `hdf5` scanner: a folder of datacur label packs (`datacur export --format hdf5`, docs/hdf5.md)
indexed back into a manifest, each packed column identical to the exported manifest's.

Routes are the packs (`*.h5` at any depth); the manifest's columns are the required ones plus every
packed column, with the types recorded in the folder's `index.json`. A pack that is not a datacur
pack, has another pack schema version or is truncated becomes a route error naming the file.
"""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from datacur.errors import ScanError
from datacur.packs.layout import INDEX_NAME, SUFFIX, decode_schema
from datacur.scanners import RouteScan, Scanner
from datacur.scanners.walk import manifest_text, undecodable_names

if TYPE_CHECKING:  # format detection loads every scanner: this one imports pyarrow only to read packs
    import pyarrow as pa


def _index(root: Path) -> dict[str, Any] | None:
    try:
        document = json.loads((root / INDEX_NAME).read_text())
    except (OSError, ValueError):
        return None
    return document if isinstance(document, dict) and "datacur_packs" in document else None


_EXPORT = "`datacur export MANIFEST --format hdf5 -o FOLDER`"


def _index_problem(root: Path) -> str:
    """Why the index.json of `root` is not a datacur pack index, in one line."""
    path = root / INDEX_NAME
    where = manifest_text(str(path))
    if not path.is_file():
        return (
            f"{manifest_text(str(root))}: no datacur {INDEX_NAME}; not a folder of label packs "
            f"(write one with {_EXPORT})"
        )
    try:
        json.loads(path.read_text())
    except OSError as error:
        return f"{where}: cannot be read ({error.strerror or error})"
    except ValueError:
        return f"{where}: not JSON (empty or truncated?); re-export the packs with {_EXPORT}"
    return f"{where}: not a datacur pack index (no 'datacur_packs' key); re-export the packs with {_EXPORT}"


def _packed_schema(root: Path, index: dict[str, Any]) -> tuple[pa.Schema, float]:
    """The packed columns' schema and the fps an index.json records; ScanError naming the file and
    the key when one is missing or unreadable."""
    where = manifest_text(str(root / INDEX_NAME))
    fps = index.get("fps") or 0.0
    if isinstance(fps, bool) or not isinstance(fps, int | float):
        raise ScanError(f"{where}: 'fps' is {fps!r}, not a number; re-export the packs with {_EXPORT}")
    text = index.get("arrow_schema")
    if not isinstance(text, str):
        raise ScanError(f"{where}: no 'arrow_schema' text; re-export the packs with {_EXPORT}")
    try:
        return decode_schema(text), float(fps)
    except Exception as error:  # binascii.Error, pyarrow's ArrowInvalid: any undecodable text
        raise ScanError(
            f"{where}: 'arrow_schema' cannot be decoded ({error}); re-export the packs with {_EXPORT}"
        ) from None


def pack_manifest_schema(packed: pa.Schema | None) -> pa.Schema:
    """The required columns (with the packed type where a required column was packed), then the
    other packed columns in their exported order (None: none packed)."""
    import pyarrow as pa

    from datacur.schema import base_fields

    packed = packed if packed is not None else pa.schema([])
    fields = [packed.field(f.name) if f.name in packed.names else f for f in base_fields()]
    names = {f.name for f in fields}
    return pa.schema(fields + [f for f in packed if f.name not in names])


class Hdf5PackScanner(Scanner):
    """Scanner for folders of datacur label packs."""

    name = "hdf5"
    fps = 0.0  # unknown until configured: the packs' source fps

    def __init__(self) -> None:
        self.packed: pa.Schema | None = None  # the packed columns, once configured

    def configure(self, params: dict[str, Any], roots: list[Path]) -> Hdf5PackScanner:
        """A copy with the packed columns' schema read from the roots' index.json (all the same)."""
        configured = copy.copy(self)
        schemas = []
        for root in roots:
            index = _index(root)
            if index is None:
                raise ScanError(_index_problem(root))
            schema, fps = _packed_schema(root, index)
            schemas.append(schema)
            configured.fps = fps
        if any(schema != schemas[0] for schema in schemas):
            raise ScanError("the pack folders hold different columns; index them separately")
        configured.packed = schemas[0]
        return configured

    def schema(self) -> pa.Schema:
        return pack_manifest_schema(self.packed)

    def detect(self, root: Path) -> bool:
        return _index(root) is not None

    def find_routes(self, root: Path) -> list[Path]:
        found: list[Path] = []
        for folder, subfolders, files in os.walk(root):
            subfolders[:] = [name for name in subfolders if not name.startswith(".")]
            found += [Path(folder) / n for n in files if n.endswith(SUFFIX) and not n.startswith(".")]
        return sorted(found, key=lambda p: p.parts)

    def fingerprint(self, route_dir: Path) -> str:
        stat = os.stat(route_dir)
        return f"{stat.st_size}:{stat.st_mtime_ns}"

    def scan_route(self, root: Path, route_dir: Path) -> RouteScan:
        import pyarrow as pa

        from datacur.packs.reading import PackError, read_pack
        from datacur.scanners.columns import frame_counts

        relative = Path(route_dir).relative_to(root).as_posix()
        info: dict[str, Any] = {
            "route": manifest_text(relative),
            "root": manifest_text(str(root)),
            "pack": manifest_text(relative),
            "disk_bytes": os.stat(route_dir).st_size,
            "undecodable_names": undecodable_names(relative.split("/")),
        }
        schema = self.schema()
        try:
            packed, attributes = read_pack(route_dir)
        except PackError as error:
            info.update(frames=0, error=manifest_text(str(error)))
            return RouteScan(schema.empty_table(), info)
        if self.packed is None or packed.schema != self.packed:
            info.update(frames=0, error=manifest_text(f"{route_dir}: its columns differ from {INDEX_NAME}'s"))
            return RouteScan(schema.empty_table(), info)
        source = attributes.get("route_info") or {}
        route = str(attributes["route"])
        constants = {
            "root": manifest_text(str(root)),
            "route": route,
            "scenario": source.get("scenario"),
            "town": source.get("town"),
            "route_status": source.get("status"),
        }
        count = packed.num_rows
        arrays = []
        for field in schema:
            if field.name in packed.schema.names:
                arrays.append(packed[field.name])
            elif field.name in constants:
                arrays.append(pa.array([constants[field.name]] * count, type=field.type))
            else:
                arrays.append(pa.nulls(count, type=field.type))
        table = pa.Table.from_arrays(arrays, schema=schema)
        errors: list[tuple[str, str] | None] = [None] * count
        if "valid" in packed.schema.names:
            kinds = (
                packed["error_kind"] if "error_kind" in packed.schema.names else pa.nulls(count, pa.string())
            )
            # Not pyarrow.compute: loading this scanner (format detection) would import it (~70 ms).
            for row, (valid, kind) in enumerate(
                zip(packed["valid"].to_pylist(), kinds.to_pylist(), strict=True)
            ):
                if valid is not True:  # false or null
                    errors[row] = (kind or "invalid", "")
        info.update(
            {k: v for k, v in source.items() if k not in info and k not in ("fingerprint", "error")},
            route=route,
            **frame_counts(errors),
            error=None if count else "the pack holds no frames",
        )
        return RouteScan(table, info)


SCANNER = Hdf5PackScanner()
