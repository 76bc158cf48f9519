"""`datacur index --slurm` through submitit's local executor: real subprocesses, no SLURM needed."""

import pytest
from click.testing import CliRunner
from factories import results, write_route

from datacur.cli import cli
from datacur.errors import ScanError
from datacur.indexing import index_dataset
from datacur.manifest import read_manifest, read_metadata
from datacur.slurm import parse_time

submitit = pytest.importorskip("submitit", reason="submitit is not installed (pip install 'datacur[slurm]')")

ROUTES = [f"Accident/Town12_Rep0_{n}_0_route0_01_01_00_00_00" for n in range(5)]


@pytest.fixture
def dataset(tmp_path):
    root = tmp_path / "data"
    for number, route in enumerate(ROUTES):
        write_route(root, route, frames=number + 1, results=results())
    return root


def test_index_on_slurm_equals_a_one_process_index(dataset, tmp_path):
    from datacur.slurm import index_on_slurm

    out = tmp_path / "out" / "m.parquet"
    summary = index_on_slurm([dataset], out, shards=3, time_minutes=5, workers=1, cluster="local")
    full = index_dataset([dataset], tmp_path / "full.parquet", workers=1).output
    assert read_manifest(out).equals(read_manifest(full), null_equal=True)
    assert read_metadata(out)["routes"] == read_metadata(full)["routes"]
    assert len(summary.shards) == 3 and sum(s.routes for s in summary.shards) == 5
    assert summary.folder == out.parent / ".m.parquet.slurm"
    assert summary.format().startswith("3 array tasks (5 routes read, 0 unchanged; shards and logs in ")
    assert "merged 3 manifests (shards of 3): 5 routes, 15 frames" in summary.format()
    again = index_on_slurm([dataset], out, shards=3, time_minutes=5, workers=1, cluster="local")
    assert sum(s.routes_reused for s in again.shards) == 5  # each shard re-indexed incrementally


def test_a_failed_array_task_names_its_shard_and_merges_nothing(dataset, tmp_path):
    from datacur.slurm import index_on_slurm

    out = tmp_path / "m.parquet"
    with pytest.raises(
        ScanError, match=r"2 of 2 array tasks failed: 0/2 \(job .*no bench2drive route folders"
    ):
        index_on_slurm([dataset], out, fmt="bench2drive", shards=2, time_minutes=5, cluster="local")
    assert not out.exists()


def test_the_cli_submits_waits_and_merges(dataset, tmp_path):
    out = tmp_path / "m.parquet"
    args = ["index", str(dataset), "-o", str(out), "--slurm", "--shards", "2", "--time", "0:05:00"]
    result = CliRunner().invoke(cli, [*args, "--workers", "1"], env={"DATACUR_SLURM_CLUSTER": "local"})
    assert result.exit_code == 0, result.output
    assert "2 array tasks (5 routes read" in result.output
    assert read_manifest(out).height == 15


def test_off_a_cluster_it_says_so_and_leaves_nothing(dataset, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "no-tools"))  # no srun, no sbatch
    monkeypatch.delenv("DATACUR_SLURM_CLUSTER", raising=False)
    out = tmp_path / "out" / "m.parquet"
    result = CliRunner().invoke(cli, ["index", str(dataset), "-o", str(out), "--slurm"])
    assert result.exit_code == 1, result.output
    assert result.output.splitlines() == [
        "error: --slurm: no SLURM here (srun is not on the PATH); run it where jobs are submitted "
        "(a login node), or set DATACUR_SLURM_CLUSTER=local to run the array as local processes"
    ]
    assert not (tmp_path / "out").exists()


def test_an_unknown_cluster_is_one_line(dataset, tmp_path):
    result = CliRunner().invoke(
        cli,
        ["index", str(dataset), "-o", str(tmp_path / "m.parquet"), "--slurm"],
        env={"DATACUR_SLURM_CLUSTER": "nosuch"},
    )
    assert result.exit_code == 1, result.output
    assert result.output.startswith("error: --slurm: ") and "DATACUR_SLURM_CLUSTER=nosuch" in result.output
    assert len(result.output.splitlines()) == 1 and sorted(p.name for p in tmp_path.iterdir()) == ["data"]


def test_an_output_it_may_not_replace_is_refused_before_submitting(dataset, tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    result = CliRunner().invoke(
        cli, ["index", str(dataset), "-o", str(notes), "--slurm"], env={"DATACUR_SLURM_CLUSTER": "local"}
    )
    assert result.exit_code == 1 and "exists and is not a datacur manifest" in result.output
    assert notes.read_text() == "mine" and not (tmp_path / ".notes.txt.slurm").exists()


@pytest.mark.parametrize(
    ("text", "minutes"), [("90", 90), ("1:30:00", 90), ("0:00:30", 1), ("2-00:00", 2880)]
)
def test_parse_time(text, minutes):
    assert parse_time(text) == minutes
