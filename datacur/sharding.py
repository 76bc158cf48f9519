"""Shards: a stable split of a dataset's route folders, so N array tasks index it exactly once.

A route belongs to shard `blake2b(route) mod N`, `route` being its path relative to the dataset root
as the manifest writes it (`Accident/Town12_Rep0_...`). The hash does not depend on the machine,
the process, the order the folders are listed in, or on the other routes, so every task of an
array picks its own routes without talking to the others, and `datacur merge` puts them back.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from datacur.errors import ScanError

#: The SLURM job-array variables `--shard slurm` reads (sbatch sets them in every array task).
SLURM_VARIABLES = ("SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT", "SLURM_ARRAY_TASK_MIN")


def shard_of(route: str, count: int) -> int:
    """The shard (0 .. count-1) of the route with relative path `route`."""
    digest = hashlib.blake2b(route.encode("utf-8", "surrogateescape"), digest_size=8).digest()
    return int.from_bytes(digest, "big") % count


@dataclass(frozen=True)
class Shard:
    """Shard `index` of `count` (0-based)."""

    index: int
    count: int

    def __post_init__(self) -> None:
        if self.count < 1 or not 0 <= self.index < self.count:
            raise ScanError(
                f"shard {self.index}/{self.count}: expected I/N with N >= 1 and 0 <= I < N "
                "(shards are numbered from 0)"
            )

    def contains(self, route: str) -> bool:
        return shard_of(route, self.count) == self.index

    def format(self) -> str:
        return f"{self.index}/{self.count}"

    def to_json(self) -> dict[str, int]:
        """How the manifest's metadata records it (key `shard`)."""
        return {"index": self.index, "count": self.count}

    @classmethod
    def from_json(cls, value: Any) -> Shard | None:
        """The shard a manifest's metadata records, None for a manifest of a whole dataset."""
        if not isinstance(value, dict):
            return None
        return cls(int(value["index"]), int(value["count"]))


def parse_shard(text: str, environ: Mapping[str, str] | None = None) -> Shard:
    """`I/N` (0-based), or `slurm`: I and N from the job array's variables (see `slurm_shard`).

    ScanError with what to do for anything else.
    """
    text = text.strip()
    if text.lower() == "slurm":
        return slurm_shard(os.environ if environ is None else environ)
    index, slash, count = text.partition("/")
    if not slash or not index.strip().isdigit() or not count.strip().isdigit():
        raise ScanError(f"expected I/N (e.g. 0/8, shards numbered from 0) or slurm, got {text!r}")
    return Shard(int(index), int(count))


def slurm_shard(environ: Mapping[str, str]) -> Shard:
    """The shard of this SLURM array task: I = (TASK_ID - TASK_MIN) / TASK_STEP, N = TASK_COUNT.

    `sbatch --array=0-7` and `--array=1-8` both give shards 0..7 of 8; `--array=0-14:2` too. A list
    with gaps (`--array=1,5,7`) gives an index outside 0..N-1: a ScanError, as is a variable that
    is unset or not a number.
    """
    values: dict[str, int] = {}
    for name in (*SLURM_VARIABLES, "SLURM_ARRAY_TASK_STEP"):
        raw = environ.get(name)
        if raw is None:
            if name in ("SLURM_ARRAY_TASK_MIN", "SLURM_ARRAY_TASK_STEP"):
                continue
            raise ScanError(
                f"--shard slurm: {name} is not set; run it in a job array (sbatch --array=0-N), "
                "or give the shard as I/N"
            )
        try:
            values[name] = int(raw)
        except ValueError:
            raise ScanError(f"--shard slurm: {name}={raw!r} is not a whole number") from None
    offset = values.get("SLURM_ARRAY_TASK_ID", 0) - values.get("SLURM_ARRAY_TASK_MIN", 0)
    step = max(1, values.get("SLURM_ARRAY_TASK_STEP", 1))
    count = values["SLURM_ARRAY_TASK_COUNT"]
    if offset < 0 or offset % step or not 0 <= offset // step < count:
        raise ScanError(
            f"--shard slurm: array task {values['SLURM_ARRAY_TASK_ID']} is not one of "
            f"{count} evenly spaced tasks from SLURM_ARRAY_TASK_MIN; submit a contiguous "
            f"array such as --array=0-{count - 1}"
        )
    return Shard(offset // step, count)
