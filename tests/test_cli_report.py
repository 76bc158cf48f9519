"""`datacur report` through click: every option, every bad input, exit codes and messages."""

from __future__ import annotations

import warnings

import polars as pl
import pytest
from click.testing import CliRunner
from test_report_aggregate import manifest_frame, write_test_manifest

from datacur.cli import cli
from datacur.cli.progress import ProgressLine
from datacur.filtering import filter_manifest_file
from datacur.manifest import write_manifest


def run(*args: str):
    return CliRunner().invoke(cli, ["report", *args])


@pytest.fixture(scope="module")
def manifests(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli-report")
    raw = write_test_manifest(folder / "raw.parquet", routes=6, frames=60)
    filtered, _ = filter_manifest_file(raw, folder / "filtered.parquet")
    return raw, filtered


def test_default_output_beside_the_manifest(manifests):
    raw, _ = manifests
    result = run(str(raw))
    assert result.exit_code == 0, result.output
    out = raw.with_name("raw.report.html")
    assert out.is_file()
    assert result.output.startswith(f"wrote {out} (")
    assert (
        "360 frames, 10 sections (Overview, Routes, Driving scores, Scenarios, Route map, Speed labels, "
        "Column profile, Label changes, Expert style, Data problems)" in result.output
    )
    assert result.output.count("\n") == 1  # one line; no progress line when stderr is not a terminal


def test_output_option_and_compare(manifests, tmp_path):
    raw, filtered = manifests
    copy = tmp_path / "copy.parquet"
    copy.write_bytes(raw.read_bytes())
    out = tmp_path / "custom.html"
    result = run(str(copy), "--compare", str(filtered), "--output", str(out))
    assert result.exit_code == 0, result.output
    assert "11 sections" in result.output and "Before and after filtering" in result.output
    assert f"wrote {out}" in result.output
    assert '<section id="compare">' in out.read_text(encoding="utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.parquet", "custom.html"]  # not the default
    assert result.stderr == ""  # the filtered manifest's frames are all in the raw one


def test_compare_the_wrong_way_round_is_warned_about(manifests, tmp_path):
    raw, filtered = manifests
    result = run(str(filtered), "--compare", str(raw), "-o", str(tmp_path / "r.html"))
    assert result.exit_code == 0 and result.stdout.startswith("wrote ")
    missing = 360 - pl.read_parquet(filtered).height  # the raw frames the filtered manifest lacks
    assert result.stderr.startswith(f"warning: {missing} of the 360 frames {raw} keeps are not in {filtered}")
    assert "(or are the two swapped)?" in result.stderr and result.stderr.count("\n") == 1


def test_help_lists_the_options():
    result = run("--help")
    assert result.exit_code == 0
    for option in ("--compare", "-o, --output", "MANIFEST"):
        assert option in result.output


@pytest.mark.parametrize("where", ["manifest", "compare"])
def test_missing_file_is_a_usage_error(manifests, tmp_path, where):
    raw, _ = manifests
    args = (
        [str(tmp_path / "nope.parquet")]
        if where == "manifest"
        else [str(raw), "--compare", str(tmp_path / "nope.parquet")]
    )
    result = run(*args)
    assert result.exit_code == 2
    assert "does not exist" in result.output
    assert "Usage:" in result.output


def test_a_folder_as_manifest_is_a_usage_error_as_output_exit_1(manifests, tmp_path):
    raw, _ = manifests
    assert run(str(tmp_path)).exit_code == 2
    result = run(str(raw), "-o", str(tmp_path))
    assert result.exit_code == 1
    assert result.output == (
        f"error: cannot write {tmp_path}: it is a folder; give a file name such as {tmp_path / 'report.html'}\n"
    )


@pytest.mark.parametrize("where", ["manifest", "compare"])
def test_not_a_manifest_exits_1_with_one_line(manifests, tmp_path, where):
    raw, _ = manifests
    bad = tmp_path / "bad.parquet"
    bad.write_text("this is not parquet")
    result = run(str(bad)) if where == "manifest" else run(str(raw), "--compare", str(bad))
    assert result.exit_code == 1
    assert result.output.startswith(f"error: {bad}: not a Parquet file")
    assert result.output.count("\n") == 1
    assert "Traceback" not in result.output


def test_missing_columns_exit_1(tmp_path):
    frame, metadata = manifest_frame(routes=2, frames=10)
    write_manifest(frame.drop("speed"), tmp_path / "m.parquet", metadata)
    result = run(str(tmp_path / "m.parquet"))
    assert result.exit_code == 1
    assert "needs column(s) speed" in result.output
    assert result.output.count("\n") == 1


def test_missing_output_folders_are_created(manifests, tmp_path):
    raw, _ = manifests
    out = tmp_path / "no" / "such" / "report.html"
    result = run(str(raw), "-o", str(out))
    assert result.exit_code == 0, result.output
    assert out.is_file() and result.output.startswith(f"wrote {out} (")


def test_unwritable_output_exits_1(manifests, tmp_path):
    raw, _ = manifests
    (tmp_path / "no").write_text("")
    result = run(str(raw), "-o", str(tmp_path / "no" / "such" / "report.html"))
    assert result.exit_code == 1
    assert result.output.startswith("error: cannot write")
    assert result.output.count("\n") == 1
    assert [p.name for p in tmp_path.iterdir()] == ["no"]


def test_empty_manifest_exits_1_with_one_line(tmp_path):
    frame, metadata = manifest_frame(routes=2, frames=10)
    write_manifest(frame.head(0), tmp_path / "m.parquet", metadata)
    result = run(str(tmp_path / "m.parquet"), "-o", str(tmp_path / "new" / "r.html"))
    assert result.exit_code == 1
    assert (
        result.output
        == f"error: {tmp_path / 'm.parquet'}: the manifest has no rows; there is nothing to report\n"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.parquet"]  # no folder made for nothing


def test_progress_line_rewrites_one_line_and_clears_it(capsys):
    line = ProgressLine()
    line.enabled = True  # as on a terminal
    line("reading raw.parquet")
    line("routes")
    line.close()
    err = capsys.readouterr().err
    assert err.startswith("\rreport: reading raw.parquet...")
    assert "\rreport: routes..." + " " * (len("reading raw.parquet") - len("routes")) in err
    assert err.endswith("\r") and "\n" not in err


def test_progress_line_is_silent_off_a_terminal(capsys):
    line = ProgressLine()
    assert line.enabled is False  # pytest captures stderr: not a terminal
    line("routes")
    line.close()
    assert capsys.readouterr().err == ""


def test_a_damaged_manifest_exits_1_with_one_line(manifests, tmp_path):
    from factories import damage

    raw, _ = manifests
    bad = damage(raw, tmp_path / "bad.parquet")
    out = tmp_path / "report.html"
    result = run(str(bad), "-o", str(out))
    assert result.exit_code == 1, result.output
    assert result.output.startswith("error: a Parquet file cannot be read (parquet: ")
    assert result.output.count("\n") == 1 and "the file is damaged" in result.output
    assert not out.exists()


def test_names_in_a_script_the_plot_font_lacks_print_no_glyph_warnings(tmp_path):
    frame, metadata = manifest_frame(routes=3, frames=20)
    frame = frame.with_columns(scenario=pl.lit("控制失效"), town=pl.lit("城镇12"))
    path = write_manifest(frame, tmp_path / "m.parquet", metadata)
    with warnings.catch_warnings(record=True) as caught:  # what a terminal would see on stderr
        warnings.simplefilter("always")
        result = run(str(path), "-o", str(tmp_path / "r.html"))
    assert result.exit_code == 0, result.output
    # matplotlib warned once per missing glyph, with its source line
    assert [str(w.message) for w in caught if "Glyph" in str(w.message)] == []
    assert "控制失效" in (tmp_path / "r.html").read_text(encoding="utf-8")
