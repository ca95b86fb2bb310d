"""Low-variance (systematic) resampling (Probabilistic Robotics, Table 4.4) and the effective
sample size that decides when to resample (selective resampling)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["effective_sample_size", "low_variance_indices", "normalized"]


def normalized(log_w: FloatArray) -> FloatArray:
    """Weights ``(N,)`` summing to 1 from log-weights ``(N,)`` (any offset)."""
    w = np.exp(log_w - np.max(log_w))
    return w / w.sum()


def effective_sample_size(w: FloatArray) -> float:
    """``1 / sum(w²)`` of normalised weights ``(N,)``: N for uniform weights, 1 for one particle."""
    return float(1.0 / np.sum(np.square(w)))


def low_variance_indices(rng: np.random.Generator, w: FloatArray, n: int) -> NDArray[np.intp]:
    """``n`` particle indices drawn from normalised weights ``w`` ``(N,)`` with one random offset
    ``u ~ U[0, 1/n)`` and the comb ``u + i/n``; a particle of weight ``w_j`` is drawn
    ``floor(n w_j)`` or ``ceil(n w_j)`` times. Returns ``(n,)`` in ascending order."""
    c = np.cumsum(w)
    c[-1] = 1.0
    comb = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(c, comb, side="right"), w.shape[0] - 1)
