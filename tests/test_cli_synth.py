"""`datacur synth`: every option, exit codes, the one-line summary, refusing to mix datasets."""

from __future__ import annotations

import re

import pytest
from click.testing import CliRunner

from datacur.cli import cli
from datacur.synth import synthesize

SMALL = ["--frames", "10", "20", "--sensors", "none"]


def _run(*args: str):
    return CliRunner().invoke(cli, ["synth", *args])


def _route_dirs(root):
    return sorted(p.parent for p in root.rglob("measurements"))


def test_writes_a_dataset_and_prints_one_line(tmp_path):
    result = _run(str(tmp_path / "out"), "--routes", "3", "--seed", "1", *SMALL)
    assert result.exit_code == 0, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1
    assert re.fullmatch(r"wrote 3 routes, [\d,]+ frames, \d+ faults to .+ in \d+\.\d s", lines[0])
    assert len(_route_dirs(tmp_path / "out")) == 3


def test_faults_switch(tmp_path):
    with_faults = _run(str(tmp_path / "a"), "--routes", "3", *SMALL)
    without = _run(str(tmp_path / "b"), "--routes", "3", "--no-faults", *SMALL)
    assert ", 0 faults" not in with_faults.output
    assert ", 0 faults" in without.output
    assert without.exit_code == with_faults.exit_code == 0


def test_seed_and_frames_options(tmp_path):
    for name in ("a", "b"):
        assert _run(str(tmp_path / name), "--routes", "2", "--seed", "9", "--frames", "7", "7").exit_code == 0
    files_a = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*.json.gz"))
    files_b = sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*.json.gz"))
    assert files_a == files_b
    for route in _route_dirs(tmp_path / "a"):
        frames = sorted(p.name for p in (route / "boxes").iterdir())
        assert frames == [] or len(frames) == 7


def test_sensors_option(tmp_path):
    assert (
        _run(
            str(tmp_path / "a"),
            "--routes",
            "2",
            "--no-faults",
            "--frames",
            "5",
            "5",
            "--sensors",
            "boxes,lidar",
        ).exit_code
        == 0
    )
    for route in _route_dirs(tmp_path / "a"):
        assert sorted(p.name for p in route.iterdir() if p.is_dir()) == ["boxes", "lidar", "measurements"]
    assert (
        _run(str(tmp_path / "b"), "--routes", "1", "--frames", "5", "5", "--sensors", "none").exit_code == 0
    )
    for route in _route_dirs(tmp_path / "b"):
        assert [p.name for p in route.iterdir() if p.is_dir()] == ["measurements"]


def test_nested_option(tmp_path):
    assert _run(str(tmp_path / "a"), "--routes", "4", "--nested", "1", *SMALL).exit_code == 0
    depths = {len(route.relative_to(tmp_path / "a").parts) for route in _route_dirs(tmp_path / "a")}
    assert depths == {3}


def test_refuses_a_non_empty_directory(tmp_path):
    out = tmp_path / "out"
    assert _run(str(out), "--routes", "1", *SMALL).exit_code == 0
    before = sorted(out.rglob("*"))
    result = _run(str(out), "--routes", "1", *SMALL)
    assert result.exit_code == 1
    assert result.output.strip().splitlines() == [
        f"error: {out} is not an empty directory; choose a new output directory or empty it first"
    ]
    assert "Traceback" not in result.output
    assert sorted(out.rglob("*")) == before


def test_accepts_an_existing_empty_directory(tmp_path):
    (tmp_path / "empty").mkdir()
    assert _run(str(tmp_path / "empty"), "--routes", "1", *SMALL).exit_code == 0


@pytest.mark.parametrize(
    "args",
    [
        ["--routes", "0"],
        ["--routes", "-1"],
        ["--routes", "many"],
        ["--seed", "-3"],
        ["--frames", "0", "5"],
        ["--frames", "9", "3"],
        ["--frames", "5"],
        ["--sensors", "radar"],
        ["--sensors", ","],
        ["--nested", "1.5"],
        ["--nested", "-0.1"],
        ["--bogus"],
    ],
)
def test_bad_values_are_usage_errors(tmp_path, args):
    result = _run(str(tmp_path / "out"), *args)
    assert result.exit_code == 2, result.output
    assert "Error:" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


def test_missing_out_dir_is_a_usage_error():
    result = _run()
    assert result.exit_code == 2 and "OUT_DIR" in result.output


def test_out_dir_that_is_a_file(tmp_path):  # an output problem, as for every command: exit 1
    target = tmp_path / "file.txt"
    target.write_text("x")
    result = _run(str(target), "--routes", "1", *SMALL)
    assert result.exit_code == 1
    assert result.output.startswith(f"error: {target} is a file; give a new or empty output directory")


def test_a_write_that_fails_exits_1_with_one_line_and_empties_the_folder(tmp_path):
    """A real failed write: files over 1 kB fail (RLIMIT_FSIZE, SIGXFSZ ignored), as on a full
    disk. The first write past the limit is short, not an error: it must not leave a truncated file
    behind and exit 0."""
    import resource
    import signal
    import subprocess
    import sys

    def small_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))

    out = tmp_path / "out"
    command = [sys.executable, "-m", "datacur", "synth", str(out), "--routes", "2", "--seed", "1"]
    failed = subprocess.run(command, capture_output=True, text=True, preexec_fn=small_files)
    assert failed.returncode == 1, failed.stderr
    assert re.fullmatch(
        rf"error: cannot write {re.escape(str(out))}/\S+: File too large; \S+ was emptied again\n",
        failed.stderr,
    )
    assert list(out.iterdir()) == []
    assert subprocess.run(command, capture_output=True).returncode == 0  # the same command, no limit
    reference = tmp_path / "reference"
    assert _run(str(reference), "--routes", "2", "--seed", "1").exit_code == 0
    files = sorted(path.relative_to(out) for path in out.rglob("*") if path.is_file())
    assert files == sorted(path.relative_to(reference) for path in reference.rglob("*") if path.is_file())
    assert all((out / name).read_bytes() == (reference / name).read_bytes() for name in files)


def test_quiet_prints_nothing_and_writes_the_same_dataset(tmp_path):
    loud = _run(str(tmp_path / "loud"), "--routes", "3", "--seed", "1", *SMALL)
    quiet = _run(str(tmp_path / "quiet"), "--routes", "3", "--seed", "1", *SMALL, "-q")
    assert loud.exit_code == quiet.exit_code == 0 and quiet.output == ""
    files = [
        sorted(p.relative_to(root) for p in root.rglob("*"))
        for root in (tmp_path / "loud", tmp_path / "quiet")
    ]
    assert files[0] == files[1] and len(_route_dirs(tmp_path / "quiet")) == 3


def test_progress_counts_every_route_and_ends_at_the_summary_totals(tmp_path):
    calls: list[tuple[int, int, int]] = []
    progress = lambda *call: calls.append(call)  # noqa: E731
    summary = synthesize(tmp_path / "out", routes=6, seed=2, frames=(10, 20), sensors=(), progress=progress)
    assert [done for done, _, _ in calls] == list(range(7)) and {total for _, total, _ in calls} == {6}
    frames = [frames for _, _, frames in calls]
    assert frames == sorted(frames) and frames[0] == 0 and frames[-1] == summary.frames
    assert any(route.frame_indices == [] for route in summary.routes)  # the empty route counts none
