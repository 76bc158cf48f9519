"""compute_weights: hand-computed counts and weights, the paper's weights, class 0, bad input."""

import json

import numpy as np
import polars as pl
import pytest
from hypothesis import given
from hypothesis import strategies as st

from datacur.class_weights import (
    balanced_weights,
    effective_number_weights,
    effective_numbers,
    inverse_sqrt_weights,
)
from datacur.errors import DatacurError, ManifestError, OutputError, PluginError
from datacur.labels import SPEED_CLASSES
from datacur.weighting import (
    DEFAULT_ANALYZERS,
    NOTE,
    compute_weights,
    label_table,
    needed_columns,
    with_weight_columns,
    write_weights_json,
)

PAPER_WEIGHTS = [0.29, 1.30, 0.69, 0.81, 4.43, 4.76, 3.90, 2.41]


def hand_frame() -> pl.DataFrame:
    """3 braking frames, one at 2 m/s, two at 9 m/s, one at 25 m/s; one invalid frame; one bad label."""
    return pl.DataFrame(
        {
            "route": ["r"] * 9,
            "scenario": ["A", "A", "A", "B", "B", "B", "B", "B", "B"],
            "frame": list(range(9)),
            "valid": [True, True, True, True, True, True, True, False, True],
            "target_speed": [0.0, 5.0, None, 2.0, 9.0, 9.0, 25.0, None, -3.0],
            "brake": [True, True, True, False, False, False, False, None, False],
            "speed": [0.0, 3.0, 0.0, 2.0, 8.0, 9.0, 20.0, None, 1.0],
            "light_hazard": [True, False, False, False, False, False, False, None, False],
            "vehicle_hazard": [False, True, False, False, False, False, False, None, False],
        }
    )


def test_hand_computation():
    document = compute_weights(hand_frame())
    assert document["classes"] == list(SPEED_CLASSES)
    assert document["counts"] == [4, 2, 1, 3, 1, 1, 1, 2]
    expected = [15 / (8 * n) for n in [4, 2, 1, 3, 1, 1, 1, 2]]
    np.testing.assert_allclose(document["weights"], expected)
    np.testing.assert_allclose(document["two_hot_histogram"], [3.5, 0.5, 1.0, 1.0, 0, 0, 0, 1.0])
    assert document["frames"] == 7
    assert document["frames_per_class"] == [3, 1, 0, 2, 0, 0, 0, 1]
    np.testing.assert_allclose(document["shares"], np.array([3, 1, 0, 2, 0, 0, 0, 1]) / 7)
    assert document["rows"] == 9
    assert document["counted"] == "valid frames"
    assert document["excluded"] == {"invalid_frames": 1, "not_kept": 0, "invalid_labels": 1}
    assert document["invalid_labels"] == {
        "missing_brake": 0,
        "missing_target_speed": 0,
        "negative_target_speed": 1,
    }
    assert document["note"] == NOTE and "85 vs 82" in NOTE
    assert list(document["analyzers"]) == list(DEFAULT_ANALYZERS)
    json.dumps(document, allow_nan=False)  # plain JSON, no numpy


def test_class_zero_breakdown():
    zero = compute_weights(hand_frame())["class_zero"]
    assert zero["frames"] == 3
    assert zero["share_of_frames"] == pytest.approx(3 / 7)
    assert zero["hazard_columns"] == ["vehicle_hazard", "light_hazard"]
    assert zero["hazard"] == 2 and zero["no_hazard"] == 1
    assert zero["by_flag"] == {"vehicle_hazard": 1, "light_hazard": 1}
    assert (zero["moving"], zero["standing"], zero["speed_unknown"]) == (1, 2, 0)
    cells = {key: zero[key] for key in zero["shares"]}
    assert cells == {
        "braking_for_hazard": 1,  # moving at 3 m/s, vehicle hazard
        "waiting_for_hazard": 1,  # standing at a red light
        "braking_without_hazard": 0,
        "waiting_without_hazard": 1,
    }
    assert sum(zero["shares"].values()) == pytest.approx(1.0)


