"""Scans placed at poses, keyframe selection, and the grid helpers the map builders share."""

from __future__ import annotations

import numpy as np

from slam2d.config import LaserConfig
from slam2d.maps.grid import GridSpec, grid_around, grow_to_cover
from slam2d.maps.world_scans import keyframes, world_scans
from slam2d.types import Frame, LaserScan


def test_keyframes_follow_distance_and_angle() -> None:
    line = np.stack([np.arange(101) * 0.01, np.zeros(101), np.zeros(101)], axis=1)
    np.testing.assert_array_equal(keyframes(line, 0.1 - 1e-9, 1.0), np.arange(0, 101, 10))
    turn = np.stack([np.zeros(31), np.zeros(31), np.deg2rad(np.arange(31))], axis=1)
    np.testing.assert_array_equal(keyframes(turn, 0.1, np.deg2rad(5.0) - 1e-9), np.arange(0, 31, 5))
    np.testing.assert_array_equal(keyframes(line[:7], 0.0, 0.0), np.arange(7))


def test_world_scans_apply_pose_and_laser_mount() -> None:
    angles = np.array([0.0, np.pi / 2, -np.pi / 2])
    scan = LaserScan(
        stamp=1.0,
        ranges=np.array([2.0, 1.0, 30.0]),  # the last is a no-return (>= range_max)
        angles=angles,
        range_min=0.1,
        range_max=30.0,
        T_robot_laser=np.array([0.5, 0.0, 0.0]),
    )
    frame = Frame(0, scan, np.zeros(3))
    pose = np.array([1.0, 2.0, np.pi / 2])
    (ws,) = world_scans([frame], pose[None, :], LaserConfig())
    np.testing.assert_allclose(ws.origin, [1.0, 2.5], atol=1e-12)  # laser 0.5 m ahead, facing +y
    np.testing.assert_allclose(ws.ends, [[1.0, 4.5], [0.0, 2.5]], atol=1e-12)
    np.testing.assert_array_equal(ws.hits, [True, True])
    (wf,) = world_scans([frame], pose[None, :], LaserConfig(free_max_range=True, free_range_cap=5.0))
    np.testing.assert_allclose(wf.ends[2], [6.0, 2.5], atol=1e-12)  # cleared 5 m to the right
    assert not wf.hits[2]


def test_grid_helpers_cover_points_on_the_lattice() -> None:
    pts = np.array([[-1.23, 0.51], [2.07, -3.3]])
    g = grid_around(pts, 0.05, margin=0.1)
    for shifted in (pts + 0.099, pts - 0.099):
        assert np.all(g.contains(g.world_to_cell(shifted)))
    assert abs(g.origin_x / 0.05 - round(g.origin_x / 0.05)) < 1e-9
    spec = GridSpec(0.05, 0.0, 0.0, 8, 8)
    a = np.arange(64, dtype=np.int32).reshape(8, 8)
    new, (b,) = grow_to_cover(spec, [a], np.array([[-0.5, 0.2]]), 0.0, chunk=8)
    dx, dy = spec.offset_in(new)
    assert new.width > spec.width and dx > 0 and dy == 0
    np.testing.assert_array_equal(b[dy : dy + 8, dx : dx + 8], a)
    same, (c,) = grow_to_cover(spec, [a], np.array([[0.1, 0.1]]), 0.0, chunk=8)
    assert same == spec and c is a
