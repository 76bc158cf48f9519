"""The deterministic random draw of the label-change filter: a hash of (seed, route, frame).

    route_key = uint64, little-endian, of blake2b(route as UTF-8, digest_size=8)
    u         = splitmix64(splitmix64(seed) ^ route_key ^ splitmix64(frame))      (all mod 2**64)
    keep      = u < ceil(p * 2**64)        (exactly: u / 2**64 < p)

A decision depends on nothing but (seed, route, frame, p): not on row order, on the other routes,
on sharding or on the machine. polars' own `hash()` is not used because it is not stable across
versions. docs/filters.md states the same formula.
"""

from __future__ import annotations

import hashlib
import math
from fractions import Fraction

import numpy as np
import numpy.typing as npt
import polars as pl

MASK64 = (1 << 64) - 1
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
#: route_keys repeats one key per run of equal routes when there are at most 1 run in this many rows.
RUNS_PER_ROW = 8


def splitmix64(values: npt.ArrayLike) -> npt.NDArray[np.uint64]:
    """SplitMix64's finaliser (Steele et al. 2014) on a uint64 array, wrapping mod 2**64."""
    z = np.asarray(values, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = z + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * _MIX1
        z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def route_key(route: str) -> int:
    """The 64-bit key of one route id."""
    return int.from_bytes(hashlib.blake2b(route.encode("utf-8"), digest_size=8).digest(), "little")


def route_keys(routes: pl.Series) -> npt.NDArray[np.uint64]:
    """route_key of every row (hashed once per distinct route; a null route has key 0).

    A manifest keeps each route's rows together, so the keys are looked up once per run of equal
    routes and repeated (1M rows of 5,000 routes: ~20 ms instead of ~65 ms for a lookup per row,
    which rows in any other order still get)."""
    routes = routes.cast(pl.String)
    runs = routes.rle()
    if len(runs) <= len(routes) // RUNS_PER_ROW:
        run_routes = runs.struct.field("value").to_list()
        run_keys: dict[str | None, int] = {r: route_key(r) for r in set(run_routes) if r is not None}
        run_keys[None] = 0
        values = np.array([run_keys[route] for route in run_routes], dtype=np.uint64)
        return np.repeat(values, runs.struct.field("len").to_numpy())
    unique = routes.drop_nulls().unique()
    keys = pl.Series([route_key(route) for route in unique.to_list()], dtype=pl.UInt64)
    mapped = routes.replace_strict(unique, keys, default=0, return_dtype=pl.UInt64)
    return mapped.fill_null(0).to_numpy()


def retention_hash(routes: pl.Series, frames: pl.Series, seed: int) -> npt.NDArray[np.uint64]:
    """u for every row: uint64, uniform over [0, 2**64). Frames and seed are taken mod 2**64."""
    frame_values = frames.cast(pl.Int64).fill_null(0).to_numpy().astype(np.uint64)
    seed_value = splitmix64(np.array([seed & MASK64], dtype=np.uint64))[0]
    return splitmix64(seed_value ^ route_keys(routes) ^ splitmix64(frame_values))


def retention_mask(
    routes: pl.Series, frames: pl.Series, seed: int, probability: float
) -> npt.NDArray[np.bool_]:
    """True where the frame is retained with `probability` (0 keeps none, 1 keeps all)."""
    threshold = math.ceil(Fraction(probability) * (1 << 64))
    if threshold <= 0:
        return np.zeros(len(routes), dtype=bool)
    if threshold > MASK64:
        return np.ones(len(routes), dtype=bool)
    return retention_hash(routes, frames, seed) < np.uint64(threshold)
