"""A weighted sampler that works under distributed data parallel training (DDP).

PyTorch has `WeightedRandomSampler` (one process) and `DistributedSampler` (shards, no weights), but
not both at once (pytorch/pytorch#77154). `DistributedWeightedSampler` is that missing piece, in
plain numpy: any object with `__iter__` and `__len__` is a valid `sampler=` of a torch `DataLoader`.

The rule, per epoch (docs/training.md states it with its trade-off):

1. One draw of `num_samples` indices from the weights, by a generator seeded by (seed, epoch): with
   replacement, i.i.d. draws with probability w_i / sum(w); without, a weighted random order of the
   indices with positive weight (Efraimidis-Spirakis keys u^(1/w)), cut after `num_samples`.
   Every rank computes the same draw; it does not depend on `num_replicas` or `rank`.
2. If `num_replicas` does not divide `num_samples`, the draw is padded to the next multiple of
   `num_replicas` by repeating its first positions (at most `num_replicas - 1` of them), as torch's
   `DistributedSampler` pads, so that every rank has the same length (DDP needs equal step counts).
3. Rank r takes positions r, r + R, r + 2R, ... of the padded draw.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from datacur.wording import plural

if TYPE_CHECKING:
    import polars as pl


def validate_weights(weights: Sequence[float] | npt.NDArray[Any]) -> npt.NDArray[np.float64]:
    """The weights as a 1-D float64 array; ValueError if empty, not 1-D, NaN, infinite, negative or all zero."""
    try:
        array = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("sample weights must be numbers") from None
    if array.ndim != 1:
        raise ValueError(f"sample weights must be one-dimensional, got shape {array.shape}")
    if array.size == 0:
        raise ValueError("sample weights are empty: there is nothing to sample")
    bad = np.isnan(array)
    if bad.any():
        raise ValueError(
            f"sample weights contain {int(bad.sum()):,} NaN (first at index {int(bad.argmax())})"
        )
    bad = np.isinf(array)
    if bad.any():
        raise ValueError(
            f"sample weights contain {int(bad.sum()):,} infinite values (first at index {int(bad.argmax())})"
        )
    bad = array < 0
    if bad.any():
        first = int(bad.argmax())
        raise ValueError(
            f"sample weights contain {plural(int(bad.sum()), 'negative value')} (first: {float(array[first])!r} "
            f"at index {first})"
        )
    if not (array > 0).any():
        raise ValueError("sample weights are all zero: no index can be drawn")
    return array


def _positive_int(value: int, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class DistributedWeightedSampler:
    """Indices drawn by weight, the same draw shared out over `num_replicas` ranks.

    weights       per-index sampling weights (>= 0, finite, not all zero), e.g. `manifest_weights(path)`
    num_replicas  number of ranks (DDP world size); rank is this process's rank in [0, num_replicas)
    num_samples   indices drawn per epoch over all ranks [default: len(weights)]
    replacement   draw with replacement (default) or without (then num_samples <= positive weights)
    seed          with the epoch (`set_epoch`), seeds the draw: same (seed, epoch), same draw
    """

    def __init__(
        self,
        weights: Sequence[float] | npt.NDArray[Any],
        num_replicas: int = 1,
        rank: int = 0,
        num_samples: int | None = None,
        replacement: bool = True,
        seed: int = 0,
    ):
        self.weights = validate_weights(weights)
        self.num_replicas = _positive_int(num_replicas, "num_replicas")
        self.rank = _positive_int(rank, "rank", minimum=0)
        if self.rank >= self.num_replicas:
            raise ValueError(f"rank must be in [0, {self.num_replicas}), got {rank}")
        self.num_samples = (
            self.weights.size if num_samples is None else _positive_int(num_samples, "num_samples")
        )
        self.replacement = bool(replacement)
        positive = int((self.weights > 0).sum())
        if not self.replacement and self.num_samples > positive:
            raise ValueError(
                f"cannot draw {self.num_samples:,} indices without replacement: only {positive:,} have a "
                "positive weight; lower num_samples or draw with replacement"
            )
        self.seed = _positive_int(seed, "seed", minimum=0)
        self.epoch = 0
        self._last_positive = int(np.flatnonzero(self.weights > 0)[-1])
        #: positions per rank, the same on every rank: ceil(num_samples / num_replicas)
        self.per_rank = -(-self.num_samples // self.num_replicas)
        #: the padded draw's length, a multiple of num_replicas
        self.total_size = self.per_rank * self.num_replicas
        #: positions repeated from the start of the draw to make the ranks equal (< num_replicas)
        self.padding = self.total_size - self.num_samples

    def set_epoch(self, epoch: int) -> None:
        """Use the draw of `epoch` from now on (call it at the start of every epoch, on every rank)."""
        self.epoch = _positive_int(epoch, "epoch", minimum=0)

    def draw(self, epoch: int | None = None) -> npt.NDArray[np.int64]:
        """The epoch's draw over all ranks, `num_samples` indices (int64), before padding."""
        epoch = self.epoch if epoch is None else _positive_int(epoch, "epoch", minimum=0)
        generator = np.random.Generator(np.random.PCG64(np.random.SeedSequence([self.seed, epoch])))
        if self.replacement:
            cumulative = np.cumsum(self.weights)
            # u in [0, total): the first index whose cumulative weight exceeds u; never a zero weight
            u = generator.random(self.num_samples) * cumulative[-1]
            drawn = np.searchsorted(cumulative, u, side="right")
            # the minimum guards float rounding at the top (numpy types a ufunc's result as Any)
            capped: npt.NDArray[np.int64] = np.minimum(drawn, self._last_positive).astype(np.int64)
            return capped
        # Efraimidis-Spirakis: key_i = log(u_i) / w_i; sorting keys in descending order gives a weighted
        # random order without replacement (zero weights get -inf and come last, never drawn).
        with np.errstate(divide="ignore"):
            keys = np.log(generator.random(self.weights.size)) / self.weights
        keys[self.weights == 0] = -np.inf
        top = np.argpartition(-keys, self.num_samples - 1)[: self.num_samples]
        return top[np.argsort(-keys[top], kind="stable")].astype(np.int64)

    def rank_indices(self, epoch: int | None = None) -> npt.NDArray[np.int64]:
        """This rank's indices for the epoch, `per_rank` of them, in order."""
        drawn = self.draw(epoch)
        padded = np.resize(drawn, self.total_size)  # repeats the draw from its start: the padding
        return padded[self.rank :: self.num_replicas]

    def __iter__(self) -> Iterator[int]:
        return iter(self.rank_indices().tolist())

    def __len__(self) -> int:
        return self.per_rank


def manifest_weights(
    manifest: str | os.PathLike[str] | pl.DataFrame, column: str = "sample_weight"
) -> npt.NDArray[np.float64]:
    """The sampling weights of a manifest's rows (file order, as `ManifestDataset` reads them), from a
    column, by default `sample_weight` from `datacur weights --write-column`; validated like the
    sampler's (a null weight counts as NaN). `manifest` is a path or a polars DataFrame."""
    import polars as pl

    from datacur.manifest import read_manifest, require_columns, scan_manifest

    if isinstance(manifest, pl.DataFrame):
        require_columns(manifest.columns, [column], "sampling weights")
        series = manifest[column]
    else:
        present = scan_manifest(manifest).collect_schema().names()
        hint = (
            "add it with `datacur weights MANIFEST --write-column OUT.parquet`"
            if column == "sample_weight"
            else None
        )
        require_columns(present, [column], "sampling weights", hint)
        series = read_manifest(manifest, columns=[column])[column]
    return validate_weights(series.cast(pl.Float64).fill_null(float("nan")).to_numpy())
