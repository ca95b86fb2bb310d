"""Scan deskewing (seed 003 section 3.1): scans simulated beam by beam while the robot turns fast."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.sensors.deskew import (
    beam_times,
    body_velocity,
    deskew_points,
    deskew_scan,
    deskew_scan_with_twist,
)
from slam2d.sim.lidar import cast_rays_batch
from slam2d.sim.simulate import beam_angles
from slam2d.sim.worlds import World, office_world, random_world
from slam2d.types import LaserScan

FloatArray = NDArray[np.float64]

N_BEAMS = 181
DURATION = 0.1  # s, first to last beam
MAX_RANGE = 12.0
STAMP = 1000.0


@cache
def _world(name: str) -> World:
    rng = np.random.default_rng(7)
    return office_world(rng) if name == "office" else random_world(rng, density=0.1)


@dataclass(frozen=True)
class MovingScan:
    scan: LaserScan  # stamped at the FIRST beam (ROS convention), no time_offsets
    truth_robot: FloatArray  # (N, 2) true hit points in the robot frame at the last beam's time
    pose_last: FloatArray  # (3,) true robot pose at the last beam's time, world frame


def _moving_scan(world: World, twist: FloatArray, T_robot_laser: FloatArray) -> MovingScan:
    """Cast each beam from the true laser pose at its own time, robot moving at ``twist``."""
    t = np.linspace(0.0, DURATION, N_BEAMS)
    robot = geometry.compose(world.start, geometry.exp_map(t[:, None] * twist[None, :]))  # (N, 3)
    laser = geometry.compose(robot, T_robot_laser)
    angles = beam_angles(N_BEAMS, 180.0)
    beam_pose = laser.copy()
    beam_pose[:, 2] += angles
    ranges = cast_rays_batch(world.occupied, world.spec, beam_pose, np.zeros(1), MAX_RANGE)[:, 0]
    r_hit = np.where(np.isfinite(ranges), ranges, np.nan)  # no-hit beams: NaN truth, masked later
    hits = beam_pose[:, :2] + r_hit[:, None] * np.stack(
        [np.cos(beam_pose[:, 2]), np.sin(beam_pose[:, 2])], axis=-1
    )
    truth = geometry.transform_points(geometry.inverse(robot[-1]), hits)
    scan = LaserScan(
        stamp=STAMP,
        ranges=ranges,
        angles=angles,
        range_min=0.05,
        range_max=MAX_RANGE,
        T_robot_laser=np.asarray(T_robot_laser, dtype=np.float64),
    )
    return MovingScan(scan, truth, robot[-1])


def _mean_error(scan: LaserScan, truth: FloatArray, mask: NDArray[np.bool_]) -> float:
    return float(np.mean(np.linalg.norm(scan.points_robot(mask) - truth[mask], axis=1)))


TWISTS = [np.array([0.5, 0.0, 2.5]), np.array([0.5, 0.1, -3.0])]
OFFSETS = [np.zeros(3), np.array([0.25, 0.05, 0.1])]


@pytest.mark.parametrize("world_name", ["office", "random"])
@pytest.mark.parametrize("twist", TWISTS, ids=["ccw2.5", "cw3.0"])
@pytest.mark.parametrize("T_robot_laser", OFFSETS, ids=["no_offset", "offset"])
def test_deskew_fast_turn_reduces_end_point_error(
    world_name: str, twist: FloatArray, T_robot_laser: FloatArray
) -> None:
    world = _world(world_name)
    ms = _moving_scan(world, twist, T_robot_laser)
    valid = ms.scan.valid()
    assert valid.sum() > N_BEAMS // 2
    before = _mean_error(ms.scan, ms.truth_robot, valid)

    true_fix = deskew_scan_with_twist(ms.scan, twist, DURATION, reference="first")
    assert np.array_equal(true_fix.valid(), valid)
    after_true = _mean_error(true_fix, ms.truth_robot, valid)

    # noiseless odometry in an odom frame offset from the world; previous pose one scan period back
    T_odom_world = np.array([3.0, -1.0, 0.7])
    dt_odom = 0.1
    odom_cur = geometry.compose(T_odom_world, ms.pose_last)
    odom_prev = geometry.compose(odom_cur, geometry.exp_map(-dt_odom * twist))
    odo_fix = deskew_scan(ms.scan, odom_prev, odom_cur, dt_odom, DURATION, reference="first")
    after_odo = _mean_error(odo_fix, ms.truth_robot, valid)

    print(
        f"{world_name} twist={twist.tolist()} T_robot_laser={T_robot_laser.tolist()}: mean end-point "
        f"error before {before:.4f} m, after (true twist) {after_true:.2e} m, "
        f"after (odometry twist) {after_odo:.2e} m"
    )
    assert before > 0.05  # the distortion is real at this speed
    assert after_true <= 0.1 * before
    assert after_odo <= 0.1 * before
    assert odo_fix.stamp == pytest.approx(STAMP + DURATION)
    assert np.all(odo_fix.time_offsets == 0.0)


def test_body_velocity_recovers_constant_twist() -> None:
    twist = np.array([0.5, -0.1, 2.8])
    prev = np.array([1.0, 2.0, 3.0])
    cur = geometry.compose(prev, geometry.exp_map(0.1 * twist))
    np.testing.assert_allclose(body_velocity(prev, cur, 0.1), twist, atol=1e-12)
    with pytest.raises(ValueError):
        body_velocity(prev, cur, 0.0)


def test_zero_twist_leaves_points_unchanged() -> None:
    rng = np.random.default_rng(1)
    pts = rng.uniform(-5, 5, (50, 2))
    t = -np.linspace(0.1, 0.0, 50)
    np.testing.assert_array_equal(deskew_points(pts, t, np.zeros(3)), pts)


def test_pure_translation_shifts_by_minus_v_t() -> None:
    rng = np.random.default_rng(2)
    pts = rng.uniform(-5, 5, (40, 2))
    age = np.linspace(0.1, 0.0, 40)  # seconds before the reference (last beam)
    v = np.array([0.7, -0.3])
    out = deskew_points(pts, -age, np.array([v[0], v[1], 0.0]))
    np.testing.assert_allclose(out, pts - age[:, None] * v[None, :], atol=1e-14)


def test_deskew_points_inverse_twist_round_trip() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(-8, 8, (100, 2))
    t = -rng.uniform(0.0, 0.1, 100)
    twist = np.array([0.5, 0.2, 3.0])
    back = deskew_points(deskew_points(pts, t, twist), t, -twist)
    np.testing.assert_allclose(back, pts, atol=1e-12)


def test_zero_twist_round_trip_with_laser_offset() -> None:
    rng = np.random.default_rng(4)
    n = 61
    angles = np.linspace(-2.0, 2.0, n)
    ranges = rng.uniform(0.5, 10.0, n)
    scan = LaserScan(5.0, ranges, angles, 0.1, 12.0, T_robot_laser=np.array([0.3, -0.1, 0.4]))
    out = deskew_scan_with_twist(scan, np.zeros(3), 0.1, reference="first")
    np.testing.assert_allclose(out.ranges, ranges, atol=1e-12)
    np.testing.assert_allclose(out.angles, angles, atol=1e-12)
    assert out.stamp == pytest.approx(5.1)
    np.testing.assert_array_equal(out.T_robot_laser, scan.T_robot_laser)


def test_invalid_beams_stay_masked() -> None:
    n = 20
    angles = np.linspace(-1.5, 1.5, n)
    ranges = np.full(n, 3.0)
    ranges[[0, 5, 6, 19]] = [np.nan, np.inf, 0.0, 30.0]
    ranges[10] = 11.99  # valid, would move beyond range_max under the compensation
    scan = LaserScan(0.0, ranges, angles, 0.1, 12.0, T_robot_laser=np.array([0.2, 0.0, 0.0]))
    prev = np.zeros(3)
    cur = geometry.exp_map(np.array([0.08, 0.0, 0.3]))
    out = deskew_scan(scan, prev, cur, 0.1, 0.1)
    assert len(out) == n
    np.testing.assert_array_equal(out.valid(), scan.valid())
    bad = ~scan.valid()
    np.testing.assert_array_equal(out.ranges[bad], ranges[bad])
    np.testing.assert_array_equal(out.angles[bad], angles[bad])
    assert not np.allclose(out.ranges[~bad], ranges[~bad])


def test_beam_times_conventions() -> None:
    n = 11
    scan = LaserScan(2.0, np.ones(n), np.linspace(-1, 1, n), 0.1, 10.0)
    first = beam_times(scan, 0.1, reference="first")
    last = beam_times(scan, 0.1, reference="last")
    np.testing.assert_allclose(first, np.linspace(0.0, 0.1, n), atol=1e-15)
    np.testing.assert_allclose(last, np.linspace(-0.1, 0.0, n), atol=1e-15)
    own = np.linspace(0.0, 0.05, n)
    with_offsets = LaserScan(2.0, np.ones(n), np.linspace(-1, 1, n), 0.1, 10.0, time_offsets=own)
    np.testing.assert_array_equal(beam_times(with_offsets, None), own)
    with pytest.raises(ValueError):
        beam_times(scan, None)


def test_stamp_conventions_agree() -> None:
    """A ROS-style scan (stamp = first beam) and a CARMEN-style one (stamp = last beam) deskew alike."""
    ms = _moving_scan(_world("office"), TWISTS[0], OFFSETS[1])
    twist = TWISTS[0]
    ros = deskew_scan_with_twist(ms.scan, twist, DURATION, reference="first")
    carmen_scan = LaserScan(
        STAMP + DURATION, ms.scan.ranges, ms.scan.angles, 0.05, MAX_RANGE, ms.scan.T_robot_laser
    )
    carmen = deskew_scan_with_twist(carmen_scan, twist, DURATION, reference="last")
    offsets_scan = LaserScan(
        STAMP,
        ms.scan.ranges,
        ms.scan.angles,
        0.05,
        MAX_RANGE,
        ms.scan.T_robot_laser,
        time_offsets=np.linspace(0.0, DURATION, N_BEAMS),
    )
    own = deskew_scan_with_twist(offsets_scan, twist)
    for other in (carmen, own):
        assert other.stamp == pytest.approx(ros.stamp)
        np.testing.assert_allclose(other.ranges, ros.ranges, atol=1e-12)
        np.testing.assert_allclose(other.angles, ros.angles, atol=1e-12)
