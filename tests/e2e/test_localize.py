"""``slam2d localize`` on the Intel split: map the first half (scans :6815), localize the WHOLE
second half (6815:) globally, without an initial pose, in that map. The map is a graph run
folder, so after the global start the robot is tracked by the saved graph's own tracking in a
new session (``localization.tracking: graph``, the old nodes frozen).

Measured (seed 0, this machine, docs/lifelong.md ## Localization): converged at scan 51 (0.039 m
from the whole-log graph run there), relations error from there 0.0227 m over the 6,765 scans
after it, no relocalization, ~135 scans/s. The bounds below are the acceptance (converged
within 100 scans, relations <= 0.04 m; here with a margin, 0.03 m). The map folder is only
read.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from slam2d.cli import app

# the module's fixture is a whole-log run: keep its tests on one worker (pytest --dist loadgroup)
pytestmark = pytest.mark.xdist_group("localize")

runner = CliRunner()


@pytest.fixture(scope="module")
def first_half(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("intel_first_half")
    res = runner.invoke(app, ["run", str(data_dir / "intel.bag"), "--scans", ":6815", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_intel_whole_second_half_converges_globally(first_half: Path, data_dir: Path, tmp_path: Path) -> None:
    before = _digest(first_half)
    args = ["localize", str(data_dir / "intel.bag"), "--map", str(first_half), "--scans", "6815:"]
    res = runner.invoke(
        app, [*args, "--out", str(tmp_path), "--relations", str(data_dir / "intel.relations")]
    )
    assert res.exit_code == 0, res.output
    rep = json.loads((tmp_path / "report.json").read_text())
    loc = rep["localization"]
    assert rep["processed_scans"] == 6816  # scans 6815.. of 13631
    assert loc["converged_at_scan"] is not None and loc["converged_at_scan"] <= 100
    assert rep["metrics"]["relations"]["trans_mean_m"] <= 0.03
    assert loc["tracking"] == "graph" and loc["frozen_nodes"] > 0
    assert loc["sessions_started_at_scans"][0] == loc["converged_at_scan"]
    assert loc["matched_fraction"] >= 0.95
    assert loc["scans_per_s"] >= 50
    assert _digest(first_half) == before  # the map is never written
