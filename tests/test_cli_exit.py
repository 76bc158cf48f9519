"""The console script and the scan workers freeze the objects alive at the end (the CLI) or after
start-up (a worker) out of the garbage collector's way, so that the interpreter's last collection
at exit does not walk every object the imports made: datacur.cli.skip_last_collection."""

import subprocess
import sys

import pytest

#: Runs `code`, then prints how many objects are frozen, and that the process's own output and its
#: exit handlers still work: exit handlers and teardown are not skipped, only the last walk.
PROBE = """
import atexit, gc, sys
atexit.register(lambda: print("exit handlers ran"))
{code}
print(gc.get_freeze_count() > 0)
"""

MAIN = """
from datacur import cli
sys.argv = ["datacur", "--version"]
try:
    cli.main()
except SystemExit as stop:
    print("exit code", stop.code)
"""

WORKER = """
from datacur.scanners.worker import init_worker
init_worker(builtin_scanner=True)
"""


def run(code: str) -> list[str]:
    done = subprocess.run(
        [sys.executable, "-c", PROBE.format(code=code)], capture_output=True, text=True, check=True
    )
    return done.stdout.splitlines()


def test_the_console_script_freezes_at_the_end_and_still_exits_normally():
    lines = run(MAIN)
    assert lines[0].startswith("datacur, version")
    assert lines[1:] == ["exit code 0", "True", "exit handlers ran"]


def test_a_scan_worker_freezes_after_start_up():
    assert run(WORKER) == ["True", "exit handlers ran"]


def test_nothing_is_frozen_without_them():
    assert run("import datacur.cli, datacur.scanners.worker") == ["False", "exit handlers ran"]


@pytest.mark.parametrize("args", [["--version"], ["filter", "--no-such-option"]])
def test_exit_codes_are_kept(args):
    done = subprocess.run([sys.executable, "-m", "datacur", *args], capture_output=True, text=True)
    assert done.returncode == (0 if args == ["--version"] else 2)
