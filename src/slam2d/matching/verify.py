"""Acceptance of a registration (tracking, local-map edges, loop closures): is an ICP result
well supported (inliers, residual) and plausible (its correction of the first guess)?"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from slam2d.geometry import between, wrap_angle
from slam2d.matching.icp import IcpResult

__all__ = ["Verdict", "verify"]


@dataclass(frozen=True)
class Verdict:
    """Outcome of :func:`verify`: ``ok`` and, when not, why (one word)."""

    ok: bool
    reason: str = ""


def verify(
    result: IcpResult,
    initial: ArrayLike,
    min_inlier_ratio: float,
    max_residual: float,
    max_correction: float,
    max_correction_rad: float,
    require_converged: bool = True,
) -> Verdict:
    """Accept a registration as an edge only if it is well supported and plausible.

    Args:
        result: the ICP outcome.
        initial: the first guess it started from (the current estimate of ``T_target_source``).
        min_inlier_ratio: minimum fraction of source points paired at the end.
        max_residual: maximum RMS residual (m).
        max_correction, max_correction_rad: the result may differ from ``initial`` by at most
            this much translation (m) and rotation (rad).
        require_converged: reject a result that hit the iteration cap (an ICP whose inlier set
            keeps switching between two near-equal solutions never meets the tolerance, which
            is harmless for tracking, not for a loop closure).
    """
    if not np.isfinite(result.residual) or result.inlier_ratio < min_inlier_ratio:
        return Verdict(False, "overlap")
    if result.residual > max_residual:
        return Verdict(False, "residual")
    if require_converged and not result.converged:
        return Verdict(False, "diverged")
    d = between(np.asarray(initial, dtype=np.float64), result.pose)
    if float(np.hypot(d[0], d[1])) > max_correction or abs(float(wrap_angle(d[2]))) > max_correction_rad:
        return Verdict(False, "inconsistent")
    return Verdict(True)
