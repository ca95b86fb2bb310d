"""Multiscan SLAM with a 5-beam ring on the simulated rectilinear floor, and through the CLI.

The floor is :func:`slam2d.sim.sparse_world.rectilinear_floor` (16 m x 10 m, corridor and six
rooms, long walls only); 5 beams at -90, -45, 0, 45, 90 deg with 5 m range; the simulator's default
odometry noise, which the filter's motion model is set to. One set of runs (sim seeds 0-2, 1200
scans) is shared by the tests.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from slam2d.analysis.metrics import ate, trajectory_nees
from slam2d.cli import app
from slam2d.config import build_config
from slam2d.filters.fastslam import MultiscanSlam
from slam2d.pipeline import run_estimator
from slam2d.sim.simulate import SimResult, simulate, write_simulation
from slam2d.sim.sparse_world import rectilinear_floor
from slam2d.types import Trajectory

SPARSE = [
    "sim.beams=5",
    "sim.max_range=5.0",
    "motion.alpha1=0.05",
    "motion.alpha2=0.02",
    "motion.alpha3=0.05",
    "motion.alpha4=0.01",
]
SEEDS = (0, 1, 2)


@cache
def _sim(seed: int) -> SimResult:
    cfg = build_config(None, [*SPARSE, "sim.steps=1200", f"sim.seed={seed}"])
    return simulate(cfg.sim, world=rectilinear_floor(np.random.default_rng(seed)))


@cache
def _run(seed: int, overrides: tuple[str, ...]) -> tuple[float, float, float, float, float]:
    """(ATE m, odometry ATE m, mean pose NEES, aligned ATE m, aligned odometry ATE m) of one run."""
    sim = _sim(seed)
    est = MultiscanSlam(build_config(None, [*SPARSE, *overrides]))
    res = run_estimator(est, sim.frames).result
    odo = Trajectory(sim.truth.stamps, np.array([f.odom for f in sim.frames]))
    nz = trajectory_nees(sim.truth, *est.beliefs())
    return (
        ate(res.trajectory, sim.truth, align=False)["trans_rmse_m"],
        ate(odo, sim.truth, align=False)["trans_rmse_m"],
        float(nz.mean()),
        ate(res.trajectory, sim.truth, align=True)["trans_rmse_m"],
        ate(odo, sim.truth, align=True)["trans_rmse_m"],
    )


def test_multiscan_beats_odometry_threefold() -> None:
    """Mean ATE over sim seeds 0-2 <= 1/3 of odometry's, unaligned and SE(2)-aligned (default
    filter: 100 particles, fixed-lag roughening). Measured unaligned 0.31 m vs 2.09 m, aligned
    0.13 m vs 0.95 m. (Over sim seeds 0-7 and two filter seeds the unaligned ratio is 0.40, the
    aligned one 0.24: docs/multiscan_slam.md.)"""
    runs = [_run(s, ()) for s in SEEDS]
    est, odo = np.mean([r[0] for r in runs]), np.mean([r[1] for r in runs])
    est_al, odo_al = np.mean([r[3] for r in runs]), np.mean([r[4] for r in runs])
    assert odo > 1.0
    assert est <= odo / 3.0
    assert est_al <= odo_al / 3.0
    assert all(r[0] < r[1] for r in runs)


def test_roughening_is_more_consistent_than_plain() -> None:
    """Fixed-lag roughening brings the mean pose NEES (chi-square, 3 dof: expectation 3) far
    closer to 3 than the plain filter on the same runs (measured ~170 vs ~7e10)."""
    rough = np.mean([_run(s, ())[2] for s in SEEDS])
    plain = np.mean([_run(s, ("multiscan.proposal=plain",))[2] for s in SEEDS])
    assert abs(rough - 3.0) < abs(plain - 3.0)
    assert rough < 0.01 * plain


def test_rectilinearity_helps_few_particles() -> None:
    """With 20 particles, rectilinearity constraints lower the mean ATE over the seeds."""
    few = ("multiscan.n_particles=20",)
    free = np.mean([_run(s, few)[0] for s in SEEDS])
    rect = np.mean([_run(s, (*few, "multiscan.rectilinear=true"))[0] for s in SEEDS])
    assert rect < 0.8 * free


def test_cli_run_multiscan_with_five_beams(tmp_path: Path) -> None:
    """``slam2d run LOG --estimator multiscan --beams 5`` on a 181-beam simulated log."""
    cfg = build_config(None, ["sim.steps=200", "sim.max_range=5.0"])
    sim = simulate(cfg.sim, world=rectilinear_floor(np.random.default_rng(0)))
    paths = write_simulation(sim, tmp_path / "sim")
    out = tmp_path / "out"
    runner = CliRunner()
    args = ["run", str(paths["log"]), "--estimator", "multiscan", "--beams", "5", "-o", str(out)]
    r = runner.invoke(app, [*args, "--truth", str(paths["truth"]), "--set", "multiscan.n_particles=20"])
    assert r.exit_code == 0, r.output
    assert (out / "trajectory.tum").exists() and (out / "map.png").exists()
    lines = [ln for ln in (out / "trajectory.tum").read_text().splitlines() if ln and not ln.startswith("#")]
    assert len(lines) == 200
    bad = runner.invoke(app, ["run", str(paths["log"]), "--estimator", "multiscan", "--beams", "0"])
    assert bad.exit_code != 0
    assert "Traceback" not in bad.output
