"""The random retention draw: the documented formula, checked against a pure-Python reference, and
its independence of order, of the other routes and of sharding."""

import hashlib
import math

import numpy as np
import polars as pl
from hypothesis import given, settings
from hypothesis import strategies as st

from datacur.filters.hashing import MASK64, retention_hash, retention_mask, route_key, route_keys, splitmix64


def reference_splitmix64(x: int) -> int:
    z = (x + 0x9E3779B97F4A7C15) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def reference_u(seed: int, route: str, frame: int) -> int:
    key = int.from_bytes(hashlib.blake2b(route.encode("utf-8"), digest_size=8).digest(), "little")
    return reference_splitmix64(
        reference_splitmix64(seed & MASK64) ^ key ^ reference_splitmix64(frame & MASK64)
    )


ROUTES = ["Accident/Town12_Rep0_1_route0", "noScenarios/Town13_Rep3_x_route9", "Ünïcode/Town01_Rep0_ß", ""]


def test_splitmix64_matches_the_reference():
    values = [0, 1, 2, 12345, MASK64, 1 << 63, 0x9E3779B97F4A7C15]
    assert splitmix64(np.array(values, dtype=np.uint64)).tolist() == [reference_splitmix64(v) for v in values]


def test_splitmix64_known_value():
    # SplitMix64 seeded with 0 yields 0xE220A8397B1DCDAF first (Vigna's reference generator).
    assert reference_splitmix64(0) == 0xE220A8397B1DCDAF
    assert int(splitmix64(np.array([0], dtype=np.uint64))[0]) == 0xE220A8397B1DCDAF


def test_retention_hash_matches_the_documented_formula():
    rows = [(route, frame) for route in ROUTES for frame in (0, 1, 9, 10, 4095, 2**31 - 1)]
    routes = pl.Series([r for r, _ in rows])
    frames = pl.Series([f for _, f in rows], dtype=pl.Int32)
    for seed in (0, 1, 42, 2**64 - 1):
        got = retention_hash(routes, frames, seed).tolist()
        assert got == [reference_u(seed, r, f) for r, f in rows]


def test_route_key_is_the_little_endian_blake2b_digest():
    digest = hashlib.blake2b(b"Accident/Town12_Rep0_1_route0", digest_size=8).digest()
    assert route_key("Accident/Town12_Rep0_1_route0") == int.from_bytes(digest, "little")
    assert route_key("a") != route_key("b")


def test_keep_is_u_below_p_times_two_to_the_64():
    routes = pl.Series(["r"] * 5000)
    frames = pl.Series(range(5000))
    u = retention_hash(routes, frames, 7)
    for p in (0.0, 0.14, 0.5, 1.0):
        expected = [int(v) < math.ceil(p * 2**64) for v in u]
        assert retention_mask(routes, frames, 7, p).tolist() == expected


def test_extreme_probabilities():
    routes, frames = pl.Series(["a", "b"]), pl.Series([0, 1])
    assert retention_mask(routes, frames, 0, 0.0).tolist() == [False, False]
    assert retention_mask(routes, frames, 0, 1.0).tolist() == [True, True]


def test_share_is_close_to_p():
    n = 200_000
    routes = pl.Series([f"route{i % 97}" for i in range(n)])
    frames = pl.Series(np.arange(n) // 97)
    share = retention_mask(routes, frames, 0, 0.14).mean()
    assert abs(share - 0.14) < 4 * math.sqrt(0.14 * 0.86 / n)


def test_larger_p_keeps_a_superset():
    routes, frames = pl.Series(["x"] * 3000), pl.Series(range(3000))
    low, high = retention_mask(routes, frames, 3, 0.1), retention_mask(routes, frames, 3, 0.3)
    assert not (low & ~high).any() and high.sum() > low.sum()


rows = st.lists(
    st.tuples(st.sampled_from(ROUTES + ["S/Town10HD_Rep1_a", "S/Town12_Rep0_b"]), st.integers(0, 5000)),
    min_size=1,
    max_size=60,
    unique=True,
)


@settings(max_examples=60, deadline=None)
@given(rows=rows, seed=st.integers(0, 2**64 - 1), order=st.randoms(use_true_random=False))
def test_decisions_depend_only_on_seed_route_and_frame(rows, seed, order):
    routes = pl.Series([r for r, _ in rows])
    frames = pl.Series([f for _, f in rows], dtype=pl.Int32)
    base = dict(zip(rows, retention_hash(routes, frames, seed).tolist(), strict=True))
    shuffled = list(rows)
    order.shuffle(shuffled)
    subset = shuffled[: max(1, len(shuffled) // 2)]  # another shard: some rows, other routes absent
    got = retention_hash(pl.Series([r for r, _ in subset]), pl.Series([f for _, f in subset]), seed)
    assert dict(zip(subset, got.tolist(), strict=True)) == {row: base[row] for row in subset}


def test_two_seeds_give_different_draws():
    routes, frames = pl.Series(["a"] * 1000), pl.Series(range(1000))
    a, b = retention_mask(routes, frames, 0, 0.5), retention_mask(routes, frames, 1, 0.5)
    assert (a != b).sum() > 300
    assert (retention_mask(routes, frames, 0, 0.5) == a).all()


def test_known_answers():
    # Frozen values of the documented formula: a change here changes every filtered dataset.
    route = "Accident/Town12_Rep0_1044_0_route0_11_27_14_03_59"
    assert route_key(route) == 0xE5B78523B75A63EC
    routes, frames = pl.Series([route] * 3), pl.Series([0, 10, 11])
    assert retention_hash(routes, frames, 0).tolist() == [
        0xBB8409950916F18A,
        0x4CF03AD58149FA70,
        0xFAB0857AB4D14BC7,
    ]
    assert retention_hash(routes, frames, 1).tolist() == [
        0xD25E4DF466E467CA,
        0x0C51B2CBBFC56572,
        0xB49E904F93CB01A0,
    ]
    # 0x4CF0... / 2**64 = 0.3005: frame 10 is kept at p = 0.31, not at p = 0.30.
    assert retention_mask(routes, frames, 0, 0.31).tolist() == [False, True, False]
    assert retention_mask(routes, frames, 0, 0.30).tolist() == [False, False, False]


@settings(max_examples=60, deadline=None)
@given(
    runs=st.lists(st.tuples(st.sampled_from([*ROUTES, None]), st.integers(1, 40)), min_size=0, max_size=12),
    order=st.randoms(use_true_random=False),
)
def test_route_keys_are_the_same_in_runs_and_in_any_order(runs, order):
    # Rows of a route together (a key per run, repeated) or shuffled (a lookup per row): the
    # same key for every row; a null route has key 0.
    routes = [route for route, length in runs for _ in range(length)]
    expected = [0 if route is None else route_key(route) for route in routes]
    assert route_keys(pl.Series(routes, dtype=pl.String)).tolist() == expected
    shuffled = list(zip(routes, expected, strict=True))
    order.shuffle(shuffled)
    got = route_keys(pl.Series([route for route, _ in shuffled], dtype=pl.String))
    assert got.tolist() == [key for _, key in shuffled]
