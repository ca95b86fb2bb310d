"""``slam2d localize`` on the Intel split: map the first half (scans :6815), localize the next
1,000 scans (6815:7815) globally, without an initial pose.

Measured (seed 0, this machine): converged at scan 43, relations error from there 0.058 m
(the graph run of the whole log: 0.013 m on the same span), > 500 scans/s. The asserted bounds
hold those figures with margin. Longer stretches of the second half still lose track where the
robot enters places the first half did not map (docs/lifelong.md, ## Localization)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from slam2d.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def first_half(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("intel_first_half")
    res = runner.invoke(app, ["run", str(data_dir / "intel.bag"), "--scans", ":6815", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_intel_second_half_converges_globally(first_half: Path, data_dir: Path, tmp_path: Path) -> None:
    args = ["localize", str(data_dir / "intel.bag"), "--map", str(first_half), "--scans", "6815:7815"]
    res = runner.invoke(
        app, [*args, "--out", str(tmp_path), "--relations", str(data_dir / "intel.relations")]
    )
    assert res.exit_code == 0, res.output
    rep = json.loads((tmp_path / "report.json").read_text())
    loc = rep["localization"]
    assert loc["converged_at_scan"] is not None and loc["converged_at_scan"] <= 100
    assert rep["metrics"]["relations"]["trans_mean_m"] <= 0.08
    assert loc["particles_final"] < loc["particles_start"]
    assert loc["scans_per_s"] >= 200
