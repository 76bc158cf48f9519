"""Shared fixtures: datasets built on disk by the same generator `datacur synth` uses."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# Shared machines are noisy: no per-example time limit (a slow example is not a failing one).
settings.register_profile("datacur", deadline=None)
# CI (.ci/run sets DATACUR_CI): the same examples on every run, so a result is reproducible;
# local runs draw new examples each time and keep finding new cases.
settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True)
settings.load_profile("ci" if os.environ.get("DATACUR_CI") else "datacur")

#: Real sample frames from public data (tests/data/README.md says where each comes from).
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture
def make_dataset(tmp_path_factory):
    """Factory: make_dataset(routes=4, seed=0, faults=False, **options) -> dataset root on disk."""

    def make(routes: int = 4, seed: int = 0, faults: bool = False, **options) -> Path:
        from datacur.synth import synthesize

        root = tmp_path_factory.mktemp("dataset") / "data"
        synthesize(root, routes=routes, seed=seed, faults=faults, **options)
        return root

    return make


def check_manifest(path: Path, *flags: str) -> None:
    """Assert that `path` meets the contract (datacur's own checker); flags: --filtered, --keep-all."""
    from datacur.contract import check_manifest as problems_of

    unknown = set(flags) - {"--filtered", "--keep-all"}
    assert not unknown, f"unknown check flags {unknown}"
    problems = problems_of(path, filtered="--filtered" in flags, keep_all="--keep-all" in flags)
    assert problems == [], f"{path} breaks the manifest contract: {problems}"
