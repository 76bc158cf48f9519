"""A manifest's `datacur` metadata, checked and read without pyarrow (datacur.parquet_footer).

`datacur index` needs the previous manifest's metadata, and whether its columns are still those it
was written with, before it knows whether anything changed; a re-index that changes nothing then
runs without importing pyarrow (docs/performance.md). datacur.manifest re-exports these names.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from datacur._version import __version__
from datacur.atomic import check_output_file
from datacur.errors import ManifestError, OutputError
from datacur.parquet_footer import Footer, FooterError, read_footer

#: Version 2: [x, y] points as float32 (version 1: float64; docs/manifest.md, "Schema versions").
#: Version 1 manifests are read, and written as version 2.
SCHEMA_VERSION = 2
METADATA_KEY = b"datacur"
SUPPORTED_SCHEMA_VERSIONS = frozenset({1, 2})
#: The footer key (beside METADATA_KEY) under which ManifestWriter records the `schema_digest` of
#: the Parquet schema it wrote (datacur.parquet_footer): a file whose columns were rewritten by
#: another tool that kept the metadata no longer matches it.
SCHEMA_DIGEST_KEY = b"datacur.schema_digest"


def parse_metadata(path: str | os.PathLike[str], raw: bytes | None) -> dict[str, Any]:
    """The `datacur` metadata document from its footer value `raw` (None: the key is absent);
    ManifestError naming `path` if it is absent, not JSON or of an unsupported schema version."""
    if raw is None:
        raise ManifestError(
            f"{path}: Parquet file without datacur metadata; create a manifest with `datacur index`"
        )
    try:
        metadata: dict[str, Any] = json.loads(raw)
    except ValueError:
        raise ManifestError(
            f"{path}: the datacur metadata is not valid JSON; re-create it with `datacur index`"
        ) from None
    version = metadata.get("schema_version") if isinstance(metadata, dict) else None
    if version not in SUPPORTED_SCHEMA_VERSIONS:
        raise ManifestError(
            f"{path}: manifest schema version {version!r} is not supported by datacur {__version__} "
            f"(supported: {sorted(SUPPORTED_SCHEMA_VERSIONS)}); upgrade datacur or re-index"
        )
    return metadata


def columns_as_written(footer: Footer) -> bool:
    """Whether the file's Parquet schema is the one ManifestWriter recorded when it wrote the file."""
    return footer.key_value.get(SCHEMA_DIGEST_KEY) == footer.schema_digest.encode()


def check_replaceable(output: Path) -> Footer | None:
    """OutputError if `output` exists and is not a datacur manifest: a typo in -o must not destroy data;
    and if it cannot become a file (an existing folder, a parent that is a file: check_output_file).
    Returns the footer of the manifest at `output` (None when there is none), read once for a
    caller that needs it too.

    A manifest of another schema version may be replaced: re-indexing is how it is upgraded.
    """
    check_output_file(output, "manifest.parquet")
    if not output.is_file():
        return None
    try:
        footer = read_footer(output)
    except (FooterError, OSError):
        footer = None
    if footer is None or METADATA_KEY not in footer.key_value:
        raise OutputError(
            f"{output} exists and is not a datacur manifest; remove it or choose another output"
        )
    return footer
