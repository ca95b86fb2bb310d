"""Shared fixtures. Tests that need the real logs fail loudly (never skip) when they are missing."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# Each pytest-xdist worker shares the machine's cores with the others: one numba thread each
# (more only contend; slam2d.threads explains), unless the environment says otherwise.
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def find_data_dir() -> Path:
    env = os.environ.get("SLAM2D_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    d = find_data_dir()
    if not (d / "README.md").exists():
        pytest.fail(f"real data not found at {d}: set SLAM2D_DATA to the folder holding intel.bag etc.")
    return d
