"""Line landmarks: world/robot-frame conversion, EKF update and the association gate."""

from __future__ import annotations

import numpy as np

from slam2d.maps.landmarks import ekf_update, gate_distance, init_landmark, predict_measurement


def _landmark_from(pose: np.ndarray, z: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean, cov = np.zeros(2), np.zeros((2, 2))
    init_landmark(z, R, pose, mean, cov)
    return mean, cov


def test_a_wall_seen_again_from_the_same_side_predicts_its_reading() -> None:
    """The wall y = 2 seen from (0, 0, 0) at r = 2, alpha = 90 deg; from (1, 0.5, 0.3) it must read
    r = 1.5, alpha = 90 deg - 0.3 rad, with a small gate distance and an EKF update that keeps it."""
    R = np.diag([0.01**2, np.radians(1.0) ** 2])
    mean, cov = _landmark_from(np.zeros(3), np.array([2.0, np.pi / 2]), R)
    np.testing.assert_allclose(mean, [2.0, np.pi / 2])
    pose = np.array([1.0, 0.5, 0.3])
    r, a, sign, _ = predict_measurement(mean, pose)
    assert sign == 1.0
    np.testing.assert_allclose([r, a], [1.5, np.pi / 2 - 0.3])
    z = np.array([1.5, np.pi / 2 - 0.3])
    zero = np.zeros((3, 3))
    assert gate_distance(mean, cov, z, R, pose, zero, True) < 1e-12
    d2, _ = ekf_update(mean, cov, z, R, pose, True)
    assert d2 < 1e-12
    np.testing.assert_allclose(mean, [2.0, np.pi / 2], atol=1e-12)


def test_one_sided_landmarks_are_not_seen_from_behind() -> None:
    """From behind the wall (y = 2.1, the other face of a 10 cm wall, read at r = 0.1 with the
    normal pointing down) the two-sided gate finds the landmark (0.1 m off: the wall's thickness,
    a small distance at a loose R), the one-sided one says inf; from the front both are finite."""
    R = np.diag([0.05**2, np.radians(2.0) ** 2])
    mean, cov = _landmark_from(np.zeros(3), np.array([2.0, np.pi / 2]), R)
    zero = np.zeros((3, 3))
    behind = np.array([0.0, 2.2, 0.0])
    z_back = np.array([0.1, -np.pi / 2])
    assert predict_measurement(mean, behind)[2] == -1.0
    assert np.isfinite(gate_distance(mean, cov, z_back, R, behind, zero, False))
    assert gate_distance(mean, cov, z_back, R, behind, zero, True) == np.inf
    front = np.array([0.0, 1.0, 0.0])
    z_front = np.array([1.0, np.pi / 2])
    assert gate_distance(mean, cov, z_front, R, front, zero, True) < 1e-9