def test_class_zero_without_hazard_or_speed_columns():
    zero = compute_weights(hand_frame().drop("light_hazard", "vehicle_hazard", "speed"))["class_zero"]
    assert zero["hazard_columns"] == [] and zero["hazard"] is None and zero["no_hazard"] is None
    assert zero["speed_unknown"] == 3 and zero["moving"] == zero["standing"] == 0


def test_standing_speed_option():
    zero = compute_weights(hand_frame(), standing_speed=5.0)["class_zero"]
    assert (zero["moving"], zero["standing"]) == (0, 3)


def test_only_kept_rows_count_when_the_manifest_has_kept():
    frame = hand_frame().with_columns(
        kept=pl.Series([True, True, True, True, False, False, True, False, True])
    )
    document = compute_weights(frame)
    assert document["counted"] == "valid frames with kept = true"
    assert document["frames"] == 5
    assert document["counts"] == [4, 2, 1, 1, 1, 1, 1, 2]
    assert document["excluded"] == {"invalid_frames": 1, "not_kept": 2, "invalid_labels": 1}


def test_paper_weights_reproduced_from_their_implied_shares():
    """w_c = N / (K n_c) on counts proportional to 1 / w_c gives back the paper's weights."""
    shares = 1 / np.array(PAPER_WEIGHTS)
    shares /= shares.sum()
    assert shares[0] == pytest.approx(0.43, abs=0.005)  # the rules page: about 43% class 0
    counts = np.round(shares * 1_000_000).astype(int)
    speeds = np.repeat(np.array([0.0, 2.0, 6.0, 9.0, 12.0, 15.0, 17.0, 19.0]), counts)
    brakes = speeds == 0.0
    frame = pl.DataFrame({"valid": True, "target_speed": speeds, "brake": brakes})
    document = compute_weights(frame, ["class-frequency"])
    assert document["counts"] == (counts + 1).tolist()
    # the printed weights are rounded to 2 decimals, so their implied shares sum to 1.001
    np.testing.assert_allclose(document["weights"], PAPER_WEIGHTS, rtol=2e-3)
    assert np.abs(np.round(document["weights"], 2) - PAPER_WEIGHTS).max() <= 0.01


def test_formulas():
    counts = np.array([10.0, 30.0, 60.0])
    np.testing.assert_allclose(balanced_weights(counts), [100 / 30, 100 / 90, 100 / 180])
    raw = 1 / np.sqrt(counts)
    np.testing.assert_allclose(inverse_sqrt_weights(counts), raw * 100 / (counts * raw).sum())
    np.testing.assert_allclose(effective_numbers(counts, 0.9), (1 - 0.9**counts) / 0.1)
    np.testing.assert_allclose(effective_numbers(counts, 0.0), 1.0)
    np.testing.assert_allclose(effective_number_weights(counts, 0.0), 1.0)  # beta 0: no re-weighting


@given(st.lists(st.integers(min_value=1, max_value=10**6), min_size=2, max_size=12), st.floats(0.0, 0.99999))
def test_every_weighting_has_mean_one_per_frame(counts, beta):
    counts = np.array(counts, dtype=np.float64)
    for weights in (
        balanced_weights(counts),
        inverse_sqrt_weights(counts),
        effective_number_weights(counts, beta),
    ):
        assert (counts * weights).sum() == pytest.approx(counts.sum(), rel=1e-9)
        assert (weights > 0).all()


@given(st.lists(st.integers(min_value=1, max_value=10**6), min_size=2, max_size=12))
def test_rarer_classes_never_weigh_less(counts):
    counts = np.array(counts, dtype=np.float64)
    order = np.argsort(counts, kind="stable")
    for weights in (balanced_weights(counts), inverse_sqrt_weights(counts), effective_number_weights(counts)):
        assert (np.diff(weights[order]) <= 1e-12 * weights.max()).all()


def test_custom_classes():
    document = compute_weights(hand_frame(), ["class-frequency"], classes=(0.0, 10.0, 30.0))
    assert document["classes"] == [0.0, 10.0, 30.0]
    assert document["counts"] == [4, 4, 2]  # 2 and 9 m/s -> class 1, 25 m/s -> class 2
    np.testing.assert_allclose(document["two_hot_histogram"], [3 + 0.8 + 0.1 * 2, 0.2 + 0.9 * 2 + 0.25, 0.75])


