"""Every command treats its output path the same way (datacur.atomic): missing parent folders are
created; an output that is an existing folder, or below a file, is one line `error: ...`, exit 1;
an existing file the command did not write (the input manifest, a dataset file, another command's
output) is refused and left as it was, while the command's own earlier output is replaced."""

from __future__ import annotations

import shutil

import pytest
from click.testing import CliRunner

from datacur.atomic import atomic_path, check_output_file, make_output_folder, make_parent_folders
from datacur.cli import cli
from datacur.errors import OutputError
from datacur.indexing import index_dataset


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    from datacur.synth import synthesize

    folder = tmp_path_factory.mktemp("outputs")
    synthesize(folder / "data", routes=3, seed=1, faults=False, frames=(30, 30), sensors=())
    manifest = folder / "m.parquet"
    index_dataset([folder / "data"], manifest, workers=1)
    return folder / "data", manifest


#: command -> its arguments writing to OUT (the output given last).
COMMANDS = {
    "index": lambda data, manifest: ["index", data, "--workers", "1", "-q", "-o"],
    "filter": lambda data, manifest: ["filter", manifest, "-o"],
    "weights": lambda data, manifest: ["weights", manifest, "-o"],
    "weights --write-column": lambda data, manifest: ["weights", manifest, "--write-column"],
    "report": lambda data, manifest: ["report", manifest, "-o"],
    "validate": lambda data, manifest: ["validate", manifest, "-o"],
    "split": lambda data, manifest: ["split", manifest, "--val-fraction", "0.4", "-o"],
    "synth": lambda data, manifest: ["synth", "--routes", "1", "--frames", "5", "5", "--sensors", "none"],
}
NAMES = {
    "index": "m.parquet",
    "filter": "f.parquet",
    "weights --write-column": "w.parquet",
    "report": "r.html",
    "validate": "p.parquet",
    "split": "s.parquet",
}
#: what each command's message calls the outputs it may replace.
KINDS = {
    "weights": "a datacur weights file",
    "report": "a datacur report",
    "validate": "a datacur problem table",
}


def run(command: str, inputs, out):
    data, manifest = inputs
    args = [*COMMANDS[command](data, manifest), out]
    return CliRunner().invoke(cli, [str(a) for a in args])


def one_line_error(result, text: str) -> None:
    assert result.exit_code == 1, result.output
    assert result.output.strip().splitlines() == [f"error: {text}"]


@pytest.mark.parametrize("command", COMMANDS)
def test_missing_parent_folders_are_created(command, inputs, tmp_path):
    out = tmp_path / "new" / "deeper" / NAMES.get(command, "out")
    result = run(command, inputs, out)
    assert result.exit_code == 0, result.output
    assert out.is_dir() if command == "synth" else out.is_file()


@pytest.mark.parametrize("command", [c for c in COMMANDS if c != "synth"])
def test_an_existing_folder_as_output_is_one_line_exit_1(command, inputs, tmp_path):
    (tmp_path / "folder").mkdir()
    result = run(command, inputs, tmp_path / "folder")
    assert result.exit_code == 1, result.output
    assert len(result.output.strip().splitlines()) == 1
    assert result.output.startswith(
        f"error: cannot write {tmp_path / 'folder'}: it is a folder; give a file name"
    )
    assert list((tmp_path / "folder").iterdir()) == []


