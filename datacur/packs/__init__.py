"""HDF5 label packs (docs/hdf5.md): `export_packs` writes one `<route>.h5` per route of a manifest and
an index; `read_labels` / `PackReader` read one frame's labels back; the `hdf5` scanner
(datacur.scanners.hdf5_pack) indexes a pack folder into a manifest again. h5py is imported on use."""

from __future__ import annotations

from datacur.packs.layout import INDEX_NAME, PACK_SCHEMA_VERSION, pack_name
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
