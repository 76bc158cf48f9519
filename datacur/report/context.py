"""What every section of the report reads: the manifest(s), their routes, and the label-change / kept flags."""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl

from datacur.labels import SPEED_CLASSES


@dataclass
class Context:
    """The loaded manifest (and the one compared with), plus values several sections share."""

    path: str
    frame: pl.DataFrame
    metadata: dict
    routes: pl.DataFrame
    label_change: pl.Series | None
    label_change_note: str
    kept: pl.Series | None
    other_path: str | None = None
    other: pl.DataFrame | None = None
    other_metadata: dict | None = None
    classes: tuple[float, ...] = SPEED_CLASSES
