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
