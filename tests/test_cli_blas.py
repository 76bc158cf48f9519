"""`datacur` (the console script and `python -m datacur`) runs numpy's OpenBLAS with one thread,
unless the user set its thread count: datacur.cli.single_threaded_blas."""

import os
import subprocess
import sys

import pytest

from datacur.cli import BLAS_THREADS

#: Runs the CLI's main() with `datacur --version`, then prints what the process's environment says
#: and whether numpy was imported before main() returned (it must not be, or the setting is late).
PROBE = """
import os, sys
from datacur import cli
sys.argv = ["datacur", "--version"]
try:
    cli.main()
except SystemExit:
    pass
print(os.environ.get("OPENBLAS_NUM_THREADS"), "numpy" in sys.modules)
"""


def probe(**env: str) -> str:
    clean = {k: v for k, v in os.environ.items() if k not in BLAS_THREADS}
    done = subprocess.run(
        [sys.executable, "-c", PROBE], env={**clean, **env}, capture_output=True, text=True, check=True
    )
    return done.stdout.splitlines()[-1]


def test_one_blas_thread_by_default_set_before_numpy_loads():
    assert probe() == "1 False"


@pytest.mark.parametrize("name", BLAS_THREADS)
def test_a_thread_count_the_user_set_stands(name):
    assert probe(**{name: "3"}) == ("3 False" if name == "OPENBLAS_NUM_THREADS" else "None False")


def test_spawned_workers_inherit_it(tmp_path):
    """The scan workers are spawned: they get the environment main() set."""
    script = PROBE.replace(
        'print(os.environ.get("OPENBLAS_NUM_THREADS"), "numpy" in sys.modules)',
        "import multiprocessing\n"
        "with multiprocessing.get_context('spawn').Pool(1) as pool:\n"
        "    print(pool.apply(os.getenv, ('OPENBLAS_NUM_THREADS',)))",
    )
    clean = {k: v for k, v in os.environ.items() if k not in BLAS_THREADS}
    done = subprocess.run(
        [sys.executable, "-c", script], env=clean, capture_output=True, text=True, check=True
    )
    assert done.stdout.splitlines()[-1] == "1"
