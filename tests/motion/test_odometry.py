"""Odometry sample motion model: sample moments of (rot1, trans, rot2) against the model."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.geometry import compose, wrap_angle
from slam2d.motion.odometry import apply_increment, decompose, motion_stds, sample_motion_model_odometry

ALPHAS = (0.05, 0.01, 0.02, 0.01)
K = 200_000
START = np.array([-3.0, 5.0, 2.0])  # particle pose, not the odometry pose: the increment is relative


def recover(start: np.ndarray, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-sample (rot1, trans, rot2) of the motion start -> sample, with signed (backwards) trans."""
    dx = samples[:, 0] - start[0]
    dy = samples[:, 1] - start[1]
    trans = np.hypot(dx, dy)
    rot1 = wrap_angle(np.arctan2(dy, dx) - start[2])
    back = np.abs(rot1) > np.pi / 2
    rot1 = np.where(back, wrap_angle(rot1 + np.pi), rot1)
    trans = np.where(back, -trans, trans)
    rot2 = wrap_angle(samples[:, 2] - start[2] - rot1)
    return rot1, trans, rot2


# odometry increments, given as (odom_prev, motion in odom_prev's frame)
CASES = {
    "straight": (np.array([1.0, 2.0, 0.3]), np.array([0.8, 0.0, 0.0])),
    "turn_on_spot": (np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.2])),
    "arc": (np.array([4.0, -1.0, 2.5]), np.array([0.5, 0.2, 0.6])),
    "backwards": (np.array([0.0, 1.0, 0.7]), np.array([-0.6, -0.05, 0.1])),
}


@pytest.mark.parametrize("name", list(CASES))
def test_sample_moments_match_model(name: str) -> None:
    odom_prev, rel = CASES[name]
    odom_cur = compose(odom_prev, rel)
    nominal = decompose(odom_prev, odom_cur)
    if name == "backwards":
        assert nominal[1] < 0.0
    if name == "turn_on_spot":
        assert nominal[0] == 0.0 and nominal[1] == 0.0
    stds = motion_stds(*nominal, ALPHAS)
    min_std = (0.004, 0.002)
    stds = (max(stds[0], min_std[1]), max(stds[1], min_std[0]), max(stds[2], min_std[1]))
    rng = np.random.default_rng(11)
    s = sample_motion_model_odometry(rng, np.tile(START, (K, 1)), odom_prev, odom_cur, ALPHAS, min_std)
    assert s.shape == (K, 3)
    parts = recover(START, s)
    for part, mu, sd in zip(parts, nominal, stds, strict=True):
        m = float(np.mean(part))
        v = float(np.std(part))
        assert abs(m - mu) <= 3.0 * sd / np.sqrt(K), (name, m, mu, sd)
        assert v == pytest.approx(sd, rel=0.03), (name, v, sd)


def test_stds_formula() -> None:
    a1, a2, a3, a4 = ALPHAS
    s = motion_stds(0.2, -0.5, -0.3, ALPHAS)
    assert s[0] == pytest.approx(np.sqrt(a1 * 0.04 + a2 * 0.25))
    assert s[1] == pytest.approx(np.sqrt(a3 * 0.25 + a4 * (0.04 + 0.09)))
    assert s[2] == pytest.approx(np.sqrt(a1 * 0.09 + a2 * 0.25))


@pytest.mark.parametrize("name", list(CASES))
def test_zero_alphas_reproduce_odometry(name: str) -> None:
    odom_prev, rel = CASES[name]
    odom_cur = compose(odom_prev, rel)
    # a particle at the odometry pose moves exactly to the new odometry pose
    zero = (0.0, 0.0, 0.0, 0.0)
    rng = np.random.default_rng(0)
    out = sample_motion_model_odometry(rng, odom_prev[None, :], odom_prev, odom_cur, zero)
    np.testing.assert_allclose(out[0, :2], odom_cur[:2], atol=1e-12)
    assert abs(wrap_angle(out[0, 2] - odom_cur[2])) < 1e-12
    # a particle elsewhere moves by the same relative motion
    out2 = sample_motion_model_odometry(np.random.default_rng(0), START, odom_prev, odom_cur, zero)
    expected = compose(START, rel)
    np.testing.assert_allclose(out2[0, :2], expected[:2], atol=1e-12)
    assert abs(wrap_angle(out2[0, 2] - expected[2])) < 1e-12


def test_min_std_floors_applied() -> None:
    odom = np.array([0.5, 0.5, 0.5])
    rng = np.random.default_rng(3)
    s = sample_motion_model_odometry(rng, np.tile(START, (K, 1)), odom, odom, ALPHAS, (0.01, 0.02))
    rot1, trans, rot2 = recover(START, s)
    assert np.std(trans) == pytest.approx(0.01, rel=0.03)
    assert np.std(rot1) == pytest.approx(0.02, rel=0.03)
    assert np.std(rot2) == pytest.approx(0.02, rel=0.03)
    # heading: rot1 + rot2, two independent floors
    assert np.std(wrap_angle(s[:, 2] - START[2])) == pytest.approx(0.02 * np.sqrt(2.0), rel=0.03)
    # without floors a standing robot does not move at all
    s0 = sample_motion_model_odometry(rng, np.tile(START, (10, 1)), odom, odom, ALPHAS)
    np.testing.assert_allclose(s0, np.tile(START, (10, 1)), atol=1e-15)
    # a floor below the model's own spread changes nothing
    odom_cur = compose(odom, np.array([1.0, 0.0, 0.0]))
    sd = motion_stds(*decompose(odom, odom_cur), ALPHAS)
    many = np.tile(START, (K, 1))
    s1 = sample_motion_model_odometry(np.random.default_rng(5), many, odom, odom_cur, ALPHAS, (1e-4, 1e-4))
    assert np.std(recover(START, s1)[1]) == pytest.approx(sd[1], rel=0.03)


def test_determinism() -> None:
    odom_prev, rel = CASES["arc"]
    odom_cur = compose(odom_prev, rel)
    poses = np.tile(START, (100, 1))
    a = sample_motion_model_odometry(np.random.default_rng(4), poses, odom_prev, odom_cur, ALPHAS)
    b = sample_motion_model_odometry(np.random.default_rng(4), poses, odom_prev, odom_cur, ALPHAS)
    c = sample_motion_model_odometry(np.random.default_rng(5), poses, odom_prev, odom_cur, ALPHAS)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_apply_increment_is_compose_and_decompose_inverts_it() -> None:
    rng = np.random.default_rng(2)
    poses = rng.uniform(-5.0, 5.0, (50, 3))
    r1, t, r2 = rng.uniform(-1.2, 1.2, 50), rng.uniform(-2.0, 2.0, 50), rng.uniform(-2.0, 2.0, 50)
    out = apply_increment(poses, r1, t, r2)
    rel = np.column_stack([t * np.cos(r1), t * np.sin(r1), r1 + r2])
    ref = compose(poses, rel)
    np.testing.assert_allclose(out[:, :2], ref[:, :2], atol=1e-12)
    np.testing.assert_allclose(wrap_angle(out[:, 2] - ref[:, 2]), 0.0, atol=1e-12)
    for k in range(50):
        if abs(t[k]) > 0.01:
            d = decompose(poses[k], out[k])
            np.testing.assert_allclose(d, (r1[k], t[k], r2[k]), atol=1e-9)
