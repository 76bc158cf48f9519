"""The `unseen-reaction` filter: drops frames whose reaction object has 0 LiDAR points, or flags
them with --keep-all; keeps frames without a reaction or with an unknown count."""

from __future__ import annotations

import polars as pl
import pytest
from click.testing import CliRunner
from factories import write
from test_style import frames, reacting

from datacur.cli import cli
from datacur.errors import ManifestError
from datacur.filtering import filter_manifest_file
from datacur.plugins import FILTERS, load_plugin

#: frame -> (reaction_kind, reaction_points)
CASES = {
    0: (None, None),  # no reaction
    1: ("walker", 0),  # reacts to a pedestrian the LiDAR does not see: dropped
    2: ("walker", 12),
    3: ("traffic_light", None),  # no count for traffic lights: kept
    4: ("vehicle", 0),  # dropped
    5: ("vehicle", None),  # the id is not in the boxes: unknown, kept
}


def manifest(tmp_path):
    rows = reacting(
        frames=len(CASES),
        reaction_kind={f: kind for f, (kind, _) in CASES.items()},
        reaction_points={f: points for f, (_, points) in CASES.items()},
    )
    return write(frames(rows), tmp_path / "m.parquet")


def test_decisions_per_frame(tmp_path):
    plugin = load_plugin(FILTERS, "unseen-reaction")
    frame = pl.read_parquet(manifest(tmp_path))
    result = plugin.apply(frame, plugin.parse_params({}), 0)
    assert frame.select(result.keep).to_series().to_list() == [True, False, True, True, False, True]
    assert result.reason == "unseen_reaction"


def test_drop_and_keep_all_through_the_chain(tmp_path):
    path = manifest(tmp_path)
    out, _ = filter_manifest_file(path, tmp_path / "out.parquet", filters=["unseen-reaction"])
    assert pl.read_parquet(out)["frame"].to_list() == [0, 2, 3, 5]
    result = CliRunner().invoke(
        cli,
        [
            "filter",
            str(path),
            "--filter",
            "unseen-reaction",
            "--keep-all",
            "-o",
            str(tmp_path / "all.parquet"),
        ],
    )
    assert result.exit_code == 0, result.output
    flagged = pl.read_parquet(tmp_path / "all.parquet").sort("frame")
    assert flagged["kept"].to_list() == [True, False, True, True, False, True]
    assert flagged["drop_reason"].to_list() == [None, "unseen-reaction", None, None, "unseen-reaction", None]


def test_a_manifest_without_the_column_is_refused_with_a_hint(tmp_path):
    path = write(pl.read_parquet(manifest(tmp_path)).drop("reaction_points"), tmp_path / "old.parquet")
    with pytest.raises(ManifestError, match="reaction_points.*re-index"):
        filter_manifest_file(path, tmp_path / "out.parquet", filters=["unseen-reaction"])
