"""Rectilinearity constraints on line landmarks (Beevers and Huang, "constrained SLAM").

Indoor walls are mostly parallel or orthogonal to each other. Each particle infers which of its
landmarks obey that and enforces it:

* **Inference.** A particle's rectilinear frame is an orientation ``beta`` (rad, defined modulo
  pi/2, kept in [-pi/4, pi/4)) with variance ``beta_var``. A landmark whose orientation is known
  to better than ``max_std`` and whose angle differs from ``beta + k pi/2`` by a Mahalanobis
  distance² below ``gate`` (one degree of freedom) is declared parallel/orthogonal to every
  other constrained landmark of the particle. The first precise landmark defines ``beta``.
* **Enforcement.** All constrained landmarks share one orientation variable: joining fuses the
  landmark's angle into ``beta`` (a scalar Kalman update), an EKF update of a constrained
  landmark hands its new angle and variance to ``beta``, and every constrained landmark is then
  *pinned*: its angle set to ``beta + k pi/2`` with variance ``beta_var`` and its ``r`` moved by
  the Gaussian conditional on the angle. Landmarks that fail the test stay free (a slanted wall
  is never forced).

This is the reduced-state form of Beevers & Huang's relative constraints: within one particle
the constrained landmarks' angles are one variable, so a wall seen now corrects the heading
against a wall seen long ago.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

HALF_PI = 0.5 * math.pi

__all__ = ["pin_landmark", "quarter_residual", "rectilinear_step"]


@njit(cache=True)
def quarter_residual(alpha: float, beta: float) -> float:
    """``alpha - beta`` wrapped to [-pi/4, pi/4): the distance to the nearest of ``beta + k pi/2``."""
    d = alpha - beta
    return (d + 0.25 * math.pi) % HALF_PI - 0.25 * math.pi


@njit(cache=True)
def pin_landmark(mean: FloatArray, cov: FloatArray, beta: float, beta_var: float) -> None:
    """Set the landmark's angle to the nearest ``beta + k pi/2`` (variance ``beta_var``), in place.

    ``r`` follows the Gaussian conditional on the angle: ``r += P_ra / P_aa * (alpha' - alpha)``.
    """
    d = quarter_residual(mean[1], beta)
    target = mean[1] - d
    p_aa = cov[1, 1]
    g = cov[0, 1] / p_aa if p_aa > 0.0 else 0.0
    mean[0] += g * (target - mean[1])
    mean[1] = (target + math.pi) % (2.0 * math.pi) - math.pi
    p_rr = cov[0, 0] - g * cov[0, 1] + g * g * beta_var
    cov[0, 0] = max(p_rr, 1e-12)
    cov[0, 1] = g * beta_var
    cov[1, 0] = g * beta_var
    cov[1, 1] = beta_var


@njit(cache=True)
def _pin_all(
    mean: FloatArray, cov: FloatArray, constrained: BoolArray, count: int, beta: float, bvar: float
) -> None:
    for k in range(count):
        if constrained[k]:
            pin_landmark(mean[k], cov[k], beta, bvar)


@njit(cache=True)
def rectilinear_step(
    mean: FloatArray,
    cov: FloatArray,
    constrained: BoolArray,
    count: int,
    k: int,
    state: FloatArray,
    gate: float,
    max_std: float,
) -> float:
    """Infer/enforce the constraint for landmark ``k`` of one particle after it was updated.

    Args:
        mean, cov, constrained: the particle's ``(K, 2)``, ``(K, 2, 2)``, ``(K,)`` landmark arrays.
        count: live landmarks of the particle.
        k: the landmark just created or updated.
        state: ``(3,)`` ``[beta, beta_var, has_beta]`` of the particle, modified in place.
        gate: Mahalanobis distance² (1 dof) for declaring a landmark rectilinear.
        max_std: only landmarks with an angle std below this (rad) are tested.

    Returns:
        the log-likelihood ratio of the landmark's angle under "rectilinear" (Gaussian around
        ``beta + k pi/2`` with variance ``P_aa + beta_var``) against a uniform angle, when an
        unconstrained landmark joins the rectilinear frame (else 0): it scores a particle whose
        heading makes a newly seen wall line up with the old ones.
    """
    beta, bvar, has = state[0], state[1], state[2] > 0.5
    p_aa = cov[k, 1, 1]
    score = 0.0
    if constrained[k]:
        # the EKF update of a constrained landmark is an update of the shared orientation
        beta = quarter_residual(mean[k, 1], 0.0)
        bvar = max(p_aa, 1e-12)
    else:
        if p_aa > max_std * max_std:
            return 0.0
        if not has:
            beta = quarter_residual(mean[k, 1], 0.0)
            bvar = p_aa
            has = True
        else:
            d = quarter_residual(mean[k, 1], beta)
            var = p_aa + bvar
            if d * d / var >= gate:
                return 0.0
            score = -0.5 * d * d / var - 0.5 * math.log(2.0 * math.pi * var) + math.log(HALF_PI)
            gain = bvar / (bvar + p_aa)
            beta = quarter_residual(beta + gain * d, 0.0)
            bvar = (1.0 - gain) * bvar
        constrained[k] = True
    state[0], state[1], state[2] = beta, bvar, 1.0 if has else 0.0
    _pin_all(mean, cov, constrained, count, beta, bvar)
    return score
