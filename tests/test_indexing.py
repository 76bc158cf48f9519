import os
import shutil

import polars as pl
import pytest
from conftest import check_manifest
from factories import results, write_json_gz, write_route

from datacur.errors import OutputError, ScanError
from datacur.indexing import default_output, detect_format, index_dataset
from datacur.manifest import read_manifest, read_metadata

A = "Accident/Town12_Rep0_1044_0_route0_11_27_14_03_59"
B = "HighwayCutIn/Town13_Rep1_2000_0_route4_11_27_15_00_00"
EMPTY = "HighwayCutIn/FAILED_Town13_Rep0_2001_0_route5_11_27_15_00_00"


@pytest.fixture
def dataset(tmp_path):
    root = tmp_path / "data"
    write_route(root, A, frames=4, results=results("Perfect"))
    folder = write_route(
        root, B, frames=3, results=results("Failed - Agent timed out", 20.0, route_timeout=1)
    )
    (folder / "measurements" / "0001.json.gz").write_bytes(b"")
    (root / EMPTY).mkdir(parents=True)
    (root / "README.txt").write_text("stray")
    return root


@pytest.mark.parametrize("workers", [1, 2])
def test_index_writes_every_frame_and_every_route(dataset, tmp_path, workers):
    out = tmp_path / "m.parquet"
    summary = index_dataset([dataset], out, workers=workers)
    frame = read_manifest(out)
    assert frame.height == 7 == summary.frames
    assert frame["route"].to_list() == [A] * 4 + [B] * 3
    assert frame.filter(~pl.col("valid"))["error_kind"].to_list() == ["empty_file"]
    assert summary.invalid_frames == 1 and summary.error_kinds == {"empty_file": 1}
    assert summary.routes == 3 and summary.empty_routes == 1
    meta = read_metadata(out)
    assert [r["route"] for r in meta["routes"]] == [A, EMPTY, B]
    assert meta["routes"][1]["error"] == "empty route folder"
    assert meta["format"] == "pdm-lite" and meta["root"] == str(dataset) and meta["fps"] == 4.0
    assert meta["lineage"][0]["command"] == "index" and meta["lineage"][0]["rows_out"] == 7
    check_manifest(out)


def test_reindex_reads_only_changed_routes(dataset, tmp_path):
    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    first = read_manifest(out)
    again = index_dataset([dataset], out, workers=1)
    assert (again.routes_read, again.routes_reused) == (0, 3)
    assert read_manifest(out).equals(first, null_equal=True)
    measurements = dataset / B / "measurements" / "0001.json.gz"
    write_json_gz(measurements, {"speed": 1.0, "target_speed": 2.0, "brake": False, "route": [[1.0, 0.0]]})
    os.utime(measurements, ns=(1, 1))
    changed = index_dataset([dataset], out, workers=2)
    assert (changed.routes_read, changed.routes_reused) == (1, 2)
    after = read_manifest(out)
    assert after.height == 7 and after.filter(pl.col("route") == B)["valid"].all()
    assert after.filter(pl.col("route") == A).equals(first.filter(pl.col("route") == A), null_equal=True)
    check_manifest(out)


def test_new_and_removed_routes_are_picked_up(dataset, tmp_path):
    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    write_route(dataset, "Accident/Town01_Rep0_9_0_route1_01_01_00_00_00", frames=2, results=results())
    summary = index_dataset([dataset], out, workers=1)
    assert (summary.routes, summary.routes_read) == (4, 1) and read_manifest(out).height == 9
    assert summary.routes_removed == 0 and "(1 read, 3 unchanged)" in summary.format()
    shutil.rmtree(dataset / "Accident" / "Town01_Rep0_9_0_route1_01_01_00_00_00")
    removed = index_dataset([dataset], out, workers=1)
    assert (removed.routes, removed.routes_read, removed.routes_removed) == (3, 0, 1)
    assert "indexed 3 routes (0 read, 3 unchanged, 1 removed)" in removed.format()


