"""Resume: a real ``slam2d run`` killed with SIGKILL after a checkpoint, continued with
``--resume``, ends where the uninterrupted run ends."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.io.state import read_state_meta
from slam2d.io.trajectory import read_tum
from tests.cli_helpers import one_line_error

# the module's fixtures are whole-log runs: keep its tests on one worker (pytest --dist loadgroup)
pytestmark = pytest.mark.xdist_group("resume")

STEPS = 1600


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("resume") / "sim"
    res = CliRunner().invoke(app, ["simulate", "--out", str(d), "--set", f"sim.steps={STEPS}"])
    assert res.exit_code == 0, res.output
    return d / "log.clf"


def _killed_after_checkpoint(log: Path, out: Path, estimator: str) -> int:
    """Start ``slam2d run``, SIGKILL it once its state file holds some progress; the scans done."""
    cmd = [sys.executable, "-m", "slam2d", "run", str(log), "--out", str(out), "--estimator", estimator]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    try:
        while True:
            assert proc.poll() is None, f"the run ended before it was killed: {proc.communicate()[1]}"
            assert time.monotonic() - t0 < 300, "no checkpoint within 300 s"
            if (out / "state.npz").exists():
                done = int(read_state_meta(out / "state.npz")["frames_consumed"])
                if done > 0:
                    break
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    return done


def _uninterrupted(log: Path, out: Path, estimator: str) -> None:
    res = CliRunner().invoke(app, ["run", str(log), "--out", str(out), "--estimator", estimator])
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("estimator", ["graph", "pf"])
def test_a_killed_run_resumes_to_the_same_trajectory(sim_log: Path, tmp_path: Path, estimator: str) -> None:
    _uninterrupted(sim_log, tmp_path / "whole", estimator)
    done = _killed_after_checkpoint(sim_log, tmp_path / "cut", estimator)
    assert 0 < done < STEPS
    res = CliRunner().invoke(app, ["run", str(sim_log), "--out", str(tmp_path / "cut"), "--resume"])
    assert res.exit_code == 0, res.output
    report = json.loads((tmp_path / "cut" / "report.json").read_text())
    assert report["status"] == "complete" and report["resumed_at_scan"] == done
    whole = read_tum(tmp_path / "whole" / "trajectory.tum")
    cut = read_tum(tmp_path / "cut" / "trajectory.tum")
    np.testing.assert_array_equal(whole.stamps, cut.stamps)
    # the graph is deterministic: within 1 mm; a filter's random generator is saved too, so it
    # holds there as well (the issue asks only 5 % of its error for filters)
    assert np.abs(whole.poses[:, :2] - cut.poses[:, :2]).max() <= 1e-3
    meta = read_state_meta(tmp_path / "cut" / "state.npz")
    assert meta["status"] == "complete" and meta["frames_consumed"] == len(cut)


def test_resume_refuses_another_log_and_other_settings(sim_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", str(sim_log), "--out", str(out), "--max-scans", "50"])
    assert res.exit_code == 0, res.output
    other = tmp_path / "other"
    sim = ["simulate", "--out", str(other), "--set", "sim.steps=80", "--set", "sim.seed=5"]
    assert CliRunner().invoke(app, sim).exit_code == 0
    line = one_line_error(
        CliRunner().invoke(app, ["run", str(other / "log.clf"), "--out", str(out), "--resume"])
    )
    assert "state.npz" in line and "not this run's log" in line
    line = one_line_error(
        CliRunner().invoke(app, ["run", str(sim_log), "--out", str(out), "--resume", "--set", "seed=3"])
    )
    assert "--resume" in line
    line = one_line_error(
        CliRunner().invoke(app, ["run", str(sim_log), "--out", str(out), "--resume", "--max-scans", "60"])
    )
    assert "--max-scans" in line and "50" in line
    line = one_line_error(
        CliRunner().invoke(app, ["run", str(sim_log), "--out", str(tmp_path / "none"), "--resume"])
    )
    assert "state.npz" in line and "no saved state" in line


def test_a_corrupt_state_is_one_line_for_resume_and_continue(sim_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", str(sim_log), "--out", str(out), "--max-scans", "40"])
    assert res.exit_code == 0, res.output
    state = out / "state.npz"
    data = state.read_bytes()
    state.write_bytes(data[: len(data) // 2])
    line = one_line_error(CliRunner().invoke(app, ["run", str(sim_log), "--out", str(out), "--resume"]))
    assert str(state) in line and "truncated or corrupt" in line
    more = ["run", str(sim_log), "--scans", "40:", "--continue", str(out), "--out", str(tmp_path / "c")]
    line = one_line_error(CliRunner().invoke(app, more))
    assert str(state) in line and "truncated or corrupt" in line
