"""Multiscan SLAM with the 5-beam IR ring (five Sharp GP2D12, 0.8 m) on the simulated office world.

The issue's bars with the catalogue's ``ir_ring5``: the robot follows walls at 0.4 m
(``sim.trajectory=wall_follow``; the explorer keeps ~1 m from walls, out of the IR's reach),
2400 scans (the simulator's default length, ~90 m), the simulator's default odometry noise, which
the filter's motion model is set to. One set of runs (sim seeds 0-7 x filter seeds 0 and 100, ~3 s
each) is shared by the tests. Figures over 8 sim x 4 filter seeds and on held-out sim seeds 8-15:
docs/sparse_sensing.md.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numpy.typing import NDArray

from slam2d.analysis.metrics import ate_against_odometry, trajectory_nees
from slam2d.config import build_config
from slam2d.filters.fastslam import MultiscanSlam
from slam2d.pipeline import run_estimator
from slam2d.sim.simulate import SimResult, simulate

IR = [
    "sim.sensor=ir_ring5",
    "sim.trajectory=wall_follow",
    "sim.steps=2400",
    "motion.alpha1=0.05",
    "motion.alpha2=0.02",
    "motion.alpha3=0.05",
    "motion.alpha4=0.01",
]
SEEDS = tuple(range(8))
FILTER_SEEDS = (0, 100)
RECT = "multiscan.rectilinear=true"


@cache
def _sim(seed: int) -> SimResult:
    return simulate(build_config(None, [*IR, f"sim.seed={seed}"]).sim)


@cache
def _run(seed: int, overrides: tuple[str, ...]) -> tuple[float, float, float, float, float]:
    """(ATE m, odometry ATE m, mean pose NEES, aligned ATE m, aligned odometry ATE m) of one run."""
    sim = _sim(seed)
    est = MultiscanSlam(build_config(None, [*IR, *overrides]))
    res = run_estimator(est, sim.frames).result
    f = ate_against_odometry(res.trajectory, sim.truth, sim.odometry)
    nz = float(trajectory_nees(sim.truth, *est.beliefs()).mean())
    return f["ate"], f["ate_odo"], nz, f["ate_al"], f["ate_odo_al"]


def _runs(overrides: tuple[str, ...]) -> NDArray:
    """``(runs, 5)`` figures of every sim seed x filter seed."""
    return np.array([_run(s, (*overrides, f"multiscan.seed={f}")) for s in SEEDS for f in FILTER_SEEDS])


def test_ir_ring_multiscan_beats_odometry_threefold() -> None:
    """Rectilinear multiscan SLAM (100 particles, roughening) with the IR ring: mean ATE
    (SE(2)-aligned, the standard ATE) <= 1/3 of odometry's over 8 sim x 2 filter seeds. Measured
    0.349 vs 1.497 m (0.23); over 4 filter seeds 0.23, held-out sim seeds 8-15 0.25. The
    unaligned ATE also charges the map's heading, which is unobservable while the robot drives
    blind to its first wall: measured 0.41 of odometry's, asserted below it."""
    r = _runs((RECT,))
    assert r[:, 4].mean() > 0.5
    assert r[:, 3].mean() <= r[:, 4].mean() / 3.0
    assert r[:, 0].mean() < r[:, 1].mean()


def test_ir_ring_twenty_rectilinear_particles_match_a_hundred_unconstrained() -> None:
    """With rectilinearity 20 particles reach a mean aligned ATE no worse than 100 particles
    without (measured 0.672 vs 0.897 m; over 4 filter seeds 0.735 vs 0.954 m, held-out sim seeds
    8-15 0.464 vs 0.838 m), and unaligned too (3.42 vs 5.11 m)."""
    rect20 = _runs((RECT, "multiscan.n_particles=20"))
    free100 = _runs(())
    assert rect20[:, 3].mean() <= free100[:, 3].mean()
    assert rect20[:, 0].mean() <= free100[:, 0].mean()


def test_ir_ring_roughening_is_more_consistent_than_plain() -> None:
    """Roughening brings the mean pose NEES closer to its chi-square expectation (3) than the
    plain filter on the same runs (measured 2.0e3 vs 1.7e9)."""
    rough = _runs((RECT,))[:, 2].mean()
    plain = _runs((RECT, "multiscan.proposal=plain"))[:, 2].mean()
    assert abs(rough - 3.0) < abs(plain - 3.0)
    assert rough < 1e-2 * plain
