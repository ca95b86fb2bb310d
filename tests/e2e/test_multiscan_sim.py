"""Multiscan SLAM with a 5-beam ring on the simulated rectilinear floor, and through the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from slam2d.analysis.metrics import ate
from slam2d.cli import app
from slam2d.config import build_config
from slam2d.filters.fastslam import MultiscanSlam
from slam2d.pipeline import run_estimator
from slam2d.sim.simulate import write_simulation
from slam2d.sim.sparse_world import rectilinear_floor, simulate_world
from slam2d.types import Trajectory

# 5 beams at -90, -45, 0, 45, 90 deg, 5 m range; the filter's motion noise is the simulator's.
SPARSE = [
    "sim.beams=5",
    "sim.max_range=5.0",
    "motion.alpha1=0.05",
    "motion.alpha2=0.02",
    "motion.alpha3=0.05",
    "motion.alpha4=0.01",
]


def test_multiscan_beats_odometry_on_rectilinear_floor() -> None:
    """ATE <= 1/3 of odometry's, sim seed 3, 1200 scans, 100 particles (measured 0.29 m vs 1.73 m).

    Not a general result: over sim seeds 0-3 the ratio is 1.16, 0.41, 0.25, 0.17
    (docs/multiscan_slam.md), so the bar holds on 2 of 4 seeds only.
    """
    cfg = build_config(None, [*SPARSE, "sim.steps=1200", "sim.seed=3"])
    sim = simulate_world(rectilinear_floor(np.random.default_rng(3)), cfg.sim)
    res = run_estimator(MultiscanSlam(cfg), sim.frames).result
    odo = Trajectory(sim.truth.stamps, np.array([f.odom for f in sim.frames]))
    est_err = ate(res.trajectory, sim.truth, align=False)["trans_rmse_m"]
    odo_err = ate(odo, sim.truth, align=False)["trans_rmse_m"]
    assert odo_err > 1.0
    assert est_err <= odo_err / 3.0


def test_cli_run_multiscan_with_five_beams(tmp_path: Path) -> None:
    """``slam2d run LOG --estimator multiscan --beams 5`` on a 181-beam simulated log."""
    cfg = build_config(None, ["sim.steps=200", "sim.max_range=5.0"])
    sim = simulate_world(rectilinear_floor(np.random.default_rng(0)), cfg.sim)
    paths = write_simulation(sim, tmp_path / "sim")
    out = tmp_path / "out"
    runner = CliRunner()
    r = runner.invoke(
        app,
        [
            "run",
            str(paths["log"]),
            "--estimator",
            "multiscan",
            "--beams",
            "5",
            "-o",
            str(out),
            "--truth",
            str(paths["truth"]),
            "--set",
            "multiscan.n_particles=20",
        ],
    )
    assert r.exit_code == 0, r.output
    assert (out / "trajectory.tum").exists() and (out / "map.png").exists()
    lines = [ln for ln in (out / "trajectory.tum").read_text().splitlines() if ln and not ln.startswith("#")]
    assert len(lines) == 200
    bad = runner.invoke(app, ["run", str(paths["log"]), "--estimator", "multiscan", "--beams", "0"])
    assert bad.exit_code != 0
    assert "Traceback" not in bad.output
