"""RBPF on the simulated office world with noisy odometry, through the CARMEN writer and reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slam2d.analysis.metrics import ate
from slam2d.config import build_config
from slam2d.io.carmen import read_carmen
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.sim.simulate import simulate, write_simulation


def test_rbpf_office_world(tmp_path: Path) -> None:
    cfg = build_config(None, ["estimator=rbpf", "sim.odom_alpha1=0.1", "sim.odom_alpha3=0.1"])
    sim = simulate(cfg.sim)
    log = read_carmen(write_simulation(sim, tmp_path)["log"])
    est = make_estimator(cfg)
    res = run_estimator(est, log.frames).result
    assert len(res.trajectory) == len(log.frames)
    assert 0 < res.stats["processed"] < len(log.frames)  # selective updates
    err = ate(res.trajectory, sim.truth, align=False)["trans_rmse_m"]
    odo = ate(log.odometry_trajectory(), sim.truth, align=False)["trans_rmse_m"]
    # Issue 3's bar: ATE <= 0.2 x odometry ATE.
    assert err <= 0.2 * odo, (err, odo)
    assert err < 0.15


def test_rbpf_same_seed_same_trajectory() -> None:
    cfg = build_config(None, ["estimator=rbpf", "sim.steps=400", "seed=3", "rbpf.n_particles=8"])
    sim = simulate(cfg.sim)
    a = run_estimator(make_estimator(cfg), sim.frames).result.trajectory.poses
    b = run_estimator(make_estimator(cfg), sim.frames).result.trajectory.poses
    np.testing.assert_array_equal(a, b)


def test_rbpf_gmapping_motion_model_tracks() -> None:
    cfg = build_config(None, ["estimator=rbpf", "sim.steps=800", "motion.model=gmapping"])
    sim = simulate(cfg.sim)
    res = run_estimator(make_estimator(cfg), sim.frames).result
    odo = np.array([f.odom for f in sim.frames])
    err = ate(res.trajectory, sim.truth, align=False)["trans_rmse_m"]
    odo_err = ate(type(sim.truth)(sim.truth.stamps, odo), sim.truth, align=False)["trans_rmse_m"]
    assert err <= 0.3 * odo_err
