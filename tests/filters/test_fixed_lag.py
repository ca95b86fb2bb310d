"""Fixed-lag block parametrisation: keyframe moves carry the poses of their multiscans along."""

from __future__ import annotations

import numpy as np

from slam2d import geometry
from slam2d.filters.fixed_lag import LagMultiscan, LagWindow, keyframe_deltas, moved_poses, write_moved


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
