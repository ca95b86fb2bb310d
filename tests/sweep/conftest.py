"""Shared pieces of the sweep tests: a small simulated office and sweep files over short slices."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from slam2d.cli import app

runner = CliRunner()

MIT_SCANS = 90
"""The first 90 scans of MIT CSAIL hold 19 of its relations (graph SLAM: about a second)."""

OFFICE_STEPS = 60


@pytest.fixture(scope="session")
def office(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``slam2d simulate`` of the office, 60 steps: log.clf and truth.tum."""
    d = tmp_path_factory.mktemp("office")
    res = runner.invoke(app, ["simulate", "--out", str(d), "--set", f"sim.steps={OFFICE_STEPS}"])
    assert res.exit_code == 0, res.output
    return d


def sweep_yaml(data_dir: Path, office: Path, grid: str, seeds: str = "[0, 1]", extra: str = "") -> str:
    """A sweep of MIT CSAIL's first scans (relations) and the simulated office (truth)."""
    return f"""\
logs:
  - path: {data_dir / "mit-csail.clf"}
    relations: {data_dir / "mit-csail.relations"}
    max_scans: {MIT_SCANS}
  - path: {office / "log.clf"}
    truth: {office / "truth.tum"}
    name: office
estimators: [graph]
grid:
{grid}
seeds: {seeds}
{extra}"""


def office_yaml(office: Path, grid: str, seeds: str = "[0, 1]") -> str:
    """A sweep of the simulated office alone (truth): the cheapest real tasks."""
    return f"""\
logs:
  - path: {office / "log.clf"}
    truth: {office / "truth.tum"}
    name: office
grid:
{grid}
seeds: {seeds}
"""
