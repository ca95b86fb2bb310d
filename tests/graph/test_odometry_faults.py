"""Odometry faults: the monitor's tests on synthetic steps, and graph SLAM on simulated runs with
injected faults (frozen odometry during a turn, a 1 m jump, a 10 % scale error on one wheel)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from slam2d import geometry
from slam2d.analysis.metrics import ate
from slam2d.config import GraphConfig, build_config
from slam2d.graph.odometry_faults import OdometryMonitor, nearer_cv, prefer_cv
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.sim.simulate import SimResult, simulate

DT = 0.1  # s between scans
ICP_COV = np.diag([1e-4, 1e-4, 1e-5])  # a well-constrained scan match (world frame)
ODO_COV = np.diag([1e-4, 1e-4, 1e-4])


def _drive(
    mon: OdometryMonitor,
    truth_steps: list[np.ndarray],
    odo_steps: list[np.ndarray],
    tracked: list[bool] | None = None,
    basin: tuple[float, float] = (0.02, 0.5),
) -> list[bool]:
    """Feed the monitor: the tracking follows ``truth_steps`` (previous robot frame), the odometry
    reports ``odo_steps``. Where the monitor asks for both predictions, the tracking from each
    finds the truth when the prediction is within ``basin`` (m, deg) of it and fails otherwise
    (a scan that corrects its prediction only that much), and :func:`prefer_cv` decides. Returns,
    per scan, whether the constant-velocity result was kept (the odometry not used)."""
    pose = np.zeros(3)
    out = []
    g = mon.g

    def track(predicted: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, bool, float]:
        d = geometry.between(truth, predicted)
        ok = bool(np.hypot(d[0], d[1]) <= basin[0] and abs(d[2]) <= np.deg2rad(basin[1]))
        return (truth, True, 1.0) if ok else (predicted, False, 0.0)

    for k, (t, o) in enumerate(zip(truth_steps, odo_steps, strict=True), start=1):
        new = geometry.compose(pose, t)
        use_cv = False
        if mon.screen(k, 1000.0 + k * DT, DT, o, ODO_COV):
            a = track(geometry.compose(pose, o), new)
            b = track(geometry.compose(pose, mon.cv_step(DT)[0]), new)
            use_cv = prefer_cv(g, a, b, mon.suspected)
            cov = np.diag([0.01, 0.01, 0.01])
            near = nearer_cv(
                b[0], (geometry.compose(pose, o), cov), (geometry.compose(pose, mon.cv_step(DT)[0]), cov)
            )
            mon.resolve(k, 1000.0 + k * DT, use_cv, b[1], near)
        out.append(use_cv)
        ok = True if tracked is None else tracked[k - 1]
        mon.observe(k, 1000.0 + k * DT, DT, o, ODO_COV, pose, new, ICP_COV if ok else None)
        pose = new
    return out


def test_agreeing_odometry_is_no_fault() -> None:
    mon = OdometryMonitor(GraphConfig())
    rng = np.random.default_rng(0)
    steps = [np.array([0.05, 0.0, 0.02]) for _ in range(200)]
    noisy = [s + rng.normal(0.0, [0.005, 0.002, 0.005]) for s in steps]
    assert not any(_drive(mon, steps, noisy))
    assert mon.windows == [] and mon.stats()["odometry_faults"] == 0


def test_jump_opens_a_window_that_closes() -> None:
    g = GraphConfig()
    mon = OdometryMonitor(g)
    steps = [np.array([0.05, 0.0, 0.0]) for _ in range(100)]
    odo = [s.copy() for s in steps]
    odo[39] = odo[39] + np.array([0.0, 1.0, 0.0])  # scan 40: a 1 m jump sideways
    used = _drive(mon, steps, odo)
    assert not any(used[:39]) and used[39]
    assert len(mon.windows) == 1
    w = mon.windows[0]
    assert (w.scan, w.kind) == (40, "jump") and w.size_xy == pytest.approx(1.0, abs=1e-6)
    assert w.end_scan == 40 + g.fault_window and not any(used[40 + g.fault_window :])


def test_frozen_while_moving_but_not_at_standstill() -> None:
    mon = OdometryMonitor(GraphConfig())
    moving = [np.array([0.0, 0.0, 0.08]) for _ in range(30)]  # turning on the spot, 46 deg/s
    odo = moving[:10] + [np.zeros(3)] * 20
    used = _drive(mon, moving, odo)
    assert used[10] and not any(used[:10])
    assert [(w.scan, w.kind) for w in mon.windows] == [(11, "frozen")]
    assert mon.windows[0].detections == 20  # every frozen scan
    # standing still: the odometry never changes while the scan match slides by 8 mm per scan
    # (8 cm/s: "moving"); Intel's first scans, which an earlier version flagged
    rng = np.random.default_rng(1)
    jitter = [
        np.array([0.008, 0.0, 0.0]) + rng.uniform(-1.0, 1.0, 3) * [0.002, 0.002, 0.002] for _ in range(30)
    ]
    still = OdometryMonitor(GraphConfig())
    assert not any(_drive(still, jitter, [np.zeros(3)] * 30))


def test_almost_no_odometry_during_a_turn_is_a_disagreement() -> None:
    """Freiburg 079's case: the robot turns while the odometry reports almost nothing."""
    mon = OdometryMonitor(GraphConfig())
    turn = [np.array([0.02, 0.0, 0.0])] * 20 + [np.array([0.02, 0.0, np.deg2rad(4.0)])] * 10
    odo = [np.array([0.02, 0.0, 0.0])] * 20 + [np.array([0.02, 0.0, np.deg2rad(0.05)])] * 10
    used = _drive(mon, turn, odo)
    assert not any(used[:20])
    assert [w.kind for w in mon.windows] == ["disagreement"]
    assert 21 <= mon.windows[0].scan <= 26  # after at most 6 scans (24 deg) of turning
    # the same turn seen through tracking failures is not compared
    skip = OdometryMonitor(GraphConfig())
    _drive(skip, turn, odo, tracked=[k % 2 == 0 for k in range(30)])
    assert skip.windows == []