def test_several_roots_in_one_manifest(dataset, tmp_path):
    other = tmp_path / "other"
    write_route(other, "Accident/Town05_Rep0_1_0_route0_01_01_00_00_00", frames=2, results=results())
    out = tmp_path / "m.parquet"
    index_dataset([dataset, other], out, workers=1)
    frame = read_manifest(out)
    assert frame.height == 9 and set(frame["root"]) == {str(dataset), str(other)}
    assert read_metadata(out)["roots"] == [str(dataset), str(other)]
    one = index_dataset(str(other), tmp_path / "one.parquet", workers=1)  # one root as a string
    assert one.routes == 1 and read_metadata(one.output)["roots"] == [str(other)]
    with pytest.raises(ScanError, match="is given twice as a root"):
        index_dataset([dataset, dataset], tmp_path / "dup.parquet", workers=1)
    copy = tmp_path / "copy"
    shutil.copytree(other, copy)  # another root holding the same route: one of the two is meant
    with pytest.raises(ScanError, match="route Accident/Town05_Rep0_1_0_route0_01_01_00_00_00 is in both"):
        index_dataset([other, copy], tmp_path / "dup.parquet", workers=1)


def test_root_without_routes_and_unknown_layout(tmp_path):
    (tmp_path / "nothing" / "here").mkdir(parents=True)
    with pytest.raises(ScanError, match="no known dataset layout"):
        index_dataset([tmp_path / "nothing"], tmp_path / "m.parquet")
    with pytest.raises(ScanError, match="no pdm-lite route folders"):
        index_dataset([tmp_path / "nothing"], tmp_path / "m.parquet", fmt="pdm-lite")
    assert not (tmp_path / "m.parquet").exists()


def test_default_output_and_detection(dataset):
    assert default_output([dataset]).as_posix() == "manifests/data.parquet"
    assert detect_format(dataset) == "pdm-lite"


def test_progress_is_reported_per_route(dataset, tmp_path):
    calls = []
    index_dataset([dataset], tmp_path / "m.parquet", workers=1, progress=lambda *a: calls.append(a))
    assert calls == [(1, 3, 4), (2, 3, 4), (3, 3, 7)]


def test_a_file_that_is_not_a_manifest_is_never_overwritten(dataset, tmp_path):
    notes = tmp_path / "notes.parquet"
    notes.write_text("my notes")
    with pytest.raises(OutputError, match="exists and is not a datacur manifest"):
        index_dataset([dataset], notes, workers=1)
    assert notes.read_text() == "my notes"
    with pytest.raises(OutputError, match="it is a folder"):
        index_dataset([dataset], tmp_path, workers=1)


def test_a_manifest_of_another_schema_version_is_replaced(dataset, tmp_path):
    from datacur.manifest import SCHEMA_VERSION, write_manifest

    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    old = read_manifest(out)
    write_manifest(old, out, {**read_metadata(out), "schema_version": 0})
    summary = index_dataset([dataset], out, workers=1)
    assert summary.routes_read == 3 and read_metadata(out)["schema_version"] == SCHEMA_VERSION


def test_ctrl_c_while_workers_start_is_held_and_raised_after(tmp_path):
    import signal
    import threading
    import time

    from datacur.pool import _interrupts_held

    # Another thread that does not block SIGINT (as polars' and arrow's pools do) gets the signal.
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        with pytest.raises(KeyboardInterrupt), _interrupts_held():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)
            reached = True  # the signal did not interrupt the spawning
    finally:
        stop.set()
        other.join()
    assert reached
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])


def test_parallel_index_leaves_the_interrupt_handling_as_it_was(dataset, tmp_path):
    import signal

    index_dataset([dataset], output=tmp_path / "m.parquet", workers=2)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])