@pytest.mark.parametrize(
    ("frame", "message"),
    [
        (pl.DataFrame({"valid": [True], "brake": [False]}), "target_speed"),
        (pl.DataFrame({"valid": [True], "target_speed": [1.0]}), "brake"),
        (
            pl.DataFrame(schema={"valid": pl.Boolean, "target_speed": pl.Float64, "brake": pl.Boolean}),
            "no rows",
        ),
        (pl.DataFrame({"valid": [False], "target_speed": [1.0], "brake": [False]}), "no valid frames"),
        (
            pl.DataFrame({"valid": [True], "target_speed": [1.0], "brake": [False], "kept": [False]}),
            "no valid, kept",
        ),
        (
            pl.DataFrame({"valid": [True, True], "target_speed": [None, None], "brake": [False, True]}),
            "no target speed",
        ),
        (pl.DataFrame({"valid": [True], "target_speed": [-1.0], "brake": [False]}), "usable speed label"),
    ],
)
def test_bad_manifests(frame, message):
    with pytest.raises(ManifestError, match=message):
        compute_weights(frame)


def test_bad_classes_and_analyzers():
    with pytest.raises(DatacurError, match="strictly increasing"):
        compute_weights(hand_frame(), classes=(0.0, 5.0, 5.0))
    with pytest.raises(PluginError, match="Did you mean 'class-frequency'"):
        compute_weights(hand_frame(), ["class-frequncy"])
    with pytest.raises(PluginError, match="named twice"):
        compute_weights(hand_frame(), ["inverse-sqrt", "inverse-sqrt:counts=soft"])


def test_parameters_mapping_and_specs():
    by_spec = compute_weights(hand_frame(), ["effective-number:beta=0.5"])
    by_mapping = compute_weights(
        hand_frame(), ["effective-number"], parameters={"effective-number": {"beta": 0.5}}
    )
    assert by_spec["analyzers"] == by_mapping["analyzers"]
    assert by_spec["analyzers"]["effective-number"]["parameters"] == {"beta": 0.5, "counts": "hard"}


def test_needed_columns():
    assert needed_columns(["class-frequency"])[:3] == ["valid", "target_speed", "brake"]
    assert "scenario" in needed_columns(["sample-weights"])
    assert "scenario" not in needed_columns(["class-frequency"])


def test_with_weight_columns_defaults_to_sample_weights():
    frame = hand_frame()
    weighted = with_weight_columns(frame, ["class-frequency"])
    assert weighted.columns == [*frame.columns, "sample_weight"]
    assert weighted.height == frame.height


def test_label_table_rows_and_counts():
    labels, summary = label_table(hand_frame())
    assert labels.counted.tolist() == [True, True, True, True, True, True, True, False, False]
    assert labels.class_index.tolist() == [0, 0, 0, 1, 3, 3, 7, -1, -1]
    np.testing.assert_allclose(labels.two_hot().sum(axis=0), labels.soft_counts)
    assert labels.two_hot()[7:].sum() == 0
    assert summary["rows"] == 9


def test_write_weights_json_is_atomic(tmp_path):
    path = write_weights_json(
        {"classes": [0.0, 1.0], "counts": np.array([2, 3])}, tmp_path / "sub" / "w.json"
    )
    assert json.loads(path.read_text()) == {"classes": [0.0, 1.0], "counts": [2, 3]}
    assert [p.name for p in path.parent.iterdir()] == ["w.json"]
    with pytest.raises(OutputError, match="cannot write"):
        write_weights_json({"a": 1}, tmp_path / "sub" / "w.json" / "inside.json")
    assert [p.name for p in path.parent.iterdir()] == ["w.json"]


def test_a_million_rows_is_vectorised():
    rng = np.random.default_rng(0)
    n = 1_000_000
    frame = pl.DataFrame(
        {
            "valid": rng.random(n) < 0.99,
            "target_speed": rng.uniform(0, 22, n),
            "brake": rng.random(n) < 0.4,
            "speed": rng.uniform(0, 20, n),
            "light_hazard": rng.random(n) < 0.2,
        }
    )
    document = compute_weights(frame)
    assert sum(document["counts"]) == document["frames"] + 8
    assert sum(document["two_hot_histogram"]) == pytest.approx(document["frames"])
