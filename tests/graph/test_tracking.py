"""Scan tracking's second start: a large correction of the prediction is checked against ICP from
the prediction corrected as the last scan was, and the start whose result fits more of the scan
wins."""

from __future__ import annotations

import numpy as np

from slam2d import geometry
from slam2d.config import build_config
from slam2d.geometry import estimate_normals
from slam2d.graph.loop_closure import Verdict
from slam2d.graph.slam import GraphSlam, _Target
from slam2d.matching.icp import IcpResult, icp_point_to_line
from slam2d.matching.nearest import PointGrid

from .shapes import room


def _setup() -> tuple[GraphSlam, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    est = GraphSlam(build_config(None, ["estimator=graph"]))
    target = room(rng, 0.003)
    est._target = _Target(target, estimate_normals(target, 8), PointGrid(target))
    true = np.array([0.3, -0.2, np.deg2rad(4.0)])
    src = geometry.transform_points(geometry.inverse(true), room(rng, 0.003)[::3])
    return est, src, true


def _runner(est: GraphSlam, src: np.ndarray, calls: list[np.ndarray]):  # type: ignore[no-untyped-def]
    t = est._target
    assert t is not None

    def run(start: np.ndarray, distance: float) -> IcpResult:
        calls.append(start)
        return icp_point_to_line(src, t.points, t.normals, t.grid, start, distance)

    return run


def _fake(pose: np.ndarray) -> IcpResult:
    return IcpResult(pose, np.eye(3) * 1e-4, 0.9, 0.01, 5, True, np.zeros(0, dtype=np.int64))


def test_a_wrong_large_correction_loses_to_the_second_start() -> None:
    est, src, true = _setup()
    bias = np.array([0.25, 0.0, np.deg2rad(2.0)])  # the odometry fell short, as for the last scan
    predicted = geometry.compose(true, geometry.inverse(bias))
    est._last_corr = bias
    wrong = geometry.compose(predicted, np.array([-0.1, -0.2, np.deg2rad(6.0)]))  # a wrong minimum
    calls: list[np.ndarray] = []
    out = est._second_start(src, _fake(wrong), predicted, _runner(est, src, calls), lambda r: Verdict(True))
    assert len(calls) == 1
    np.testing.assert_allclose(calls[0], geometry.compose(predicted, bias), atol=1e-12)
    assert np.hypot(*(out.pose[:2] - true[:2])) < 0.01
    assert abs(out.pose[2] - true[2]) < np.deg2rad(0.3)
    assert est.n_track_rechecks == 1 and est.n_track_second == 1


def test_a_right_large_correction_is_kept() -> None:
    est, src, true = _setup()
    predicted = geometry.compose(true, geometry.inverse(np.array([0.2, 0.1, 0.0])))
    est._last_corr = np.array([-0.3, 0.0, np.deg2rad(-3.0)])  # the last scan erred the other way
    right = icp_point_to_line(
        src,
        est._target.points,
        est._target.normals,
        est._target.grid,
        true,
        0.3,  # type: ignore[union-attr]
    )
    calls: list[np.ndarray] = []
    out = est._second_start(src, right, predicted, _runner(est, src, calls), lambda r: Verdict(True))
    assert len(calls) == 1 and out is right


def test_a_small_correction_is_not_checked_again() -> None:
    est, src, true = _setup()
    predicted = geometry.compose(true, np.array([0.03, 0.0, 0.01]))
    est._last_corr = np.array([0.3, 0.0, 0.0])
    calls: list[np.ndarray] = []
    res = _fake(true)
    out = est._second_start(src, res, predicted, _runner(est, src, calls), lambda r: Verdict(True))
    assert out is res and not calls


def _turned(gap_s: float, previous_deg: float) -> tuple[GraphSlam, np.ndarray, np.ndarray, np.ndarray]:
    """A scan 60 deg from its prediction, ``gap_s`` after the last tracked scan, whose pose had
    heading ``previous_deg`` (deg)."""
    est, src, true = _setup()
    est._active_world = np.array([0.3, -0.2, np.deg2rad(previous_deg)])
    est._rel = np.zeros(3)
    est._track_dt = gap_s
    predicted = np.array([0.32, -0.18, true[2] + np.deg2rad(60.0)])
    return est, src, true, predicted


PRED_COV = np.diag([0.02**2, 0.02**2, np.deg2rad(1.0) ** 2])


def test_a_missed_turn_is_found_by_the_turn_search() -> None:
    """The odometry missed a 60 deg turn over the second since the last tracked scan: the search
    over every heading the robot can have reached finds it."""
    est, src, true, predicted = _turned(1.0, 4.0 + 60.0)
    out = est._track(src, predicted, PRED_COV)
    assert est._track_ok and est.n_track_turns == 1
    assert np.hypot(*(out[:2] - true[:2])) < 0.01 and abs(out[2] - true[2]) < np.deg2rad(0.3)


def test_the_turn_search_looks_no_further_than_the_robot_can_turn() -> None:
    """10 ms after the last tracked scan (whose heading the prediction keeps) the robot cannot be
    60 deg round (at most 3.6 deg at graph.max_turn_rate_deg 360 deg/s), however well the scan
    fits there: the prediction is kept, as the tracking failed."""
    est, src, _, predicted = _turned(0.01, 4.0 + 60.0)
    assert np.isclose(est._turn_limit(), np.deg2rad(3.6))
    out = est._track(src, predicted, PRED_COV)
    assert not est._track_ok and est.n_track_turns == 0
    np.testing.assert_array_equal(out, predicted)
    # stamps that do not advance tell nothing: every heading, as with the rate check off
    est._track_dt = 0.0
    assert est._turn_limit() == np.pi
    est, src, true, predicted = _turned(0.01, 4.0 + 60.0)
    est.gc = est.gc.model_copy(update={"max_turn_rate_deg": 0.0})
    out = est._track(src, predicted, PRED_COV)
    assert est._track_ok and abs(out[2] - true[2]) < np.deg2rad(0.3)


def test_an_odometry_glitch_is_searched_around_the_previous_heading() -> None:
    """The odometry made up a 60 deg turn 50 ms after the last tracked scan, whose heading was
    the truth's: the turn search looks around that heading (+-18 deg) and finds the scan there."""
    est, src, true, predicted = _turned(0.05, 4.0)
    out = est._track(src, predicted, PRED_COV)
    assert est._track_ok and est.n_track_turns == 1
    assert np.hypot(*(out[:2] - true[:2])) < 0.01 and abs(out[2] - true[2]) < np.deg2rad(0.3)
