"""Every command's summary line writes counts with a thousands separator (10,181, not 10181), and
the noun in the singular for one (1 route, not 1 routes)."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from datacur.cli import cli
from datacur.indexing import IndexSummary
from datacur.wording import plural


def test_index_summary_separates_thousands_in_every_count():
    summary = IndexSummary(
        output=Path("m.parquet"),
        scanner="pdm-lite",
        routes=5_000,
        routes_read=1_200,
        routes_reused=3_800,
        frames=1_234_567,
        invalid_frames=1_001,
        error_kinds={"bad_json": 1, "bad_gzip": 1_000},
        empty_routes=1_002,
        route_errors=1_003,
        seconds=1.04,
    )
    assert summary.format() == (
        "indexed 5,000 routes (1,200 read, 3,800 unchanged), 1,234,567 frames "
        "(1,001 invalid: bad_gzip 1,000, bad_json 1); 1,002 routes without frames, "
        "1,003 with route errors; 1.0 s -> m.parquet"
    )


def test_synth_summary_separates_thousands(tmp_path):
    out = tmp_path / "out"
    args = [
        "synth",
        str(out),
        "--routes",
        "1",
        "--frames",
        "1200",
        "1200",
        "--sensors",
        "none",
        "--no-faults",
    ]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert result.output.startswith(f"wrote 1 route, 1,200 frames, 0 faults to {out} in ")


def test_a_count_of_one_takes_the_singular():
    assert [plural(n, "route") for n in (0, 1, 2, 1_200)] == [
        "0 routes",
        "1 route",
        "2 routes",
        "1,200 routes",
    ]
    assert plural(1, "array task") == "1 array task" and plural(3, "match", "matches") == "3 matches"
    summary = IndexSummary(output=Path("m.parquet"), scanner="pdm-lite", routes=1, frames=1, empty_routes=1)
    assert summary.format().startswith("indexed 1 route, 1 frame (0 invalid); 1 route without frames, ")