def test_which_tracking_is_kept() -> None:
    g = GraphConfig()
    here, there = np.array([1.0, 2.0, 0.3]), np.array([1.05, 2.0, 0.3])  # 5 cm apart
    # the constant velocity's only where its tracking succeeded ...
    assert not prefer_cv(g, (here, True, 0.9), (there, False, 0.0))
    assert prefer_cv(g, (here, False, 0.0), (there, True, 0.9))
    # ... the same pose: the odometry's; apart on a tie: the suspicion stands, unless none was raised
    assert not prefer_cv(g, (here, True, 0.9), (here + np.array([0.005, 0.0, 0.0]), True, 0.95))
    assert prefer_cv(g, (here, True, 0.9), (there, True, 0.9))
    assert not prefer_cv(g, (here, True, 0.9), (there, True, 0.95), suspected=False)
    assert not prefer_cv(g, (here, True, 0.95), (there, True, 0.9))  # the odometry's fits better
    # confirmed only where the constant velocity explains the result better; a vague one (a long
    # gap between stamps) does not explain a result at the odometry's prediction
    tight, vague = np.diag([1e-4, 1e-4, 1e-4]), np.diag([4.0, 4.0, 4.0])
    assert nearer_cv(there, (here, tight), (there, tight))
    assert not nearer_cv(here, (here, tight), (here + np.array([0.5, 0.5, 1.0]), vague))


# --------------------------------------------------------------------------------------------
# graph SLAM on the simulator

