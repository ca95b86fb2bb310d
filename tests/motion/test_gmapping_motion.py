"""GMapping motion model, closed-form moments of both odometry models, and the model dispatch.

Every moment check draws K = 200k poses from one particle pose and compares

* the sample mean with the analytic mean within 3 standard errors (``sqrt(var / K)``), and
* the sample covariance with the analytic one: diagonal within 3 % relative, off-diagonal entries
  within 3 % of ``sqrt(var_i * var_j)``.

Heading residuals are wrapped around the analytic mean before any statistics are taken.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from slam2d.geometry import between, compose, wrap_angle
from slam2d.motion.odometry import (
    GMAPPING_DEFAULTS,
    decompose,
    gmapping_pose_covariance,
    gmapping_stds,
    motion_pose_covariance,
    motion_stds,
    odometry_pose_covariance,
    sample_motion,
    sample_motion_model_gmapping,
    sample_motion_model_odometry,
)

K = 200_000
START = np.array([-3.0, 5.0, 2.0])  # particle pose (world frame); the odometry increment is relative
GM = (GMAPPING_DEFAULTS["srr"], GMAPPING_DEFAULTS["srt"], GMAPPING_DEFAULTS["str_"], GMAPPING_DEFAULTS["stt"])
# Small Thrun alphas for the linearised check: s_r1 <= 0.03 rad, so the known second-order bias of
# the linearised mean, |trans| * s_r1**2 / 2, stays below 2.5e-4 m (and is bounded explicitly below).
SMALL_ALPHAS = (0.002, 0.0005, 0.002, 0.0005)
# The existing tests' (larger) alphas, checked against the exact moments.
ALPHAS = (0.05, 0.01, 0.02, 0.01)

# odometry increments: (odom_prev, motion in odom_prev's frame)
CASES = {
    "straight": (np.array([1.0, 2.0, 0.3]), np.array([0.8, 0.0, 0.0])),
    "turn_on_spot": (np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.2])),
    "arc": (np.array([4.0, -1.0, 2.5]), np.array([0.5, 0.2, 0.6])),
    "sideways_small_dy": (np.array([-2.0, 3.0, -2.8]), np.array([0.3, 0.04, 0.02])),
}


def _sample_moments(samples: np.ndarray, ref_mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample mean (theta as ref + mean wrapped residual) and covariance of ``(K, 3)`` poses."""
    res = samples - ref_mean
    res[:, 2] = wrap_angle(res[:, 2])
    mean = ref_mean + res.mean(axis=0)
    return mean, np.cov(res, rowvar=False)


def _check_moments(samples: np.ndarray, mean: np.ndarray, cov: np.ndarray, mean_slack: np.ndarray) -> None:
    s_mean, s_cov = _sample_moments(samples, mean)
    se = np.sqrt(np.diag(cov) / samples.shape[0])
    diff = s_mean - mean
    diff[2] = wrap_angle(diff[2])
    assert np.all(np.abs(diff) <= 3.0 * se + mean_slack + 1e-15), (diff, se)
    scale = np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    np.testing.assert_allclose(np.diag(s_cov), np.diag(cov), rtol=0.03)
    off = ~np.eye(3, dtype=bool)
    assert np.all(np.abs(s_cov - cov)[off] <= 0.03 * scale[off] + 1e-15), (s_cov, cov)


@pytest.mark.parametrize("name", list(CASES))
def test_gmapping_sample_moments_match_exact_covariance(name: str) -> None:
    odom_prev, rel = CASES[name]
    odom_cur = compose(odom_prev, rel)
    mean, cov = gmapping_pose_covariance(START, odom_prev, odom_cur, *GM)
    np.testing.assert_allclose(mean[:2], compose(START, rel)[:2], atol=1e-12)
    samples = sample_motion_model_gmapping(
        np.random.default_rng(21), np.tile(START, (K, 1)), odom_prev, odom_cur, *GM
    )
    assert samples.shape == (K, 3)
    _check_moments(samples, mean, cov, np.zeros(3))


@pytest.mark.parametrize("name", list(CASES))
def test_thrun_sample_moments_match_linearised_covariance_for_small_noise(name: str) -> None:
    odom_prev, rel = CASES[name]
    odom_cur = compose(odom_prev, rel)
    mean, cov = odometry_pose_covariance(START, odom_prev, odom_cur, SMALL_ALPHAS)
    samples = sample_motion_model_odometry(
        np.random.default_rng(22), np.tile(START, (K, 1)), odom_prev, odom_cur, SMALL_ALPHAS
    )
    # The linearised mean ignores the x/y shrinkage |trans| * (1 - exp(-s_r1**2 / 2)) along the
    # heading theta + rot1; allow exactly that bias on top of 3 standard errors.
    rot1, trans, rot2 = decompose(odom_prev, odom_cur)
    s_r1 = motion_stds(rot1, trans, rot2, SMALL_ALPHAS)[0]
    bias = abs(trans) * (1.0 - np.exp(-0.5 * s_r1**2))
    assert bias < 2.5e-4
    _check_moments(samples, mean, cov, np.array([bias, bias, 0.0]))


