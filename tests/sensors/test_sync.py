"""Odometry interpolation, nearest-stamp matching and time-order checks."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d import geometry
from slam2d.errors import InputError
from slam2d.sensors.sync import check_monotonic, interpolate_poses, make_track, nearest_indices
from slam2d.types import OdometryTrack


def test_interpolate_geodesic_exact_and_clamped() -> None:
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, np.pi / 2], [1.0, 2.0, 3.1]])
    track = OdometryTrack(np.array([0.0, 1.0, 2.0]), poses)
    out, clamped = interpolate_poses(track, [-1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0])
    assert clamped == 2
    np.testing.assert_array_equal(out[[0, 1, 3, 5, 6]], poses[[0, 0, 1, 2, 2]])
    np.testing.assert_allclose(out[2], geometry.interpolate(poses[0], poses[1], 0.5))
    np.testing.assert_allclose(out[4], geometry.interpolate(poses[1], poses[2], 0.5))
    one, c = interpolate_poses(OdometryTrack(np.array([5.0]), poses[:1]), [1.0, 5.0])
    assert c == 1 and one.shape == (2, 3)


def test_interpolate_across_wrap() -> None:
    track = OdometryTrack(np.array([0.0, 1.0]), np.array([[0.0, 0.0, 3.0], [0.0, 0.0, -3.0]]))
    out, _ = interpolate_poses(track, [0.5])
    assert abs(abs(out[0, 2]) - np.pi) < 1e-9  # through pi, not through 0


def test_nearest_indices() -> None:
    src = np.array([0.0, 1.0, 2.0, 4.0])
    np.testing.assert_array_equal(nearest_indices(src, [-5, 0.4, 0.5, 0.6, 3.1, 9]), [0, 0, 0, 1, 3, 3])


def test_check_monotonic_sorts_stably() -> None:
    order, note = check_monotonic([3.0, 1.0, 1.0, 2.0, 5.0], "f", "records")
    np.testing.assert_array_equal(order, [1, 2, 3, 0, 4])
    assert note == "3 records out of time order were re-sorted"
    assert check_monotonic([1.0, 1.0, 2.0], "f")[1] is None  # duplicates allowed
    with pytest.raises(InputError, match="non-finite timestamp"):
        check_monotonic([1.0, np.nan], "f")


def test_make_track_dedupes() -> None:
    notes: list[str] = []
    tr = make_track([2.0, 1.0, 1.0], np.arange(9.0).reshape(3, 3), "f", notes)
    np.testing.assert_array_equal(tr.stamps, [1.0, 2.0])
    np.testing.assert_array_equal(tr.poses[0], [3.0, 4.0, 5.0])
    assert len(notes) == 2


def test_spike_mask_drops_stale_samples_and_keeps_real_jumps() -> None:
    from slam2d.sensors.sync import spike_mask

    yaw = np.deg2rad(np.arange(20) * 5.0)
    poses = np.stack([np.zeros(20), np.zeros(20), yaw], axis=1)
    poses[7] = poses[0]  # stale messages re-stamped: 30 and 25 deg back, then the turn goes on
    poses[8] = poses[1]
    keep = spike_mask(poses)
    assert list(np.flatnonzero(~keep)) == [7, 8]
    # A lasting jump (odometry slower than the motion) is real and kept.
    jump = np.stack([np.r_[np.zeros(5), np.ones(5)], np.zeros(10), np.zeros(10)], axis=1)
    assert spike_mask(jump).all()


def test_held_odometry_is_retimed_to_first_report() -> None:
    from slam2d.sensors.sync import drop_held_samples

    t = np.arange(6.0)
    p = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float)
    notes: list[str] = []
    tk, pk = drop_held_samples(t, p, "x", notes)
    np.testing.assert_array_equal(tk, [0.0, 3.0, 5.0])
    np.testing.assert_array_equal(pk[:, 0], [0.0, 1.0, 2.0])
    assert notes and notes[0].startswith("3 scans repeated")
