import pytest
from click.testing import CliRunner
from conftest import check_manifest
from factories import results, write_route

from datacur.cli import cli

ROUTE = "Accident/Town12_Rep0_1044_0_route0_11_27_14_03_59"


@pytest.fixture
def dataset(tmp_path):
    root = tmp_path / "data"
    folder = write_route(root, ROUTE, frames=3, results=results())
    (folder / "measurements" / "0002.json.gz").write_bytes(b"not gzip")
    return root


def run(*args):
    return CliRunner().invoke(cli, list(map(str, args)))


def test_index_writes_a_manifest_and_a_summary(dataset, tmp_path):
    out = tmp_path / "out" / "m.parquet"
    result = run("index", dataset, "-o", out, "--workers", "1")
    assert result.exit_code == 0, result.output
    assert "indexed 1 route, 3 frames (1 invalid: bad_gzip 1)" in result.output
    check_manifest(out)
    again = run("index", dataset, "-o", out, "--workers", "1")
    assert "(0 read, 1 unchanged)" in again.output


def test_default_output_is_under_manifests(dataset, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = run("index", dataset, "--quiet", "--format", "pdm-lite")
    assert result.exit_code == 0 and result.output == ""
    check_manifest(tmp_path / "manifests" / "data.parquet")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["index"], "Missing argument 'ROOTS...'"),
        (["index", "/no/such/folder"], "does not exist"),
        (["index", "{data}", "--workers", "0"], "0 is not in the range x>=1"),
        (["index", "{data}", "--workers", "two"], "'two' is not a valid integer"),
        (["index", "{data}", "--format", "pdm_lite"], "Did you mean 'pdm-lite'?"),
    ],
)
def test_usage_errors_exit_2(dataset, args, message):
    result = run(*[a.format(data=dataset) for a in args])
    assert result.exit_code == 2 and message in result.output


def test_data_problems_exit_1_with_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    result = run("index", tmp_path / "empty", "-o", tmp_path / "m.parquet")
    assert result.exit_code == 1 and result.output.count("\n") == 1
    assert result.output.startswith("error: ") and "no known dataset layout" in result.output


def test_a_root_given_twice_or_inside_another_is_one_line(dataset, tmp_path):
    out = tmp_path / "m.parquet"
    twice = run("index", dataset, tmp_path / "." / "data", "-o", out)
    assert twice.exit_code == 1 and twice.output.splitlines() == [
        f"error: {dataset} is given twice as a root; give it once"
    ]
    inner = dataset / "Accident"
    for roots in ((dataset, inner), (inner, dataset)):
        nested = run("index", *roots, "-o", out)
        assert nested.exit_code == 1 and nested.output.splitlines() == [
            f"error: {inner} is inside {dataset}, also a root: its routes would be indexed twice; "
            "give only the outer one"
        ]
    assert not out.exists()
    (tmp_path / "data2").mkdir()  # a sibling whose name starts like the root's is not inside it
    write_route(tmp_path / "data2", "Town12_Rep0_1_0_route0_11_27_14_03_59", frames=2, results=results())
    assert run("index", dataset, tmp_path / "data2", "-o", out, "--workers", "1").exit_code == 0


@pytest.mark.parametrize("fmt", ["auto", "pdm-lite"])
def test_a_route_folder_as_the_root_says_to_give_its_parent(dataset, tmp_path, fmt):
    route = dataset / ROUTE
    result = run("index", route, "--format", fmt, "-o", tmp_path / "m.parquet")
    assert result.exit_code == 1 and len(result.output.splitlines()) == 1
    assert result.output.rstrip().endswith(
        f"; it is a pdm-lite route folder itself: give the folder above it ({route.parent})"
    )
    inside = run("index", route / "measurements", "-o", tmp_path / "m.parquet")  # not a route: no hint
    assert inside.exit_code == 1 and "route folder itself" not in inside.output
    (tmp_path / "empty").mkdir()  # beside the dataset, not a route: no hint
    empty = run("index", tmp_path / "empty", "-o", tmp_path / "m.parquet")
    assert empty.exit_code == 1 and "route folder itself" not in empty.output


def test_the_route_folder_hint_is_left_out_where_no_temporary_folder_can_be_made(
    dataset, tmp_path, monkeypatch
):
    import tempfile

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "TemporaryDirectory", refused)
    result = run("index", dataset / ROUTE, "-o", tmp_path / "m.parquet")
    assert result.exit_code == 1 and len(result.output.splitlines()) == 1
    assert "no known dataset layout found" in result.output and "route folder itself" not in result.output


