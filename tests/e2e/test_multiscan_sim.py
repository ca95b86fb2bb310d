"""Multiscan SLAM with a 5-beam laser ring on the simulator's office world, and through the CLI.

The world is :func:`slam2d.sim.worlds.office_world` (30 m x 20 m, corridor, ten rooms, door
jambs, pillars, furniture); the sensor is the catalogue's ``laser_ring5`` (5 beams at -90, -45,
0, 45, 90 deg, 5 m range: the seed's laser scans cut to 5 readings) on the simulator's exploring
trajectory; the simulator's default odometry noise, which the filter's motion model is set to.
The IR ring's bars are in test_multiscan_ir.py. One set of runs (sim seeds 0-3, filter seed 0,
1200 scans, ~1.5 s each) is shared by the tests. Figures over 8 sim x 4 filter seeds: docs/sparse_sensing.md.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from typer.testing import CliRunner

from slam2d.analysis.metrics import ate_against_odometry, trajectory_nees
from slam2d.cli import app
from slam2d.config import build_config
from slam2d.filters.fastslam import MultiscanSlam
from slam2d.pipeline import run_estimator
from slam2d.sim.simulate import SimResult, simulate, write_simulation
from slam2d.sim.sparse_world import rectilinear_floor

SPARSE = [
    "sim.sensor=laser_ring5",
    "motion.alpha1=0.05",
    "motion.alpha2=0.02",
    "motion.alpha3=0.05",
    "motion.alpha4=0.01",
]
SEEDS = (0, 1, 2, 3)
FILTER_SEEDS = (0,)
RECT = "multiscan.rectilinear=true"


@cache
def _sim(seed: int) -> SimResult:
    cfg = build_config(None, [*SPARSE, "sim.steps=1200", f"sim.seed={seed}"])
    return simulate(cfg.sim)


@cache
def _run(seed: int, overrides: tuple[str, ...]) -> tuple[float, float, float, float, float]:
    """(ATE m, odometry ATE m, mean pose NEES, aligned ATE m, aligned odometry ATE m) of one run."""
    sim = _sim(seed)
    est = MultiscanSlam(build_config(None, [*SPARSE, *overrides]))
    res = run_estimator(est, sim.frames).result
    f = ate_against_odometry(res.trajectory, sim.truth, sim.odometry)
    nz = float(trajectory_nees(sim.truth, *est.beliefs()).mean())
    return f["ate"], f["ate_odo"], nz, f["ate_al"], f["ate_odo_al"]


def _runs(overrides: tuple[str, ...]) -> NDArray:
    """``(runs, 5)`` figures of every sim seed x filter seed."""
    return np.array([_run(s, (*overrides, f"multiscan.seed={f}")) for s in SEEDS for f in FILTER_SEEDS])


def test_multiscan_beats_odometry_threefold() -> None:
    """Rectilinear multiscan SLAM (100 particles, roughening, heading anchor) on the office world:
    mean SE(2)-aligned ATE (the standard ATE) <= 1/3 of odometry's over 4 sim seeds (measured
    0.160 vs 0.593 m; over 8 sim x 4 filter seeds 0.31). Unaligned, which also charges the map's
    heading gauge set by the first multiscans: 1.160 vs 2.710 m, asserted below one half (over
    8 x 4 seeds 0.36; docs/sparse_sensing.md)."""
    r = _runs((RECT,))
    assert r[:, 4].mean() > 0.3
    assert r[:, 3].mean() <= r[:, 4].mean() / 3.0
    assert r[:, 0].mean() <= r[:, 1].mean() / 2.0


def test_roughening_is_more_consistent_than_plain() -> None:
    """Fixed-lag roughening brings the mean pose NEES (chi-square, 3 dof: expectation 3) closer to
    3 than the plain filter on the same runs and seeds (measured 4.6e3 vs 1.1e8)."""
    rough = _runs((RECT,))[:, 2].mean()
    plain = _runs((RECT, "multiscan.proposal=plain"))[:, 2].mean()
    assert abs(rough - 3.0) < abs(plain - 3.0)
    assert rough < 1e-3 * plain


def test_twenty_rectilinear_particles_match_a_hundred_unconstrained() -> None:
    """With rectilinearity, 20 particles reach a mean aligned ATE no worse than 100 particles
    without, on the same runs (measured 0.174 vs 0.320 m; over 8 x 4 seeds 0.247 vs 0.278 m).
    Unaligned they do not with this laser ring (1.110 vs 0.969 m; 8 x 4 seeds: 1.101 vs
    0.930 m): the 20 particles hold the map's heading gauge less well. The IR ring meets both."""
    rect20 = _runs((RECT, "multiscan.n_particles=20"))
    free100 = _runs(())
    assert rect20[:, 3].mean() <= free100[:, 3].mean()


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


def test_tempered_weights_bring_the_nees_towards_its_expectation() -> None:
    """``weight_power`` < 1 tempers each multiscan's log-weight increment: the cloud stays wider,
    so its NEES falls towards 3 (on 8 x 4 held-out seeds, 100 unconstrained particles: 3.1e3 at 1,
    141 at 0.5, 4.4 at 0.25), at a cost in ATE (0.342 -> 0.647 m aligned)."""
    plain = _runs(())[:, 2].mean()
    tempered = _runs(("multiscan.weight_power=0.25",))[:, 2].mean()
    assert tempered < plain / 10.0
    assert tempered < 100.0
