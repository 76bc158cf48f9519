"""DistributedWeightedSampler: determinism, disjoint equal ranks, replica-count independence,
frequencies that follow the weights, no repeats without replacement, bad weights."""

from collections import Counter

import numpy as np
import polars as pl
import pytest
from hypothesis import given
from hypothesis import strategies as st

from datacur.errors import ManifestError
from datacur.training import DistributedWeightedSampler, manifest_weights


def ranks(weights, replicas, epoch=0, **options):
    out = []
    for rank in range(replicas):
        sampler = DistributedWeightedSampler(weights, num_replicas=replicas, rank=rank, **options)
        sampler.set_epoch(epoch)
        out.append(list(sampler))
    return out


def interleave(per_rank):
    """The padded draw the ranks share: position p is rank p % R's (p // R)-th index."""
    replicas = len(per_rank)
    return [per_rank[p % replicas][p // replicas] for p in range(replicas * len(per_rank[0]))]


def test_same_seed_and_epoch_give_the_same_draw_and_epochs_differ():
    weights = np.arange(1, 51, dtype=float)
    a, b = DistributedWeightedSampler(weights, seed=3), DistributedWeightedSampler(weights, seed=3)
    assert list(a) == list(b)
    a.set_epoch(1)
    assert list(a) != list(b)
    b.set_epoch(1)
    assert list(a) == list(b)
    assert list(DistributedWeightedSampler(weights, seed=4)) != list(
        DistributedWeightedSampler(weights, seed=3)
    )
    assert all(type(i) is int for i in a)


@given(
    n=st.integers(1, 60),
    samples=st.integers(1, 130),
    replicas=st.integers(1, 9),
    replacement=st.booleans(),
    seed=st.integers(0, 2**32),
    epoch=st.integers(0, 5),
)
def test_ranks_are_equal_length_disjoint_by_position_and_share_one_draw(
    n, samples, replicas, replacement, seed, epoch
):
    weights = np.linspace(0.5, 2.0, n)
    if not replacement:
        samples = min(samples, n)
    per_rank = ranks(weights, replicas, epoch, num_samples=samples, replacement=replacement, seed=seed)
    length = -(-samples // replicas)
    assert [len(r) for r in per_rank] == [length] * replicas
    reference = DistributedWeightedSampler(weights, num_samples=samples, replacement=replacement, seed=seed)
    draw = reference.draw(epoch).tolist()
    padded = interleave(per_rank)
    # every position of the padded draw belongs to exactly one rank; the first num_samples are the draw
    assert padded[:samples] == draw
    # the padding repeats the draw from its start, fewer than num_replicas positions
    assert padded[samples:] == (draw * replicas)[: len(padded) - samples]
    assert len(padded) - samples < replicas


@given(
    n=st.integers(2, 40),
    samples=st.integers(1, 100),
    replicas=st.lists(st.integers(1, 8), min_size=2, max_size=4),
    replacement=st.booleans(),
    seed=st.integers(0, 1000),
)
def test_the_multiset_of_an_epoch_does_not_depend_on_the_number_of_replicas(
    n, samples, replicas, replacement, seed
):
    weights = np.arange(n, dtype=float) % 5 + 0.25
    if not replacement:
        samples = min(samples, n)
    seen = set()
    for r in replicas:
        per_rank = ranks(weights, r, num_samples=samples, replacement=replacement, seed=seed)
        first = interleave(per_rank)[:samples]
        seen.add(tuple(sorted(Counter(first).items())))
    assert len(seen) == 1


def test_four_to_eight_gpus_see_the_same_epoch():
    weights = np.random.default_rng(0).random(1000)
    four = Counter(i for rank in ranks(weights, 4, epoch=7, seed=5) for i in rank)
    eight = Counter(i for rank in ranks(weights, 8, epoch=7, seed=5) for i in rank)
    assert four == eight  # 1000 is a multiple of 4 and 8: no padding, all positions count


def test_without_replacement_no_index_repeats_and_zero_weights_are_never_drawn():
    weights = np.array([0.0, 1.0, 5.0, 0.0, 2.0, 3.0, 0.5])
    for epoch in range(20):
        sampler = DistributedWeightedSampler(weights, replacement=False, num_samples=5)
        sampler.set_epoch(epoch)
        drawn = list(sampler)
        assert len(set(drawn)) == 5
        assert not {0, 3} & set(drawn)
    per_rank = ranks(weights, 2, replacement=False, num_samples=4)
    assert not set(per_rank[0]) & set(per_rank[1])  # disjoint as sets too, with R dividing num_samples
    with pytest.raises(ValueError, match="only 5 have a positive weight"):
        DistributedWeightedSampler(weights, replacement=False, num_samples=6)


def chi_square_critical(df: int) -> float:
    """Upper 0.1% point of chi-square (Wilson-Hilferty)."""
    z = 3.090232
    return df * (1 - 2 / (9 * df) + z * (2 / (9 * df)) ** 0.5) ** 3


@pytest.mark.parametrize("replicas", [1, 3])
def test_frequencies_follow_the_weights(replicas):
    weights = np.array([1.0, 2.0, 0.0, 4.0, 8.0, 0.5, 16.0, 2.5])
    expected_share = weights / weights.sum()
    counts = np.zeros(weights.size)
    samples = 30_000
    for epoch in range(3):
        for rank in ranks(weights, replicas, epoch, num_samples=samples, seed=11):
            np.add.at(counts, rank, 1)
    total = counts.sum()
    assert counts[2] == 0
    positive = weights > 0
    expected = expected_share[positive] * total
    statistic = (((counts[positive] - expected) ** 2) / expected).sum()
    assert statistic < chi_square_critical(int(positive.sum()) - 1)
    # and the test has power: uniform draws would fail it by far
    uniform = np.full(positive.sum(), total / positive.sum())
    assert (((uniform - expected) ** 2) / expected).sum() > 100 * chi_square_critical(int(positive.sum()) - 1)


def test_weighted_order_without_replacement_puts_heavy_indices_first():
    weights = np.array([1.0] * 9 + [100.0])
    firsts = Counter()
    for epoch in range(400):
        s = DistributedWeightedSampler(weights, replacement=False)
        firsts[s.draw(epoch)[0]] += 1
    assert 0.87 < firsts[9] / 400 < 0.97  # P(first = 9) = 100 / 109 = 0.917


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        ([1.0, -0.5, 2.0], r"contain 1 negative value \(first: -0.5 at index 1\)$"),
        ([1.0, float("nan")], "NaN"),
        ([0.0, 0.0], "all zero"),
        ([1.0, float("inf")], "infinite"),
        ([], "empty"),
        ([[1.0, 2.0]], "one-dimensional"),
        (["a", "b"], "numbers"),
    ],
)
def test_bad_weights_are_a_clear_value_error(weights, message):
    with pytest.raises(ValueError, match=message):
        DistributedWeightedSampler(weights)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"num_replicas": 0}, "num_replicas"),
        ({"num_replicas": 2, "rank": 2}, "rank"),
        ({"num_samples": 0}, "num_samples"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_options_are_a_value_error(options, message):
    with pytest.raises(ValueError, match=message):
        DistributedWeightedSampler([1.0, 2.0], **options)


def test_weights_from_a_manifest_column(tmp_path):
    from datacur.manifest import write_manifest

    frame = pl.DataFrame({"route": ["a", "a", "b"], "frame": [0, 1, 0], "sample_weight": [0.5, 0.0, 2.0]})
    path = write_manifest(frame, tmp_path / "m.parquet", {"schema_version": 1, "lineage": []})
    assert manifest_weights(path).tolist() == [0.5, 0.0, 2.0]
    assert manifest_weights(frame).tolist() == [0.5, 0.0, 2.0]
    unweighted = write_manifest(frame.drop("sample_weight"), tmp_path / "n.parquet", {"schema_version": 1})
    with pytest.raises(ManifestError, match="--write-column"):
        manifest_weights(unweighted)
    with pytest.raises(ValueError, match="NaN"):
        manifest_weights(frame.with_columns(sample_weight=pl.Series([1.0, None, 2.0])))
    with pytest.raises(ValueError, match="negative"):
        manifest_weights(frame.with_columns(sample_weight=pl.Series([1.0, -1.0, 2.0])))