def test_unwritable_output_exits_1(dataset, tmp_path):
    (tmp_path / "file").write_text("x")
    result = run("index", dataset, "-o", tmp_path / "file" / "m.parquet", "--workers", "1")
    assert result.exit_code == 1 and result.output.startswith("error: cannot write")
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    ("delay", "signal_name", "group"),
    [
        (0.0, "SIGINT", True),
        (0.05, "SIGINT", True),
        (0.3, "SIGINT", True),
        (0.05, "SIGTERM", True),  # SLURM at a time limit or scancel: every process of the step
        (0.3, "SIGTERM", False),  # `kill PID`, `timeout`: the main process only
    ],
)
def test_ctrl_c_stops_cleanly_and_leaves_no_partial_output(make_dataset, tmp_path, delay, signal_name, group):
    """Ctrl-C at any moment: while the workers are still starting (importing, before their
    initializer runs) as well as while they read routes. SIGTERM the same way (exit 143,
    `terminated`): without its handler it left the temporary output behind."""
    import os
    import signal
    import subprocess
    import sys
    import time

    root = make_dataset(routes=40, seed=2, frames=(300, 300), sensors=())
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    command = [
        sys.executable,
        "-m",
        "datacur",
        "index",
        str(root),
        "-o",
        str(out_dir / "m.parquet"),
        "--workers",
        "2",
    ]
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    deadline = time.monotonic() + 30
    while not list(out_dir.glob(".m.parquet.*")) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)  # the temporary output appears just before the workers start
    time.sleep(delay)
    number = getattr(signal, signal_name)
    if group:
        os.killpg(process.pid, number)  # like Ctrl-C in a terminal: the whole process group
    else:
        os.kill(process.pid, number)
    try:
        _, stderr = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:  # stuck: every thread's stack (SIGUSR1), for the failure
        os.killpg(process.pid, signal.SIGUSR1)
        time.sleep(2)
        os.killpg(process.pid, signal.SIGKILL)
        _, stderr = process.communicate()
        pytest.fail(
            f"datacur index did not stop within 60 s of {signal_name}; its stacks:\n{stderr.decode()}"
        )
    terminated = signal_name == "SIGTERM"
    assert process.returncode == (143 if terminated else 130), stderr
    assert stderr.decode() == ("terminated\n" if terminated else "interrupted\n")  # no worker tracebacks
    assert list(out_dir.iterdir()) == []
    if not group:  # the workers it spawned are gone too (multiprocessing's resource tracker, a
        # moment after the main process: it ends when its pipe closes)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            left = subprocess.run(
                ["ps", "-o", "pid=,args=", "-s", str(process.pid)], capture_output=True, text=True
            )
            if not left.stdout.strip():
                break
            time.sleep(0.1)
        assert left.stdout.strip() == "", left.stdout


def test_refuses_to_overwrite_a_file_that_is_not_a_manifest(dataset, tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("keep me")
    result = run("index", dataset, "-o", notes, "--workers", "1")
    assert result.exit_code == 1 and result.output.count("\n") == 1
    assert "exists and is not a datacur manifest" in result.output and notes.read_text() == "keep me"


def test_names_that_are_not_utf8_are_warned_about_once(dataset, tmp_path):
    import os

    clean = run("index", dataset, "-o", tmp_path / "clean.parquet", "--workers", "1")
    assert clean.exit_code == 0 and "warning" not in clean.output
    rgb = os.fsencode(dataset / ROUTE / "rgb")
    for stray in (b"/a\xff", b"/b\xfe"):
        with open(rgb + stray, "wb") as handle:
            handle.write(b"x")
    result = run("index", dataset, "-o", tmp_path / "m.parquet", "--workers", "1")
    assert result.exit_code == 0, result.output
    assert "indexed 1 route, 3 frames" in result.stdout
    assert result.stderr.count("warning:") == 1
    assert "2 names in 1 route are not valid UTF-8" in result.stderr and "\\xHH" in result.stderr


# --- --shard, --slurm --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--shard", "2/2"],
            "Invalid value for '--shard': shard 2/2: expected I/N with N >= 1 and 0 <= I < N",
        ),
        (["--shard", "half"], "expected I/N (e.g. 0/8, shards numbered from 0) or slurm"),
        (["--shard", "slurm"], "SLURM_ARRAY_TASK_ID is not set"),
        (["--shard", "0/2", "--slurm"], "--shard and --slurm exclude each other"),
        (["--partition", "gpu"], "--partition: only with --slurm"),
        (["--slurm", "--time", "soon"], "expected minutes or [D-]HH:MM[:SS]"),
        (["--slurm", "--shards", "0"], "0 is not in the range x>=1"),
    ],
)
def test_shard_usage_errors_exit_2(dataset, tmp_path, args, message):
    env = {"SLURM_ARRAY_TASK_ID": None, "SLURM_ARRAY_TASK_COUNT": None}
    result = CliRunner().invoke(
        cli, ["index", str(dataset), "-o", str(tmp_path / "m.parquet"), *args], env=env
    )
    assert result.exit_code == 2 and message in result.output, result.output
    assert not (tmp_path / "m.parquet").exists()