def test_scan_workers_of_builtin_scanners_do_not_import_pandas():
    """pyarrow's pandas probe costs a worker ~0.3 s; skipped, pandas conversions still work."""
    import subprocess
    import sys

    code = """
import sys
from datacur.scanners.worker import init_worker
init_worker(builtin_scanner=True)
import pyarrow as pa
from datacur.scanners.columns import points_array
pa.array(["a", None]); points_array([[[1.0, 2.0]], None])
assert "pandas" not in sys.modules, "pandas was imported"
import pandas as pd
assert pa.Table.from_pandas(pd.DataFrame({"a": pd.Categorical(["x"])})).num_rows == 1
"""
    subprocess.run([sys.executable, "-c", code], check=True)
    third_party = code.replace("builtin_scanner=True", "builtin_scanner=False").replace(
        'assert "pandas" not in sys.modules', 'assert "pandas" in sys.modules'
    )
    subprocess.run([sys.executable, "-c", third_party], check=True)


def test_paths_resolve_from_another_folder(dataset, tmp_path, monkeypatch):
    from datacur.manifest import path_expr

    monkeypatch.chdir(dataset.parent)
    index_dataset(["data"], "m.parquet", workers=1)  # the root given relative to this folder
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    out = tmp_path / "m.parquet"
    meta = read_metadata(out)
    assert meta["root"] == str(dataset) and meta["roots"] == [str(dataset)]
    frame = read_manifest(out).with_columns(path_expr("measurements_path", meta), path_expr("rgb_path", meta))
    assert frame["root"].unique().to_list() == [str(dataset)]
    paths = frame["measurements_path"].drop_nulls().to_list() + frame["rgb_path"].to_list()
    assert len(paths) == 14 and all(os.path.isabs(p) and os.path.isfile(p) for p in paths)
    again = index_dataset([dataset], out, workers=1)  # the same roots, given otherwise: reused
    assert again.routes_reused == 3


def test_disk_bytes_per_route_and_kept_on_reindex(dataset, tmp_path):
    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    by_route = {r["route"]: r["disk_bytes"] for r in read_metadata(out)["routes"]}
    for route in (A, B):
        files = [p for p in (dataset / route).rglob("*") if p.is_file()]
        assert by_route[route] == sum(p.stat().st_size for p in files) > 0
    assert by_route[EMPTY] == 0
    index_dataset([dataset], out, workers=1)
    assert {r["route"]: r["disk_bytes"] for r in read_metadata(out)["routes"]} == by_route


def test_a_manifest_without_disk_bytes_is_read_again(dataset, tmp_path):
    from datacur.manifest import write_manifest

    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    meta = read_metadata(out)
    old = [{k: v for k, v in r.items() if k != "disk_bytes"} for r in meta["routes"]]
    write_manifest(read_manifest(out), out, {**meta, "routes": old})
    summary = index_dataset([dataset], out, workers=1)
    assert summary.routes_read == 3 and all("disk_bytes" in r for r in read_metadata(out)["routes"])


def test_non_utf8_names_are_counted_for_the_summary(dataset, tmp_path):
    with open(os.fsencode(dataset / A / "rgb") + b"/stray\xff", "wb") as handle:
        handle.write(b"x")
    os.rename(os.fsencode(dataset / B), os.fsencode(dataset / "HighwayCutIn") + b"/Town13_Rep1_\xe9")
    out = tmp_path / "m.parquet"
    summary = index_dataset([dataset], out, workers=2)
    assert (summary.undecodable_names, summary.undecodable_routes) == (2, 2)
    assert summary.frames == 7 and summary.route_errors == 1  # the empty folder only
    frame = read_manifest(out)
    assert "HighwayCutIn/Town13_Rep1_\\xe9" in frame["route"].to_list()
    again = index_dataset([dataset], out, workers=1)
    assert again.routes_reused == 3 and again.undecodable_names == 2
    check_manifest(out)


# --- incremental re-index: folder-stat fingerprints, no rewrite when nothing changed ---------------


def settle(root, age: float = 3600.0):
    """Age every folder and file of `root` by `age` seconds: a dataset collected a while ago, whose
    folder stats datacur trusts (datacur.scanners.fingerprints.SETTLE_SECONDS)."""
    import time

    when = time.time() - age
    for folder, _, names in os.walk(root):
        for name in names:
            os.utime(os.path.join(folder, name), (when, when))
        os.utime(folder, (when, when))


def routes_table(path):
    return read_metadata(path)["routes"]


