"""Rectilinearity inference and enforcement on line landmarks."""

from __future__ import annotations

import math

import numpy as np

from slam2d.filters.constraints import pin_landmark, quarter_residual, rectilinear_step


def test_quarter_residual() -> None:
    assert abs(quarter_residual(math.pi / 2 + 0.01, 0.0) - 0.01) < 1e-12
    assert abs(quarter_residual(-math.pi + 0.02, 0.01) - 0.01) < 1e-12
    assert abs(quarter_residual(0.3, 0.0) - 0.3) < 1e-12


def test_orthogonal_walls_are_constrained_and_a_slanted_one_is_not() -> None:
    """Three noisy wall estimates, two truly orthogonal, one at 30 deg: the orthogonal pair is
    pulled onto an exactly orthogonal pair closer to the truth; the slanted wall stays free."""
    mean = np.zeros((4, 2))
    cov = np.zeros((4, 2, 2))
    sd_a = math.radians(1.0)
    truth = [(2.0, 0.0), (3.0, math.pi / 2), (1.0, math.radians(30.0))]
    errs = [math.radians(0.8), math.radians(-0.6), 0.0]
    for k, ((r, a), e) in enumerate(zip(truth, errs, strict=True)):
        mean[k] = (r, a + e)
        cov[k] = np.diag([0.01**2, sd_a**2])
    constrained = np.zeros(4, dtype=np.bool_)
    state = np.zeros(3)
    scores = [
        rectilinear_step(mean, cov, constrained, 3, k, state, 6.63, math.radians(3.0)) for k in range(3)
    ]
    assert constrained.tolist() == [True, True, False, False]
    # the second wall lines up with the first: a positive log-likelihood ratio against a uniform
    # angle; the first defines the frame and the slanted one is not scored
    assert scores[0] == 0.0 and scores[1] > 2.0 and scores[2] == 0.0
    # exactly orthogonal after enforcement
    assert abs(quarter_residual(mean[1, 1] - mean[0, 1], 0.0)) < 1e-12
    # fused orientation: mean of +0.8 and -0.6 deg -> +0.1 deg error, smaller than either
    assert abs(mean[0, 1] - 0.0) < math.radians(0.15)
    assert abs(state[1] - sd_a**2 / 2) < 1e-12
    assert abs(mean[2, 1] - math.radians(30.0)) < 1e-12


def test_pin_moves_r_along_the_correlation() -> None:
    mean = np.array([1.0, 0.02])
    cov = np.array([[0.01, 0.005], [0.005, 0.01]])
    pin_landmark(mean, cov, 0.0, 1e-6)
    assert abs(mean[1]) < 1e-12
    assert abs(mean[0] - (1.0 + 0.5 * (0.0 - 0.02))) < 1e-12
    assert cov[1, 1] == 1e-6
