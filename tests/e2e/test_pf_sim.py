"""PF SLAM on the simulated office world, through real files (simulator -> CARMEN -> reader)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slam2d.analysis.metrics import ate, map_error
from slam2d.config import build_config
from slam2d.filters.pf_slam import ParticleFilterSlam
from slam2d.io.carmen import read_carmen
from slam2d.maps.grid import to_three_state
from slam2d.pipeline import run_estimator
from slam2d.sim.simulate import simulate, write_simulation


def test_pf_beats_odometry_on_office_world(tmp_path: Path) -> None:
    cfg = build_config()
    sim = simulate(cfg.sim)
    paths = write_simulation(sim, tmp_path)
    log = read_carmen(paths["log"])
    outcome = run_estimator(ParticleFilterSlam(cfg), log.frames)
    res = outcome.result
    assert len(res.trajectory) == len(log.frames) == cfg.sim.steps
    est = ate(res.trajectory, sim.truth, align=False)["trans_rmse_m"]
    odo = ate(log.odometry_trajectory(), sim.truth, align=False)["trans_rmse_m"]
    # The bar: PF ATE <= 0.4 x odometry ATE. Measured: 0.056 m vs 4.2 m.
    assert est <= 0.4 * odo
    assert est < 0.15
    state = to_three_state(res.grid.probability_with_unknown())
    merr = map_error(state, res.grid.spec, sim.world.occupied, sim.world.spec, tolerance_cells=1)
    assert merr.n_known > 50_000
    assert merr.error_fraction <= 0.05


def test_same_seed_same_trajectory() -> None:
    cfg = build_config(None, ["sim.steps=300", "seed=7"])
    sim = simulate(cfg.sim)
    a = run_estimator(ParticleFilterSlam(cfg), sim.frames).result.trajectory.poses
    b = run_estimator(ParticleFilterSlam(cfg), sim.frames).result.trajectory.poses
    np.testing.assert_array_equal(a, b)
    other = build_config(None, ["sim.steps=300", "seed=8"])
    c = run_estimator(ParticleFilterSlam(other), sim.frames).result.trajectory.poses
    assert not np.array_equal(a, c)


def test_resamplers_and_ratio_all_work() -> None:
    """Every resampler and a prediction/update ratio > 1 still track the simulated robot."""
    for extra in (["pf.resampler=systematic"], ["pf.resampler=multinomial"], ["pf.predict_update_ratio=2"]):
        cfg = build_config(None, ["sim.steps=600", *extra])
        sim = simulate(cfg.sim)
        res = run_estimator(ParticleFilterSlam(cfg), sim.frames).result
        odo_err = ate(
            type(sim.truth)(sim.truth.stamps, np.array([f.odom for f in sim.frames])), sim.truth, align=False
        )["trans_rmse_m"]
        err = ate(res.trajectory, sim.truth, align=False)["trans_rmse_m"]
        assert err <= 0.4 * odo_err, extra