OFFICE = ["sim.seed=1", "sim.steps=600"]  # the office world (seed 0 has a fragile loop closure
CORRIDOR = ["sim.world=corridor", "sim.steps=600"]  # after its 171 deg turn: docs/graph_slam.md)
WORLDS = {"office": OFFICE, "corridor": CORRIDOR}
FAULTS = {
    "freeze_turn": ["sim.odom_fault_duration=30"],
    "jump": [],
    "wheel_scale": ["sim.odom_fault_duration=0"],
}


def _sim(world: str, fault: str) -> tuple[list[str], SimResult]:
    sets = ["estimator=graph", *WORLDS[world], f"sim.odom_fault={fault}", *FAULTS.get(fault, [])]
    return sets, simulate(build_config(None, sets).sim)


def _run(sets: list[str], sim: SimResult, check: bool) -> tuple[float, dict[str, Any], np.ndarray]:
    cfg = build_config(None, [*sets, f"graph.odometry_check={str(check).lower()}"])
    res = run_estimator(make_estimator(cfg), sim.frames).result
    return float(ate(res.trajectory, sim.truth, align=False)["trans_rmse_m"]), res.stats, res.trajectory.poses


@pytest.mark.parametrize("world", ["office", "corridor"])
def test_no_fault_no_report_and_the_same_run(world: str) -> None:
    """Without a fault nothing is flagged, and the check changes nothing (bit-identical)."""
    sets, sim = _sim(world, "none")
    err, stats, poses = _run(sets, sim, True)
    assert stats["odometry_check"] and stats["odometry_faults"] == 0 and stats["odometry_fault_windows"] == []
    _, off_stats, off_poses = _run(sets, sim, False)
    assert not off_stats["odometry_check"] and "odometry_faults" not in off_stats
    np.testing.assert_array_equal(poses, off_poses)
    assert err <= 0.1


# (world, fault): the kinds the window may be reported as, and whether the run without the
# handling fails. A frozen turn is tracked from both predictions; where both find the same pose
# (a room: ICP corrects 4.6 deg per scan; most of the corridor's turn) the suspicion is dropped
# and the odometry's result kept, so the window opens where the two first part (corridor) or
# where the 10-scan disagreement test fires (office, after 19 scans): somewhere inside the fault.
CASES = [
    ("office", "freeze_turn", ("frozen", "disagreement"), False),
    ("office", "jump", ("jump",), True),
    ("office", "wheel_scale", None, False),
    ("corridor", "freeze_turn", ("frozen", "disagreement"), True),
    ("corridor", "jump", ("jump",), True),
    ("corridor", "wheel_scale", None, False),
]


@pytest.mark.parametrize(("world", "fault", "kind", "old_fails"), CASES)
def test_fault_handled(world: str, fault: str, kind: tuple[str, ...] | None, old_fails: bool) -> None:
    sets, sim = _sim(world, fault)
    f = sim.fault
    assert f is not None
    err, stats, _ = _run(sets, sim, True)
    assert err <= 0.1, (world, fault, err)
    windows = stats["odometry_fault_windows"]
    if kind is None:
        # a 10 % wheel scale turns the odometry by 0.57 deg per 5 cm driven: the scan tracking
        # corrects it scan by scan, within what real odometry does (it is not flagged: MIT's
        # odometry disagrees as much), and the run is as good as without the fault
        assert all(w["scan"] >= f.start for w in windows)
    else:
        assert stats["odometry_faults"] == 1
        w = windows[0]
        last = f.start + 1 if kind == ("jump",) else f.end
        assert w["kind"] in kind and f.start <= w["scan"] <= last, (w, f)
        assert w["stamp"] == pytest.approx(sim.frames[w["scan"]].stamp)
        assert w["end_scan"] >= f.end - 1
    if old_fails:
        off, off_stats, _ = _run(sets, sim, False)
        assert "odometry_faults" not in off_stats
        # without the handling the run misses the 0.1 m bar by far
        assert off > 0.15 and off > 5.0 * err, (world, fault, err, off)