@pytest.mark.parametrize("name", list(CASES))
def test_thrun_sample_moments_match_exact_moments(name: str) -> None:
    odom_prev, rel = CASES[name]
    odom_cur = compose(odom_prev, rel)
    mean, cov = odometry_pose_covariance(START, odom_prev, odom_cur, ALPHAS, method="exact")
    samples = sample_motion_model_odometry(
        np.random.default_rng(23), np.tile(START, (K, 1)), odom_prev, odom_cur, ALPHAS
    )
    _check_moments(samples, mean, cov, np.zeros(3))


def test_thrun_exact_tends_to_linearised_for_small_noise() -> None:
    odom_prev, rel = CASES["arc"]
    odom_cur = compose(odom_prev, rel)
    a1, a2, a3, a4 = (a * 1e-6 for a in ALPHAS)
    tiny = (a1, a2, a3, a4)
    m_lin, c_lin = odometry_pose_covariance(START, odom_prev, odom_cur, tiny)
    m_ex, c_ex = odometry_pose_covariance(START, odom_prev, odom_cur, tiny, method="exact")
    np.testing.assert_allclose(m_ex, m_lin, atol=1e-9)
    np.testing.assert_allclose(c_ex, c_lin, rtol=1e-4, atol=1e-14)


def test_covariances_are_vectorised_over_poses_and_identity_gives_increment_covariance() -> None:
    odom_prev, rel = CASES["arc"]
    odom_cur = compose(odom_prev, rel)
    poses = np.array([START, [0.0, 0.0, 0.0], [1.0, -2.0, -2.9]])
    for fn in (
        lambda p: gmapping_pose_covariance(p, odom_prev, odom_cur, *GM),
        lambda p: odometry_pose_covariance(p, odom_prev, odom_cur, ALPHAS),
        lambda p: odometry_pose_covariance(p, odom_prev, odom_cur, ALPHAS, method="exact"),
    ):
        means, covs = fn(poses)
        assert means.shape == (3, 3) and covs.shape == (3, 3, 3)
        for k in range(3):
            m1, c1 = fn(poses[k])
            np.testing.assert_allclose(means[k], m1, atol=1e-15)
            np.testing.assert_allclose(covs[k], c1, atol=1e-15)
            np.testing.assert_allclose(covs[k], covs[k].T, atol=1e-15)
            assert np.all(np.linalg.eigvalsh(covs[k]) >= -1e-15)
    # at the identity the GMapping covariance is the increment's: diagonal in the previous robot frame
    _, c0 = gmapping_pose_covariance(np.zeros(3), odom_prev, odom_cur, *GM)
    np.testing.assert_allclose(c0, np.diag(gmapping_stds(rel, *GM) ** 2), atol=1e-15)


@pytest.mark.parametrize("name", list(CASES))
def test_gmapping_zero_noise_reproduces_compose(name: str) -> None:
    odom_prev, rel = CASES[name]
    odom_cur = compose(odom_prev, rel)
    poses = np.vstack([START, odom_prev, [0.3, -0.2, 3.1]])
    out = sample_motion_model_gmapping(
        np.random.default_rng(0), poses, odom_prev, odom_cur, 0.0, 0.0, 0.0, 0.0
    )
    np.testing.assert_array_equal(out, compose(poses, between(odom_prev, odom_cur)))
    # a particle at the odometry pose lands on the new odometry pose
    np.testing.assert_allclose(out[1, :2], odom_cur[:2], atol=1e-12)
    assert abs(wrap_angle(out[1, 2] - odom_cur[2])) < 1e-12
    # a single (3,) pose is accepted too
    single = sample_motion_model_gmapping(
        np.random.default_rng(0), START, odom_prev, odom_cur, 0.0, 0.0, 0.0, 0.0
    )
    assert single.shape == (1, 3)


