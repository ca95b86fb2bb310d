"""Tests of slam2d.analysis.metrics: relations metric, ATE/RPE, map error, NEES."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.analysis.metrics import (
    align_se2,
    ate,
    ate_unaligned,
    map_error,
    nees,
    relations_error,
    rpe,
)
from slam2d.errors import InputError
from slam2d.maps.grid import GridSpec
from slam2d.types import Trajectory


@dataclass
class Rel:
    t1: NDArray[np.float64]
    t2: NDArray[np.float64]
    delta: NDArray[np.float64]


def _random_traj(rng: np.random.Generator, k: int = 50, t0: float = 976052905.167303) -> Trajectory:
    steps = np.column_stack([rng.uniform(0.0, 0.5, k), rng.normal(0, 0.05, k), rng.normal(0, 0.2, k)])
    poses = np.zeros((k, 3))
    for i in range(1, k):
        poses[i] = geometry.compose(poses[i - 1], steps[i])
    stamps = t0 + np.cumsum(rng.uniform(0.05, 0.3, k))
    return Trajectory(stamps, poses)


def _relations_from(traj: Trajectory, i: NDArray[np.int64], j: NDArray[np.int64]) -> Rel:
    return Rel(traj.stamps[i], traj.stamps[j], geometry.between(traj.poses[i], traj.poses[j]))


def test_exact_trajectory_has_zero_error() -> None:
    traj = _random_traj(np.random.default_rng(0))
    i = np.arange(0, 45)
    res = relations_error(traj, _relations_from(traj, i, i + 5))
    assert res.n == 45
    assert res.trans_mean == pytest.approx(0.0, abs=1e-12)
    assert res.rot_mean == pytest.approx(0.0, abs=1e-12)
    assert res.trans2_std == pytest.approx(0.0, abs=1e-20)


def test_yaw_bias_of_one_pose_matches_analytic_error() -> None:
    traj = _random_traj(np.random.default_rng(1))
    k, b = 10, 0.1
    rel = _relations_from(traj, np.array([k - 1, k]), np.array([k, k + 1]))
    poses = traj.poses.copy()
    poses[k, 2] += b
    res = relations_error(Trajectory(traj.stamps, poses), rel)
    # (k-1 -> k): only the end yaw changes, e = (0, 0, b).
    assert res.trans[0] == pytest.approx(0.0, abs=1e-12)
    assert res.rot[0] == pytest.approx(b, abs=1e-12)
    # (k -> k+1): the start frame turns by b, so the end point moves on a circle: 2|d| sin(b/2).
    d = rel.delta[1, :2]
    assert res.trans[1] == pytest.approx(2.0 * np.linalg.norm(d) * np.sin(b / 2), rel=1e-9)
    assert res.rot[1] == pytest.approx(b, abs=1e-12)
    assert res.trans_mean == pytest.approx(res.trans[1] / 2)
    assert res.rot_std == pytest.approx(0.0, abs=1e-12)
    assert res.rot2_mean == pytest.approx(b**2)
    out = res.as_dict()
    assert out["rot_mean_deg"] == pytest.approx(np.degrees(b))
    assert out["rot2_mean_deg2"] == pytest.approx(np.degrees(b) ** 2)
    assert out["n"] == 2


def test_chain_composed_from_relations_is_exact_in_any_gauge() -> None:
    rng = np.random.default_rng(2)
    m = 30
    deltas = np.column_stack([rng.normal(0, 1, m), rng.normal(0, 1, m), rng.uniform(-3, 3, m)])
    poses = np.zeros((m + 1, 3))
    poses[0] = [5.0, -2.0, 2.5]  # arbitrary start: the metric is gauge-free
    for i in range(m):
        poses[i + 1] = geometry.compose(poses[i], deltas[i])
    stamps = 100.0 + np.arange(m + 1) * 0.1
    rel = Rel(stamps[:-1], stamps[1:], deltas)
    res = relations_error(Trajectory(stamps, poses), rel)
    assert res.trans.max() < 1e-9
    assert res.rot.max() < 1e-9


def test_missing_stamp_raises_input_error() -> None:
    traj = _random_traj(np.random.default_rng(3))
    rel = _relations_from(traj, np.array([0, 1]), np.array([1, 2]))
    rel.t2 = rel.t2 + np.array([0.0, 0.01])  # 10 ms off: beyond the 1e-4 s tolerance
    with pytest.raises(InputError, match="no pose at stamp"):
        relations_error(traj, rel)
    res = relations_error(traj, rel, tol=0.5)  # loosened tolerance picks the nearest pose
    assert res.n == 2
    with pytest.raises(InputError):
        relations_error(traj, Rel(np.zeros(0), np.zeros(0), np.zeros((0, 3))))


@pytest.mark.parametrize("seed", range(5))
def test_ate_alignment_recovers_rigid_transform(seed: int) -> None:
    rng = np.random.default_rng(seed)
    truth = _random_traj(rng)
    T = np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-np.pi, np.pi)])
    est = Trajectory(truth.stamps.copy(), geometry.compose(T, truth.poses))
    A = align_se2(est.poses, truth.poses)
    np.testing.assert_allclose(geometry.compose(A, T), np.zeros(3), atol=1e-9)
    res = ate(est, truth)
    assert res["trans_rmse_m"] < 1e-9
    assert res["rot_rmse_rad"] < 1e-9
    raw = ate_unaligned(est, truth)
    expected = np.linalg.norm(est.poses[:, :2] - truth.poses[:, :2], axis=1)
    assert raw["trans_max_m"] == pytest.approx(expected.max())
    assert raw["trans_rmse_m"] == pytest.approx(np.sqrt(np.mean(expected**2)))
    assert raw["rot_rmse_rad"] == pytest.approx(abs(geometry.wrap_angle(T[2])))


def test_ate_noise_is_not_absorbed_and_missing_stamp_errors() -> None:
    rng = np.random.default_rng(7)
    truth = _random_traj(rng, k=200)
    est_poses = truth.poses.copy()
    est_poses[:, 0] += 0.1 * np.where(np.arange(200) % 2 == 0, 1.0, -1.0)  # zero-mean, alternating
    res = ate(Trajectory(truth.stamps, est_poses), truth)
    assert 0.09 < res["trans_rmse_m"] <= 0.1 + 1e-9
    with pytest.raises(InputError):
        ate(Trajectory(truth.stamps + 1.0, est_poses), truth)


def test_rpe_is_invariant_to_rigid_motion_and_sees_drift() -> None:
    rng = np.random.default_rng(4)
    truth = _random_traj(rng)
    T = np.array([3.0, -1.0, 0.7])
    est = Trajectory(truth.stamps, geometry.compose(T, truth.poses))
    for res in (rpe(est, truth, delta=3), rpe(est, truth, distance=1.0)):
        assert res["n"] > 0
        assert res["trans_rmse_m"] < 1e-9
        assert res["rot_rmse_rad"] < 1e-9
    assert rpe(est, truth, delta=3)["n"] == len(truth) - 3
    # A yaw rate bias of 0.01 rad per step gives a per-pair rotation error of 0.01 * delta.
    biased = truth.poses.copy()
    biased[:, 2] += 0.01 * np.arange(len(truth))
    res = rpe(Trajectory(truth.stamps, biased), truth, delta=2)
    assert res["rot_rmse_rad"] == pytest.approx(0.02, abs=1e-12)


def test_map_error_counts_on_same_grid() -> None:
    spec = GridSpec(0.1, -0.5, -0.5, 10, 10)
    truth = np.zeros((10, 10), dtype=bool)
    truth[5, :] = True  # a wall along y = 0.05
    est = np.full((10, 10), -1, dtype=np.int8)
    est[4:7, 2:8] = 0  # free band of 18 cells, 6 of them on the wall -> 6 false free
    est[5, 2:5] = 1  # 3 of those are correctly occupied
    est[0, 0] = 1  # one false occupied far from the wall
    res = map_error(est, spec, truth, spec)
    assert res.n_known == 19
    assert res.false_free == 3
    assert res.false_occupied == 1
    assert res.n_occupied == 4
    assert res.error_fraction == pytest.approx(4 / 19)
    # A cell next to the wall is accepted with a one-cell tolerance, the far one is not.
    est[6, 6] = 1
    assert map_error(est, spec, truth, spec).false_occupied == 2
    assert map_error(est, spec, truth, spec, tolerance_cells=1).false_occupied == 1


def test_map_error_across_resolution_and_origin() -> None:
    truth_spec = GridSpec(0.05, 0.0, 0.0, 40, 40)  # 2 m x 2 m
    truth = np.zeros(truth_spec.shape, dtype=bool)
    truth[:, 20:] = True  # occupied where x >= 1.0
    est_spec = GridSpec(0.2, -1.0, 0.0, 20, 10)  # x from -1 to 3 m: half of it outside the truth
    est = np.zeros(est_spec.shape, dtype=np.int8)
    centres_x = est_spec.origin_x + (np.arange(20) + 0.5) * 0.2
    est[:, centres_x >= 1.0] = 1  # claims occupied everywhere right of x = 1 m
    res = map_error(est, est_spec, truth, truth_spec)
    # Columns with centres in [1, 2) are right; [2, 3) lie outside the truth -> truth free.
    n_outside_occ = int(np.count_nonzero(centres_x >= 2.0)) * 10
    assert res.n_known == 200
    assert res.false_occupied == n_outside_occ
    assert res.false_free == 0
    empty = map_error(np.full(est_spec.shape, -1, np.int8), est_spec, truth, truth_spec)
    assert empty.n_known == 0 and np.isnan(empty.error_fraction)


def test_nees() -> None:
    rng = np.random.default_rng(5)
    e = rng.normal(size=(20, 3))
    np.testing.assert_allclose(nees(e, np.broadcast_to(np.eye(3), (20, 3, 3))), np.sum(e**2, axis=1))
    covs = np.broadcast_to(np.diag([4.0, 1.0, 0.25]), (20, 3, 3))
    np.testing.assert_allclose(nees(e, covs), e[:, 0] ** 2 / 4 + e[:, 1] ** 2 + 4 * e[:, 2] ** 2)
    assert float(nees(e[0], np.eye(3))) == pytest.approx(float(np.sum(e[0] ** 2)))
