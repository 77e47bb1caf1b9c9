"""Shared fixtures. Tests that need the real motion capture read it from $HSN_SIM_DATA; without it they
skip, except under CI (CI=true), where a missing dataset is a failure."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def require_data() -> Path:
    root = os.environ.get("HSN_SIM_DATA")
    path = Path(root) if root else None
    if path is None or not path.is_dir():
        message = f"motion-capture data not found (HSN_SIM_DATA={root!r})"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message + "; CI must provide it")
        pytest.skip(message)
    return path


@pytest.fixture(scope="session")
def mocap() -> Path:
    return require_data()


@pytest.fixture(scope="session")
def imported(mocap, tmp_path_factory):
    """The whole shared data folder imported once into a temporary cache: (cache, report)."""
    from hsn_sim.data.importer import import_motions

    cache = tmp_path_factory.mktemp("cache")
    report = import_motions(mocap, cache, name="mocap")
    return cache, report


@pytest.fixture(scope="session")
def dataset(imported):
    from hsn_sim.data.dataset import Dataset

    return Dataset.load(imported[0])
