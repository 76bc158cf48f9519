"""The report's label-change settings and timelines come from the label-change filter itself."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from factories import manifest, route_rows

from datacur.filters import label_change
from datacur.plugins import FILTERS, load_plugin
from datacur.report import changes, label_change_parameters


def test_timeline_speed_is_the_filters_effective_speed_null_brake_included():
    frame = manifest(route_rows(frames=4, target_speed=6.0, brake={1: True, 2: None}))
    route = {"route": frame["route"][0]}
    mask = pl.Series(np.zeros(frame.height, dtype=bool))
    line = changes.timeline(frame, route, mask, None)
    assert line["effective_target_speed"].to_list() == [6.0, 0.0, None, 6.0]
    expected = label_change.effective_speed(frame)
    assert np.array_equal(line["effective_target_speed"].to_numpy(), expected, equal_nan=True)
    unbraked = changes.timeline(frame, route, mask, None, brake_as_zero=False)
    assert unbraked["effective_target_speed"].to_list() == [6.0] * 4


def test_report_settings_default_to_the_filters_declared_params():
    declared = {param.name: param.default for param in load_plugin(FILTERS, "label-change").params}
    assert label_change_parameters(None) == {name: declared[name] for name in label_change.TEST_PARAMETERS}


def test_report_settings_read_the_last_filter_steps_label_change_params():
    lineage = [
        {"command": "index", "parameters": {}},
        {
            "command": "filter",
            "parameters": {
                "filters": [
                    {"name": "valid", "params": {}},
                    {"name": "label-change", "params": {"speed_threshold": 2.0, "checkpoints": None}},
                ]
            },
        },
    ]
    parameters = label_change_parameters({"lineage": lineage})
    assert parameters["speed_threshold"] == 2.0
    assert parameters["checkpoints"] == label_change.DEFAULTS["checkpoints"]  # null: the default


@pytest.mark.parametrize("brake_as_zero", [True, False])
def test_label_test_parameters_fill_the_defaults(brake_as_zero):
    given = {"brake_as_zero": brake_as_zero, "keep_random": 0.5}
    parameters = label_change.label_test_parameters(given)
    assert set(parameters) == set(label_change.TEST_PARAMETERS)  # keep_random is not the test's
    assert parameters["brake_as_zero"] is brake_as_zero
    assert parameters["angle_threshold"] == label_change.DEFAULTS["angle_threshold"]