@pytest.mark.parametrize("settled", [True, False])
def test_an_unchanged_reindex_does_not_rewrite_the_manifest(dataset, tmp_path, settled):
    if settled:
        settle(dataset)
    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=2)
    before = os.stat(out)
    again = index_dataset([dataset], out, workers=2)
    after = os.stat(out)
    assert (again.routes_read, again.routes_reused, again.rewritten) == (0, 3, False)
    assert (after.st_ino, after.st_mtime_ns, after.st_size) == (
        before.st_ino,
        before.st_mtime_ns,
        before.st_size,
    )
    assert again.frames == 7 and again.invalid_frames == 1 and again.empty_routes == 1
    assert again.format().endswith("(nothing changed: not rewritten)")
    fingerprints = [route["fingerprint"] for route in routes_table(out)]
    assert all(f.startswith("settled:") for f in fingerprints) == settled


def test_an_unchanged_reindex_runs_without_pyarrow(dataset, tmp_path):
    """The no-op decision reads the footer in plain Python (datacur.parquet_footer): the CLI process
    of a re-index that changes nothing never imports pyarrow or numpy (about half its time)."""
    import subprocess
    import sys
    import textwrap

    settle(dataset)
    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    code = f"""
        import sys
        from click.testing import CliRunner
        from datacur.cli import cli
        result = CliRunner().invoke(cli, ["index", {str(dataset)!r}, "-o", {str(out)!r}])
        assert result.exit_code == 0, result.output
        print(result.output.strip().endswith("(nothing changed: not rewritten)"))
        print(sorted(name for name in ("pyarrow", "numpy", "polars", "msgspec") if name in sys.modules))
    """
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n") == ["True", "[]", ""]


def test_columns_rewritten_by_another_tool_are_seen_without_pyarrow(dataset, tmp_path):
    """A manifest whose columns were rewritten by pyarrow with its metadata kept (a column dropped)
    no longer matches the schema digest ManifestWriter recorded: every route is read again."""
    import pyarrow.parquet as pq

    settle(dataset)
    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    table = pq.read_table(out)
    pq.write_table(table.drop_columns(["steer"]), out)  # the datacur metadata goes along
    assert read_metadata(out)["routes"]
    again = index_dataset([dataset], out, workers=1)
    assert (again.routes_read, again.routes_reused, again.rewritten) == (3, 0, True)
    assert pq.read_table(out).equals(table)


def test_a_scanner_whose_schema_is_not_fixed_is_compared_live(dataset, tmp_path):
    """A third-party scanner (or a built-in one with `configure`) may change its columns without a
    schema_version: its Arrow schema is compared with the manifest's, footer digest or not."""
    import pyarrow as pa

    from datacur.indexing import _previous_manifest
    from datacur.manifest_metadata import check_replaceable
    from datacur.scanners.pdm_lite import SCANNER, PdmLiteScanner

    class Extended(PdmLiteScanner):
        def schema(self) -> pa.Schema:
            return super().schema().append(pa.field("extra", pa.int32()))

    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    metadata = read_metadata(out)
    identity = {key: metadata.get(key) for key in ("format", "roots", "scanner_version")}
    footer = check_replaceable(out)
    assert _previous_manifest(out, footer, identity, SCANNER) is not None
    assert _previous_manifest(out, footer, identity, PdmLiteScanner()) is not None
    assert _previous_manifest(out, footer, identity, Extended()) is None  # this test's module: not datacur's


def test_fixed_scanner_columns_change_only_with_the_datacur_version():
    """A re-index trusts a built-in scanner without `configure` to keep its columns while its
    `scanner_version` (datacur's version) stays (datacur.indexing._fixed_schema). If this fails,
    the columns changed: give datacur a new version (datacur/_version.py), so that re-indexes read
    every route again, and pin that version's columns here."""
    import hashlib

    from datacur import __version__
    from datacur.indexing import _fixed_schema
    from datacur.plugins import SCANNERS, load_plugin, plugin_names

    pinned = {
        "0.1.0": {"bench2drive": "6fabdd5f727feb2a", "pdm-lite": "6fe81ed0254119fd"},
    }
    digests = {}
    for name in plugin_names(SCANNERS):
        scanner = load_plugin(SCANNERS, name)
        if _fixed_schema(scanner):
            columns = "\n".join(f"{f.name}: {f.type} {f.nullable}" for f in scanner.schema())
            digests[name] = hashlib.sha256(columns.encode()).hexdigest()[:16]
    assert digests == pinned.get(__version__), f"pin the columns of datacur {__version__}: {digests}"


