"""Fixed-lag block parametrisation: keyframe moves carry the poses of their multiscans along."""

from __future__ import annotations

import numpy as np

from slam2d import geometry
from slam2d.filters.fixed_lag import (
    LagMultiscan,
    LagWindow,
    LineModel,
    block_proposal,
    keyframe_deltas,
    lag_log_target,
    moved_poses,
    roughen,
    write_moved,
)
from slam2d.maps.landmarks import LandmarkMaps


def _window(traj: np.ndarray, bounds: list[tuple[int, int, int]]) -> LagWindow:
    n = traj.shape[0]
    win = LagWindow(len(bounds))
    for anchor, start, stop in bounds:
        win.push(
            LagMultiscan(
                anchor,
                start,
                stop,
                np.zeros((0, 2)),
                np.zeros(0, np.int64),
                np.zeros((n, 0), np.int64),
                np.zeros((n, 0), np.int64),
                np.zeros(3),
                np.eye(3),
            )
        )
    return win


def _straight_path(n_particles: int, steps: int) -> np.ndarray:
    x = np.arange(steps) * 0.1
    p = np.stack([x, np.zeros(steps), np.zeros(steps)], axis=1)
    return np.repeat(p[None], n_particles, axis=0)


def test_unchanged_deltas_keep_the_trajectory() -> None:
    traj = _straight_path(3, 21)
    traj[:, :, 1] = 0.01 * np.sin(np.arange(21))[None]
    win = _window(traj, [(0, 1, 11), (10, 11, 21)])
    moved = moved_poses(traj, win, keyframe_deltas(traj, win))
    np.testing.assert_allclose(moved[0], traj[:, 0:11], atol=1e-12)
    np.testing.assert_allclose(moved[1], traj[:, 10:21], atol=1e-12)


def test_keyframe_move_puts_the_keyframe_where_asked_and_interpolates() -> None:
    traj = _straight_path(2, 21)
    win = _window(traj, [(0, 1, 11), (10, 11, 21)])
    deltas = keyframe_deltas(traj, win)
    deltas[:, 0] = geometry.compose(deltas[:, 0], np.array([0.0, 0.2, 0.0]))  # first keyframe 0.2 m left
    moved = moved_poses(traj, win, deltas)
    write_moved(traj, win, moved, np.array([True, False]))
    np.testing.assert_allclose(traj[0, 10], [1.0, 0.2, 0.0], atol=1e-12)
    # poses in between move by the interpolated correction: halfway, half the shift
    np.testing.assert_allclose(traj[0, 5], [0.5, 0.1, 0.0], atol=1e-12)
    # the second multiscan keeps its relative pose: the whole tail is shifted by 0.2 m
    np.testing.assert_allclose(traj[0, 20], [2.0, 0.2, 0.0], atol=1e-12)
    # the particle not selected is untouched, and the anchor never moves
    np.testing.assert_allclose(traj[1, 10], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(traj[0, 0], [0.0, 0.0, 0.0], atol=1e-12)


def _wall_window(n_particles: int, y_err: float) -> tuple[np.ndarray, LagWindow, LandmarkMaps, LineModel]:
    """One multiscan of 21 scans driving along +x at y = 0 beside a wall y = 1 (known landmark),
    seen by a left beam; the particles' keyframe is ``y_err`` m off the truth (odometry exact)."""
    steps = 21
    truth = np.stack([np.arange(steps) * 0.1, np.zeros(steps), np.zeros(steps)], axis=1)
    traj = np.repeat(truth[None], n_particles, axis=0)
    # keyframe off by y_err, the poses in between follow linearly
    traj[:, :, 1] += y_err * np.arange(steps) / (steps - 1)
    points = np.tile([[0.0, 1.0]], (steps - 1, 1))  # the wall 1 m to the left of every scan
    step = np.arange(1, steps)
    seg = np.zeros((n_particles, steps - 1), dtype=np.int64)
    assoc = np.zeros((n_particles, 1), dtype=np.int64)
    cov = np.diag([0.05**2, 0.05**2, np.radians(2.0) ** 2])
    item = LagMultiscan(0, 1, steps, points, step, seg, assoc, truth[-1] - truth[0], np.linalg.cholesky(cov))
    win = LagWindow(1)
    win.push(item)
    maps = LandmarkMaps.empty(n_particles, 1)
    maps.mean[:, 0] = (1.0, np.pi / 2)
    maps.cov[:, 0] = np.diag([1e-6, 1e-8])
    maps.count[:] = 1
    return traj, win, maps, LineModel(0.01, 20, 0.0, False)


def test_block_proposal_redraws_the_keyframe_onto_the_wall_evidence() -> None:
    """A keyframe 0.1 m off (odometry says 0, the wall says 0): the block proposal draws it back
    to within 2 cm, and the target rises."""
    traj, win, maps, model = _wall_window(50, 0.1)
    before = lag_log_target(traj, win, maps, model, keyframe_deltas(traj, win))
    log_z = block_proposal(np.random.default_rng(0), traj, win, maps, model)
    after = lag_log_target(traj, win, maps, model, keyframe_deltas(traj, win))
    assert np.all(np.isfinite(log_z))
    assert np.abs(traj[:, -1, 1]).mean() < 0.02
    assert np.mean(after) > np.mean(before)


def test_roughening_moves_towards_the_posterior() -> None:
    """Metropolis-Hastings moves from 0.1 m off go uphill: the mean target rises
    and the keyframes move towards the wall evidence. (The random walk is as wide as the sharp
    posterior, a few mm, so from 50 sigma away it walks, it does not jump.)"""
    traj, win, maps, model = _wall_window(50, 0.1)
    before = lag_log_target(traj, win, maps, model, keyframe_deltas(traj, win))
    rate = roughen(np.random.default_rng(1), traj, win, maps, model, moves=10, scale=1.0)
    after = lag_log_target(traj, win, maps, model, keyframe_deltas(traj, win))
    assert 0.05 < rate < 1.0
    assert np.mean(after) > np.mean(before) + 10.0
    assert np.abs(traj[:, -1, 1]).mean() < 0.09
