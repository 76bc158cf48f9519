"""pyarrow's pandas probe is skipped where only datacur's code runs, and nowhere else.

Each case runs in a fresh interpreter: the probe's outcome is process-wide.
"""

import subprocess
import sys
import textwrap

from factories import manifest, route_rows, write


def run(code: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, check=True
    )
    return done.stdout.strip()


def test_filter_with_built_in_filters_does_not_import_pandas(tmp_path):
    source = tmp_path / "m.parquet"
    write(manifest(route_rows("S/Town12_Rep0_a", frames=30)), source)
    printed = run(
        f"""
        import sys
        from click.testing import CliRunner
        from datacur.cli import cli
        result = CliRunner().invoke(cli, ["filter", {str(source)!r}, "-o", {str(tmp_path / "f.parquet")!r}])
        assert result.exit_code == 0, result.output
        print("pandas" in sys.modules)
        """
    )
    assert printed == "False"


def test_a_third_party_function_keeps_the_probe():
    printed = run(
        """
        import sys
        from datacur.pandas_probe import skip_if_only_datacur
        from datacur.filters.valid import FILTER
        def third_party(frame, params, seed): ...
        skip_if_only_datacur([FILTER.apply, third_party])
        import pyarrow as pa
        pa.array([1])
        print("pandas" in sys.modules)
        """
    )
    assert printed == "True"


def test_pandas_conversions_still_work_after_the_skip():
    printed = run(
        """
        import sys
        from datacur.pandas_probe import skip_if_only_datacur
        from datacur.filters.valid import FILTER
        skip_if_only_datacur([FILTER.apply])
        import pyarrow as pa
        pa.array([1])
        before = "pandas" in sys.modules
        frame = pa.table({"x": [1, 2]}).to_pandas()
        back = pa.Table.from_pandas(frame, preserve_index=False)
        print(before, list(frame["x"]), back.column("x").to_pylist())
        """
    )
    assert printed == "False [1, 2] [1, 2]"


def small_dataset(tmp_path):
    """A 2-route PDM-Lite dataset: too few routes for worker processes, so a command that indexes
    it reads them in its own process."""
    from factories import write_route

    root = tmp_path / "data"
    for name in ("Town12_Rep0_a", "Town12_Rep0_b"):
        write_route(root, f"S/{name}", frames=3)
    return root


def imports_pandas(args: list[str], env: dict[str, str] | None = None) -> str:
    """Runs `datacur ARGS` in a fresh interpreter; prints whether pandas got imported."""
    import os

    code = f"""
        import sys
        from click.testing import CliRunner
        from datacur.cli import cli
        result = CliRunner().invoke(cli, {[str(arg) for arg in args]!r})
        assert result.exit_code == 0, result.output
        print("pandas" in sys.modules)
        """
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, **(env or {})},
    )
    return done.stdout.strip()


def test_commands_that_run_only_datacur_code_do_not_import_pandas(tmp_path):
    root = small_dataset(tmp_path)
    out = tmp_path / "m.parquet"
    assert imports_pandas(["index", root, "-o", out, "--format", "pdm-lite"]) == "False"
    assert imports_pandas(["validate", root]) == "False"
    assert imports_pandas(["split", out, "--val-fraction", "0.5", "-o", tmp_path / "s.parquet"]) == "False"
    weights = ["weights", out, "-o", tmp_path / "w.json", "--write-column", tmp_path / "w.parquet"]
    assert imports_pandas(weights) == "False"


def test_index_keeps_the_probe_when_a_third_party_scanner_is_installed(tmp_path):
    """Any third-party scanner might run in the CLI's process, so the probe stays."""
    import os

    plugin = tmp_path / "plugin"
    plugin.mkdir()
    (plugin / "thirdparty_scanner.py").write_text("from datacur.scanners.pdm_lite import SCANNER\n")
    info = plugin / "thirdparty_scanner-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: thirdparty-scanner\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[datacur.scanners]\nmy-layout = thirdparty_scanner:SCANNER\n")
    env = {"PYTHONPATH": os.pathsep.join(filter(None, [str(plugin), os.environ.get("PYTHONPATH")]))}
    args = ["index", small_dataset(tmp_path), "-o", tmp_path / "m.parquet", "--format", "pdm-lite"]
    assert imports_pandas(args, env) == "True"


def test_after_import_runs_once_the_module_has_executed():
    """`after_import` (how index defers the skip until pyarrow is imported, if ever) runs the action
    right after the module's import, leaves the module as imported without it, and steps aside."""
    printed = run(
        """
        import sys
        from datacur.pandas_probe import after_import
        assert "colorsys" not in sys.modules
        after_import("colorsys", lambda: print("ran", sys.modules["colorsys"].rgb_to_hsv(1, 0, 0)))
        print("before")
        import colorsys
        print(type(colorsys.__loader__).__name__, type(colorsys.__spec__.loader).__name__)
        print(any(type(finder).__name__ == "_AfterImport" for finder in sys.meta_path))
        after_import("colorsys", lambda: print("at once"))
        """
    )
    assert printed.splitlines() == [
        "before",
        "ran (0.0, 1.0, 1)",
        "SourceFileLoader SourceFileLoader",
        "False",
        "at once",
    ]