def _replace_file(path, data: bytes):
    """How a collector or a fix-up tool changes a file: a new file renamed over the old one."""
    tmp = path.with_name(path.name + ".new")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _change(root, change):
    import shutil

    from factories import sample_measurements, write_json_gz

    if change == "edit":  # a measurements file replaced by a corrected one
        fixed = root / A / "measurements" / "0002.json.gz.tmp"
        write_json_gz(fixed, {**sample_measurements(), "speed": 42.0})
        os.replace(fixed, root / A / "measurements" / "0002.json.gz")
    elif change == "add-frame":  # the collector wrote one more frame
        write_json_gz(root / A / "measurements" / "0004.json.gz", sample_measurements())
    elif change == "add-sensor-file":
        _replace_file(root / B / "rgb" / "0009.jpg", b"\xff\xd8\xff")
    elif change == "add-route":
        write_route(root, "Accident/Town01_Rep0_9_0_route1_01_01_00_00_00", frames=2, results=results())
    elif change == "delete-route":
        shutil.rmtree(root / A)
    elif change == "rename-route":
        os.rename(root / A, root / "Accident" / "Town12_Rep1_1044_0_route0_11_27_14_03_59")
    elif change == "recollect-route":  # a re-collected route replaces its folder
        shutil.rmtree(root / B)
        write_route(root, B, frames=5, results=results("Perfect"))
    elif change == "results":
        _replace_file(root / A / "results.json.gz", b"")


CHANGES = [
    "edit",
    "add-frame",
    "add-sensor-file",
    "add-route",
    "delete-route",
    "rename-route",
    "recollect-route",
    "results",
]


@pytest.mark.parametrize("change", CHANGES)
def test_an_incremental_reindex_equals_a_full_index(dataset, tmp_path, change):
    settle(dataset)
    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    _change(dataset, change)
    incremental = index_dataset([dataset], out, workers=2)
    full = index_dataset([dataset], tmp_path / "full.parquet", workers=1)
    assert incremental.rewritten and incremental.routes_read <= 1 < incremental.routes_reused
    assert incremental.routes_read == (change not in ("delete-route",))
    assert read_manifest(out).equals(read_manifest(tmp_path / "full.parquet"), null_equal=True)
    assert routes_table(out) == routes_table(tmp_path / "full.parquet")
    assert incremental.frames == full.frames
    check_manifest(out)