def test_gmapping_determinism() -> None:
    odom_prev, rel = CASES["arc"]
    odom_cur = compose(odom_prev, rel)
    poses = np.tile(START, (100, 1))
    a = sample_motion_model_gmapping(np.random.default_rng(4), poses, odom_prev, odom_cur, *GM)
    b = sample_motion_model_gmapping(np.random.default_rng(4), poses, odom_prev, odom_cur, *GM)
    c = sample_motion_model_gmapping(np.random.default_rng(5), poses, odom_prev, odom_cur, *GM)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_gmapping_stds_hand_computed() -> None:
    # delta = (0.5, 0.2, 0.6) with GMapping's defaults srr=0.1, srt=0.2, str=0.1, stt=0.2, sxy=0.03
    s = gmapping_stds(np.array([0.5, 0.2, 0.6]), 0.1, 0.2, 0.1, 0.2)
    assert s[0] == pytest.approx(0.1 * 0.5 + 0.1 * 0.6 + 0.03 * 0.2)  # 0.116 m
    assert s[1] == pytest.approx(0.1 * 0.2 + 0.1 * 0.6 + 0.03 * 0.5)  # 0.095 m
    # d = sqrt(0.29) = 0.5385165, alpha1 = atan2(0.2, 0.5) = 0.3805064, alpha2 = 0.6 - alpha1
    d, a1 = 0.5385165, 0.3805064
    t1, t2 = 0.2 * a1 + 0.2 * d, 0.2 * (0.6 - a1) + 0.2 * d  # 0.1838046, 0.1516020 rad
    assert s[2] == pytest.approx(np.sqrt(t1**2 + t2**2), abs=1e-6)
    assert s[2] == pytest.approx(0.238258, abs=1e-6)
    # upstream GMapping's single heading draw: stt*|dtheta| + srt*d = 0.12 + 0.1077033
    up = gmapping_stds(np.array([0.5, 0.2, 0.6]), 0.1, 0.2, 0.1, 0.2, split_rotation=False)
    assert up[2] == pytest.approx(0.2277033, abs=1e-6)
    np.testing.assert_array_equal(up[:2], s[:2])
    # turn on the spot: no bearing, all heading noise from alpha2 = dtheta
    spot = gmapping_stds(np.array([0.0, 0.0, -1.2]), 0.1, 0.2, 0.1, 0.2)
    np.testing.assert_allclose(spot, [0.12, 0.12, 0.24], atol=1e-15)
    # driving backwards is folded (alpha1 small, not ~pi), like decompose
    back = gmapping_stds(np.array([-0.6, -0.05, 0.1]), 0.1, 0.2, 0.1, 0.2)
    fwd = gmapping_stds(np.array([0.6, 0.05, 0.1]), 0.1, 0.2, 0.1, 0.2)
    np.testing.assert_allclose(back, fwd, atol=1e-15)
    assert back[2] < 0.2


@dataclass(frozen=True)
class _Params:
    alpha1: float = 0.05
    alpha2: float = 0.01
    alpha3: float = 0.02
    alpha4: float = 0.01
    srr: float = 0.1
    srt: float = 0.2
    str_: float = 0.1
    stt: float = 0.2


def test_dispatch_matches_direct_calls() -> None:
    odom_prev, rel = CASES["arc"]
    odom_cur = compose(odom_prev, rel)
    poses = np.tile(START, (50, 1))
    params = _Params()
    t = sample_motion("thrun", np.random.default_rng(7), poses, odom_prev, odom_cur, params)
    t_ref = sample_motion_model_odometry(np.random.default_rng(7), poses, odom_prev, odom_cur, ALPHAS)
    np.testing.assert_array_equal(t, t_ref)
    g = sample_motion("GMapping", np.random.default_rng(7), poses, odom_prev, odom_cur, params)
    g_ref = sample_motion_model_gmapping(np.random.default_rng(7), poses, odom_prev, odom_cur, *GM)
    np.testing.assert_array_equal(g, g_ref)
    # optional min-std floors (as on MotionConfig) reach the Thrun model
    ns = SimpleNamespace(**vars(params), min_std_xy=0.01, min_std_theta=0.02)
    still = compose(odom_prev, np.zeros(3))
    f = sample_motion("thrun", np.random.default_rng(8), poses, odom_prev, still, ns)
    f_ref = sample_motion_model_odometry(
        np.random.default_rng(8), poses, odom_prev, still, ALPHAS, (0.01, 0.02)
    )
    np.testing.assert_array_equal(f, f_ref)
    _, c = motion_pose_covariance("gmapping", START, odom_prev, odom_cur, params)
    _, c_ref = gmapping_pose_covariance(START, odom_prev, odom_cur, *GM)
    np.testing.assert_array_equal(c, c_ref)
    _, c = motion_pose_covariance("thrun", START, odom_prev, odom_cur, params)
    np.testing.assert_array_equal(c, odometry_pose_covariance(START, odom_prev, odom_cur, ALPHAS)[1])
    with pytest.raises(ValueError, match="unknown motion model"):
        sample_motion("icp", np.random.default_rng(0), poses, odom_prev, odom_cur, params)
    with pytest.raises(ValueError, match="unknown motion model"):
        motion_pose_covariance("icp", START, odom_prev, odom_cur, params)