@pytest.mark.parametrize("command", COMMANDS)
def test_an_output_below_a_file_is_one_line_exit_1(command, inputs, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = blocker / "sub" / NAMES.get(command, "out")
    one_line_error(run(command, inputs, out), f"cannot write {out}: {blocker} is a file, not a folder")
    assert blocker.read_text() == "x" and sorted(p.name for p in tmp_path.iterdir()) == ["file"]


FILE_COMMANDS = [c for c in COMMANDS if c != "synth"]


@pytest.mark.parametrize("command", FILE_COMMANDS)
def test_an_existing_file_it_did_not_write_is_refused_and_kept(command, inputs, tmp_path):
    data, _ = inputs
    notes = tmp_path / NAMES.get(command, "out")
    notes.write_text("my notes\n")
    frame_file = next(data.glob("*/*/measurements/0000.json.gz"))
    frame_bytes = frame_file.read_bytes()
    for target in (notes, frame_file):
        what = KINDS.get(command, "a datacur manifest")
        one_line_error(
            run(command, inputs, target),
            f"{target} exists and is not {what}; remove it or choose another output",
        )
    assert notes.read_text() == "my notes\n" and frame_file.read_bytes() == frame_bytes
    assert sorted(p.name for p in tmp_path.iterdir()) == [notes.name]


@pytest.mark.parametrize("command", KINDS)
def test_its_input_manifest_as_output_is_refused_and_kept(command, inputs, tmp_path):
    data, manifest = inputs
    copy = tmp_path / "m.parquet"
    shutil.copyfile(manifest, copy)
    compare = ["--compare", copy] if command == "report" else []
    args = [command, manifest if compare else copy, *compare, "-o", copy]
    result = CliRunner().invoke(cli, [str(a) for a in args])
    one_line_error(result, f"{copy} exists and is not {KINDS[command]}; remove it or choose another output")
    assert copy.read_bytes() == manifest.read_bytes()


@pytest.mark.parametrize("command", FILE_COMMANDS)
def test_its_own_earlier_output_is_replaced(command, inputs, tmp_path):
    out = tmp_path / NAMES.get(command, "out")
    for _ in range(2):
        result = run(command, inputs, out)
        assert result.exit_code == 0, result.output
    assert out.is_file() and sorted(p.name for p in tmp_path.iterdir()) == [out.name]


def test_a_report_made_before_the_generator_tag_is_replaced(inputs, tmp_path):
    out = tmp_path / "r.html"
    assert run("report", inputs, out).exit_code == 0
    out.write_text(out.read_text().replace('<meta name="generator" content="datacur">\n', ""))
    assert run("report", inputs, out).exit_code == 0
    assert '<meta name="generator" content="datacur">' in out.read_text()


def test_synth_out_dir_that_is_a_file_is_one_line_exit_1(inputs, tmp_path):
    target = tmp_path / "file.txt"
    target.write_text("x")
    one_line_error(
        run("synth", inputs, target),
        f"{target} is a file; give a new or empty output directory",
    )
    assert target.read_text() == "x"


def test_helpers(tmp_path):
    (tmp_path / "file").write_text("x")
    assert check_output_file(tmp_path / "a" / "b.json") == tmp_path / "a" / "b.json"
    assert not (tmp_path / "a").exists()  # checking creates nothing
    with pytest.raises(OutputError, match=r"it is a folder; give a file name such as .*/report\.html$"):
        check_output_file(tmp_path, "report.html")
    with pytest.raises(OutputError, match="file is a file, not a folder"):
        check_output_file(tmp_path / "file" / "x" / "y.json")
    assert make_parent_folders(tmp_path / "a" / "b" / "c.json").parent.is_dir()
    with atomic_path(tmp_path / "p" / "q" / "r.txt") as tmp:
        tmp.write_text("done")
    assert (tmp_path / "p" / "q" / "r.txt").read_text() == "done"
    assert make_output_folder(tmp_path / "d" / "e").is_dir()
    make_output_folder(tmp_path / "d" / "e")  # an existing folder is fine
    with pytest.raises(OutputError, match=r"cannot write .*/file: it is a file$"):
        make_output_folder(tmp_path / "file")
    with pytest.raises(OutputError, match="file is a file, not a folder"):
        make_output_folder(tmp_path / "file" / "d")
    (tmp_path / "gone").symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputError, match=r"gone is a broken link \(to .*/nowhere\), not a folder$"):
        check_output_file(tmp_path / "gone" / "m.parquet")


def test_a_ctrl_c_while_the_temporary_file_is_made_leaves_nothing(tmp_path, monkeypatch):
    """SIGINT arriving just after mkstemp made the file, before atomic_path knows its name: the
    interrupt comes out as KeyboardInterrupt once the name is known, and the file is removed."""
    import signal
    import tempfile

    made = tempfile.mkstemp

    def mkstemp_then_ctrl_c(*args, **kwargs):
        result = made(*args, **kwargs)
        signal.raise_signal(signal.SIGINT)  # the handler runs here, before mkstemp returns
        return result

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp_then_ctrl_c)
    handler = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt), atomic_path(tmp_path / "out.parquet") as tmp:
        pytest.fail(f"the body ran ({tmp}) although Ctrl-C came before it")
    assert list(tmp_path.iterdir()) == []
    assert signal.getsignal(signal.SIGINT) is handler