def test_shard_slurm_reads_the_array_variables(dataset, tmp_path):
    env = {"SLURM_ARRAY_TASK_ID": "1", "SLURM_ARRAY_TASK_COUNT": "1", "SLURM_ARRAY_TASK_MIN": "1"}
    result = CliRunner().invoke(
        cli, ["index", str(dataset), "-o", str(tmp_path / "m.parquet"), "--shard", "slurm"], env=env
    )
    assert result.exit_code == 0, result.output
    assert "indexed 1 route of shard 0/1, 3 frames" in result.output


def test_a_killed_worker_exits_1_with_one_line(tmp_path):
    import threading

    from test_indexing import _children, _kill_the_first_worker

    from datacur.synth import synthesize

    synthesize(tmp_path / "data", routes=8, seed=0, faults=False, frames=(40, 40), sensors=())
    stop = threading.Event()
    killer = threading.Thread(target=_kill_the_first_worker, args=(stop, _children()))
    killer.start()
    try:
        result = run("index", tmp_path / "data", "-o", tmp_path / "m.parquet", "--workers", "2", "-q")
    finally:
        stop.set()
        killer.join()
    assert result.exit_code == 1 and result.output.count("\n") == 1
    assert result.output.startswith("error: a worker process died before finishing its routes")
    assert list(tmp_path.glob("*.parquet")) == [] and list(tmp_path.glob(".*")) == []


def test_a_write_that_fails_mid_stream_leaves_the_old_manifest(make_dataset, tmp_path):
    """A real failed write: a re-index in a process that may not write files over 16 kB
    (RLIMIT_FSIZE, SIGXFSZ ignored: the write fails with EFBIG, as on a full disk)."""
    import resource
    import shutil
    import signal
    import subprocess
    import sys

    root = make_dataset(routes=6, frames=(40, 40), sensors=())
    out = tmp_path / "m.parquet"
    assert run("index", root, "-o", out, "-q").exit_code == 0
    before = out.read_bytes()
    limit = 16 * 1024
    assert len(before) > 2 * limit
    shutil.rmtree(sorted(path for path in root.glob("*/*") if path.is_dir())[0])  # a route deleted

    def small_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    command = [sys.executable, "-m", "datacur", "index", str(root), "-o", str(out), "-q"]
    failed = subprocess.run(command, capture_output=True, text=True, preexec_fn=small_files)
    assert failed.returncode == 1, failed.stderr
    assert failed.stderr.startswith(f"error: cannot write {out}:") and "File too large" in failed.stderr
    assert failed.stderr.count("\n") == 1 and "Traceback" not in failed.stderr
    assert out.read_bytes() == before  # the old manifest kept
    assert sorted(path.name for path in tmp_path.iterdir()) == ["m.parquet"]  # no temporary file left
    assert subprocess.run(command, capture_output=True).returncode == 0  # without the limit, it is rewritten
    assert out.read_bytes() != before


@pytest.mark.skipif(not hasattr(__import__("signal"), "SIGUSR1"), reason="SIGUSR1 is POSIX")
def test_sigusr1_prints_every_threads_stack_and_the_run_goes_on(make_dataset, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    root = make_dataset(routes=40, seed=2, frames=(300, 300), sensors=())
    out = tmp_path / "m.parquet"
    command = [sys.executable, "-m", "datacur", "index", str(root), "-o", str(out), "--workers", "1"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 30
    while not list(tmp_path.glob(".m.parquet.*")) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)  # the temporary output appears once the routes are being read
    os.kill(process.pid, signal.SIGUSR1)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 0, stderr
    assert "Current thread" in stderr.decode() and "index_dataset" in stderr.decode()
    assert "indexed 40 routes" in stdout.decode() and out.is_file()
