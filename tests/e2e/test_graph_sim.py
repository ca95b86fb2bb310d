"""Graph SLAM on simulated worlds with known poses, through the CARMEN writer and reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slam2d.analysis.metrics import ate
from slam2d.config import build_config
from slam2d.io.carmen import read_carmen
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.sim.simulate import simulate, write_simulation


def test_graph_office_world(tmp_path: Path) -> None:
    cfg = build_config(None, ["estimator=graph", "sim.odom_alpha1=0.1", "sim.odom_alpha3=0.1"])
    sim = simulate(cfg.sim)
    log = read_carmen(write_simulation(sim, tmp_path)["log"])
    res = run_estimator(make_estimator(cfg), log.frames).result
    assert len(res.trajectory) == len(log.frames)
    err = ate(res.trajectory, sim.truth, align=False)["trans_rmse_m"]
    odo = ate(log.odometry_trajectory(), sim.truth, align=False)["trans_rmse_m"]
    assert err <= 0.05 * odo, (err, odo)
    assert err < 0.1
    s = res.stats
    assert s["loop_closures"] > 0  # the office loop is closed
    assert s["local_maps"] > 100 and s["local_edges"] > s["local_maps"]


def test_graph_is_deterministic() -> None:
    cfg = build_config(None, ["estimator=graph", "sim.steps=400", "seed=2"])
    sim = simulate(cfg.sim)
    a = run_estimator(make_estimator(cfg), sim.frames).result.trajectory.poses
    b = run_estimator(make_estimator(cfg), sim.frames).result.trajectory.poses
    np.testing.assert_array_equal(a, b)


def test_checkpoints_do_not_change_the_run() -> None:
    """The CLI asks for a snapshot every 30 s of wall time; what it gets must not depend on when
    (a result() that changed the graph made the whole Intel run depend on the machine's speed)."""
    cfg = build_config(None, ["estimator=graph", "sim.steps=300"])
    sim = simulate(cfg.sim)
    est = make_estimator(cfg)
    a = run_estimator(est, sim.frames).result.trajectory.poses
    np.testing.assert_array_equal(est.result().trajectory.poses, a)  # result() is idempotent
    calls: list[int] = []
    b = run_estimator(
        make_estimator(cfg), sim.frames, on_checkpoint=lambda r, n: calls.append(n), checkpoint_s=1e-9
    ).result.trajectory.poses
    assert len(calls) == 300
    np.testing.assert_array_equal(a, b)


def test_polish_pulls_a_misplaced_scan_back_onto_the_map() -> None:
    """The tracking may misplace one scan (a wrong ICP minimum in a turn); only whole maps move in
    the graph, so the final per-scan polish is what puts it back."""
    cfg = build_config(None, ["estimator=graph", "sim.steps=300"])
    sim = simulate(cfg.sim)
    est = make_estimator(cfg)
    run_estimator(est, sim.frames)
    k = 200
    est._scan_rel[k] = est._scan_rel[k] + np.array([0.25, -0.15, np.deg2rad(3.0)])  # type: ignore[attr-defined]
    res = est.result()
    truth = sim.truth.poses
    err = np.hypot(*(res.trajectory.poses[:, :2] - truth[:, :2]).T)
    assert err[k] < 0.03, err[k]
    assert res.stats["scans_polished"] > 0.9 * len(sim.frames)
    cfg_off = build_config(None, ["estimator=graph", "sim.steps=300", "graph.polish=false"])
    est_off = make_estimator(cfg_off)
    run_estimator(est_off, sim.frames)
    est_off._scan_rel[k] = est_off._scan_rel[k] + np.array([0.25, -0.15, np.deg2rad(3.0)])  # type: ignore[attr-defined]
    off = est_off.result().trajectory.poses
    assert np.hypot(*(off[k, :2] - truth[k, :2])) > 0.2  # without the polish it stays off
    # and the polish does not make the rest worse
    err_off = np.hypot(*(off[:, :2] - truth[:, :2]).T)
    assert np.sqrt(np.mean(np.delete(err, k) ** 2)) <= np.sqrt(np.mean(np.delete(err_off, k) ** 2)) + 0.002


def test_loop_window_grows_with_the_propagated_uncertainty() -> None:
    """In a corridor the registrations leave the axis loose: the pose uncertainty propagated
    along the graph since the last closure outgrows the distance rule, and the search window
    follows it (graph.loop_window_sigma); the loops are still closed."""
    sets = ["estimator=graph", "sim.world=corridor", "sim.rate_hz=2", "sim.steps=600"]
    sim = simulate(build_config(None, sets).sim)
    wide = run_estimator(make_estimator(build_config(None, [*sets, "graph.loop_window_sigma=3"])), sim.frames)
    s = wide.result.stats
    assert s["loop_windows_widened"] > 0 and s["loop_closures"] > 0
    assert ate(wide.result.trajectory, sim.truth, align=False)["trans_rmse_m"] < 0.4
    off = run_estimator(make_estimator(build_config(None, [*sets, "graph.loop_window_sigma=0"])), sim.frames)
    assert off.result.stats["loop_windows_widened"] == 0
