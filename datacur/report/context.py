"""What every section of the report reads: the manifest(s), their routes, and the label-change / kept flags."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import polars as pl

from datacur.labels import SPEED_CLASSES


@dataclass
class Context:
    """The loaded manifest (and the one compared with), plus values several sections share."""

    path: str
    frame: pl.DataFrame
    metadata: dict[str, Any]
    routes: pl.DataFrame
    label_change: pl.Series | None
    label_change_note: str
    #: the label-change test's parameters the flags were computed with (the filter's, or its defaults)
    label_change_parameters: dict[str, Any]
    kept: pl.Series | None
    other_path: str | None = None
    other: pl.DataFrame | None = None
    other_metadata: dict[str, Any] | None = None
    classes: tuple[float, ...] = SPEED_CLASSES
