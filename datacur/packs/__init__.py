"""HDF5 label packs (docs/hdf5.md): `export_packs` writes one `<route>.h5` per route of a manifest and
an index; `read_labels` / `PackReader` read one frame's labels back; the `hdf5` scanner
(datacur.scanners.hdf5_pack) indexes a pack folder into a manifest again. h5py is imported on use.

The reading and writing halves are imported when first asked for: the writing needs
pyarrow.compute (~70 ms of imports), the reading pyarrow and numpy (~0.14 s), which `datacur index`
would otherwise pay on every run for loading the hdf5 scanner to detect a dataset's format (a
re-index that finds nothing changed imports neither: datacur.parquet_footer).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from datacur.packs.layout import INDEX_NAME, PACK_SCHEMA_VERSION, pack_name

if TYPE_CHECKING:
    from datacur.packs.reading import PackError, PackReader, read_labels, read_pack
    from datacur.packs.writing import ExportSummary, export_packs

__all__ = [
    "INDEX_NAME",
    "PACK_SCHEMA_VERSION",
    "ExportSummary",
    "PackError",
    "PackReader",
    "export_packs",
    "pack_name",
    "read_labels",
    "read_pack",
]

_WRITING = ("ExportSummary", "export_packs")
_READING = ("PackError", "PackReader", "read_labels", "read_pack")


def __getattr__(name: str) -> object:
    if name in _WRITING:
        from datacur.packs import writing

        return getattr(writing, name)
    if name in _READING:
        from datacur.packs import reading

        return getattr(reading, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