def test_a_route_still_being_written_is_compared_file_by_file(dataset, tmp_path):
    """Within SETTLE_SECONDS of a change the folder mtime may not have ticked (coarse timestamps): a
    frame file added with the folder's mtime put back is still seen."""
    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)  # fresh: full fingerprints
    folder = dataset / A / "measurements"
    stat = os.stat(folder)
    from factories import sample_measurements, write_json_gz

    write_json_gz(folder / "0004.json.gz", sample_measurements())
    os.utime(folder, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # as if in the same timestamp tick
    again = index_dataset([dataset], out, workers=1)
    assert again.routes_read == 1 and read_manifest(out).height == 8


def test_a_different_scanner_version_reads_every_route(dataset, tmp_path):
    import json

    import pyarrow.parquet as pq

    out = tmp_path / "m.parquet"
    index_dataset([dataset], out, workers=1)
    meta = read_metadata(out)
    assert meta["scanner_version"]
    table = pq.read_table(out)
    older = {**meta, "scanner_version": "0.0.1"}
    pq.write_table(table.replace_schema_metadata({b"datacur": json.dumps(older).encode()}), out)
    again = index_dataset([dataset], out, workers=1)
    assert (again.routes_read, again.routes_reused) == (3, 0)


# --- a worker killed mid-run ------------------------------------------------------------------------


def _kill_the_first_worker(stop, before=frozenset()):
    """Kill (SIGKILL) the first child process started after `before` (pids), once one appears."""
    import multiprocessing
    import signal
    import time

    while not stop.is_set():
        children = [child for child in multiprocessing.active_children() if child.pid not in before]
        if children:
            os.kill(children[0].pid, signal.SIGKILL)
            return
        time.sleep(0.005)


def _children():
    import multiprocessing

    return frozenset(child.pid for child in multiprocessing.active_children())


@pytest.mark.parametrize(
    "error", [OSError("handle is closed"), ValueError("bad value(s) in fds_to_keep")], ids=["os", "value"]
)
def test_a_worker_dying_while_the_next_one_starts_is_the_same_clean_error(tmp_path, monkeypatch, error):
    # The race the killed-worker test below hits now and then: the executor's pipes are closed
    # (a worker died) while it still starts the next worker for a submitted task: OSError, or
    # ValueError from the spawn given the closed descriptor (both seen in the full suite).
    from concurrent.futures import ProcessPoolExecutor

    from datacur.synth import synthesize

    synthesize(tmp_path / "data", routes=4, seed=0, faults=False, frames=(5, 5), sensors=())
    out = tmp_path / "out" / "m.parquet"

    def submit_on_closed_pipes(self, *args, **kwargs):
        raise error

    monkeypatch.setattr(ProcessPoolExecutor, "submit", submit_on_closed_pipes)
    with pytest.raises(ScanError, match="a worker process died"):
        index_dataset([tmp_path / "data"], out, workers=2)
    assert not out.parent.exists() or list(out.parent.iterdir()) == []


@pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_killed_worker_fails_the_run_and_leaves_the_old_manifest(tmp_path):
    import threading

    from datacur.synth import synthesize

    root = tmp_path / "data"
    synthesize(root, routes=12, seed=0, faults=False, frames=(40, 40), sensors=())
    old = tmp_path / "old-data"
    write_route(old, A, frames=2, results=results())
    out = tmp_path / "out" / "m.parquet"
    index_dataset([old], out, workers=1)  # a manifest of other data: every route is read
    before = out.read_bytes()
    stop, existing = threading.Event(), _children()  # (children of other tests may still be around)
    killer = threading.Thread(target=_kill_the_first_worker, args=(stop, existing))
    killer.start()
    try:
        with pytest.raises(ScanError, match="a worker process died"):
            index_dataset([root], out, workers=2)
    finally:
        stop.set()
        killer.join()
    assert out.read_bytes() == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["m.parquet"]  # no partial output
    assert _children() <= existing  # the other worker was stopped too


def test_a_route_table_travels_as_a_bare_batch_when_it_has_the_declared_schema():
    import pyarrow as pa

    from datacur.scanners.worker import BATCH, STREAM, from_ipc, to_ipc

    schema = pa.schema([("route", pa.string()), ("frame", pa.int32()), ("speed", pa.float64())])
    table = pa.table({"route": ["a", "a"], "frame": [0, 1], "speed": [1.5, None]}, schema=schema)
    chunked = pa.concat_tables([table.slice(0, 1), table.slice(1, 1)])  # two chunks: one batch sent
    for rows in (table, chunked):
        data = to_ipc(rows, schema)
        assert data[0] == BATCH and from_ipc(data, schema).equals(table)
    with pytest.raises(ValueError, match="needs the schema"):
        from_ipc(to_ipc(table, schema))
    other = table.append_column("extra", pa.array([1, 2]))  # a scanner's own columns: a stream
    empty = table.slice(0, 0)
    coded = pa.schema([("route", pa.dictionary(pa.int8(), pa.string()))])
    dictionary = pa.table({"route": pa.array(["a", "b"]).dictionary_encode()}, schema=coded)
    for rows, declared in ((other, schema), (empty, schema), (dictionary, coded), (table, None)):
        data = to_ipc(rows, declared)
        assert data[0] == STREAM and from_ipc(data, declared).equals(rows)


class _TogetherFails:
    """The PDM-Lite scanner, except that reading routes together raises and one route cannot be
    read at all (scan_batch must then read them one by one and record that one as failed)."""

    name, fps, params = "pdm-lite", 4.0, ()

    def __init__(self, broken):
        from datacur.scanners.pdm_lite import SCANNER

        self.scanner, self.broken = SCANNER, broken

    def schema(self):
        return self.scanner.schema()

    def fingerprint(self, route_dir):
        return self.scanner.fingerprint(route_dir)

    def scan_route(self, root, route_dir):
        if route_dir.name == self.broken:
            raise OSError("broken disk")
        return self.scanner.scan_route(root, route_dir)

    def scan_routes(self, routes):
        raise RuntimeError("not together")


class _OwnColumns:
    """A third-party scanner without scan_routes whose tables differ in schema and length."""

    name, fps, params = "own", 10.0, ()

    def schema(self):
        import pyarrow as pa

        return pa.schema([("route", pa.string()), ("frame", pa.int32())])

    def fingerprint(self, route_dir):
        return "f"

    def scan_route(self, root, route_dir):
        import pyarrow as pa

        from datacur.scanners import RouteScan

        n = int(route_dir.name)
        table = pa.table({"route": [route_dir.name] * n, "frame": pa.array(range(n), pa.int32())})
        if n % 3 == 2:  # a column of its own: another schema, sent as its own message
            table = table.append_column("extra", pa.array([1.5] * n))
        return RouteScan(table, {"route": route_dir.name, "frames": n, "error": None})


def test_a_batch_of_routes_comes_back_route_by_route(dataset, tmp_path):
    from datacur.scanners.pdm_lite import SCANNER
    from datacur.scanners.worker import route_tables, scan_batch

    routes = [str(route) for route in SCANNER.find_routes(dataset)]
    batch = [(str(dataset), route) for route in routes]
    schema = SCANNER.schema()
    for scanner in (SCANNER, _TogetherFails(broken=os.path.basename(routes[1]))):
        back = list(route_tables(iter([scan_batch((scanner, batch))]), schema))
        assert [kind for kind, _, _ in back] == [
            "scanned",
            "failed" if scanner is not SCANNER else "scanned",
            "scanned",
        ]
        for route, (kind, table, info) in zip(routes, back, strict=True):
            if kind == "failed":
                assert table is None and info["error"] == "route could not be read: broken disk"
                continue
            alone = SCANNER.scan_route(dataset, type(dataset)(route))
            assert info == alone.info
            assert (table is None) == (alone.table.num_rows == 0)
            assert table is None or table.equals(alone.table)

    # a third-party scanner's tables: several schemas, empty ones, in two batches
    for n in range(8):
        (tmp_path / "own" / str(n)).mkdir(parents=True)
    own = _OwnColumns()
    folders = [str(tmp_path / "own" / str(n)) for n in (0, 2, 1, 3, 5, 4, 0, 2, 7, 6)]
    batches = [
        (own, [(str(tmp_path), f) for f in folders[:6]]),
        (own, [(str(tmp_path), f) for f in folders[6:]]),
    ]
    results = [scan_batch(b) for b in batches]
    assert len(results[0][0]) == 4  # messages: (0 rows: none) 2+ | 1, 3 | 5+ | 4
    back = list(route_tables(iter(results), own.schema()))
    for folder, (kind, table, info) in zip(folders, back, strict=True):
        expected = own.scan_route(tmp_path, type(tmp_path)(folder)).table
        assert kind == "scanned" and info["frames"] == expected.num_rows
        assert (table is None) if expected.num_rows == 0 else table.equals(expected)


def test_a_worker_killed_while_sending_a_result_fails_the_run_instead_of_hanging(tmp_path):
    """The executor's manager thread waits forever for the rest of a half-sent message (the other
    workers and this process hold the pipe's write end): run_tasks notices the worker gone."""
    import threading
    import time

    from pool_tasks import quick_or_killed_while_sending

    from datacur.pool import run_tasks

    go = tmp_path / "go"
    outcome: list[object] = []
    existing = _children()

    def run() -> None:
        results = run_tasks(quick_or_killed_while_sending, [(0, ""), (1, str(go))], workers=2)
        try:
            outcome.append(next(results))
            go.touch()  # job 1 may send half its result and die now
            outcome.extend(results)
        except ScanError as error:
            outcome.append(error)

    started = time.monotonic()
    runner = threading.Thread(target=run, daemon=True)
    runner.start()
    runner.join(timeout=60)
    assert not runner.is_alive(), "the run hung"
    assert outcome[0] == b"done"
    assert isinstance(outcome[-1], ScanError) and "a worker process died" in str(outcome[-1])
    assert time.monotonic() - started < 30
    assert _children() <= existing  # the other worker was stopped too


def test_stopping_the_pool_while_a_worker_sends_a_result_does_not_hang(tmp_path):
    """A worker terminated in the middle of sending a result leaves half a message in the result
    pipe; the executor's manager thread then waited for the rest forever (this process holds the
    pipe's write end too), and the shutdown with it: a Ctrl-C that never returned (seen in CI)."""
    import threading
    import time

    from pool_tasks import quick_or_half_sent

    from datacur.pool import run_tasks

    marker = tmp_path / "half-sent"
    results = run_tasks(quick_or_half_sent, [(0, ""), (1, str(marker))], workers=2)
    assert next(results) == b"done"  # the pool runs
    (tmp_path / "half-sent.go").touch()
    deadline = time.monotonic() + 60
    while not marker.exists() and time.monotonic() < deadline:  # job 1 has sent half a message
        time.sleep(0.01)
    assert marker.exists()
    closing = threading.Thread(target=results.close, daemon=True)  # as on Ctrl-C: stop the workers
    closing.start()
    closing.join(timeout=60)
    assert not closing.is_alive(), "stopping the pool hung"


def test_the_pool_starts_every_worker_at_the_first_submit():
    """Before the executor's manager thread runs, so a worker dying early cannot race the start of
    the next one (datacur.pool._spawn_all_at_first_submit)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from datacur.pool import _spawn_all_at_first_submit

    executor = ProcessPoolExecutor(3, mp_context=multiprocessing.get_context("spawn"))
    _spawn_all_at_first_submit(executor)
    try:
        assert executor.submit(int, "7").result(timeout=60) == 7
        assert len(executor._processes) == 3  # one submit, three workers
    finally:
        executor.shutdown()


def test_the_pool_starts_no_more_workers_than_it_has_chunks():
    """--workers 8 for two routes starts two processes (each costs a start-up), not eight."""
    import multiprocessing

    from pool_tasks import worker_pid

    from datacur.pool import run_tasks

    before = {child.pid for child in multiprocessing.active_children()}
    results = run_tasks(worker_pid, [0, 1], workers=8)
    first = next(results)
    started = {child.pid for child in multiprocessing.active_children()} - before
    assert first in started and len(started) == 2
    assert len(list(results)) == 1


def test_the_pool_starts_its_workers_when_called_and_closing_it_stops_them(tmp_path):
    """run_tasks submits every job at the call (the workers import while the caller goes on);
    closing the generator without taking a result stops them."""
    import multiprocessing
    import time

    from pool_tasks import touch_and_wait

    from datacur.pool import run_tasks

    before = {child.pid for child in multiprocessing.active_children()}
    jobs = [str(tmp_path / name) for name in ("a", "b")]
    results = run_tasks(touch_and_wait, jobs, workers=2)  # no next(): the jobs run anyway
    started = {child.pid for child in multiprocessing.active_children()} - before
    assert len(started) == 2
    deadline = time.monotonic() + 60
    while not all(os.path.exists(job) for job in jobs):
        assert time.monotonic() < deadline, "the jobs did not start before the first result was asked for"
        time.sleep(0.01)
    results.close()  # the jobs still wait for their .go files: stopped, not waited for
    assert not started & {child.pid for child in multiprocessing.active_children()}
