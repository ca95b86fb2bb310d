"""KLD-sampling (Fox 2003, "Adapting the sample size in particle filters through KLD-sampling").

The pose space is cut into bins (``bin_xy`` m x ``bin_xy`` m x ``bin_yaw`` rad). With ``k``
bins holding at least one particle, ``n = (k-1)/(2 err) * (1 - 2/(9(k-1)) + sqrt(2/(9(k-1))) z)³``
particles bound the KL divergence between the sample-based and the true posterior by ``err``
with probability ``1 - delta`` (``z`` the upper ``1 - delta`` standard-normal quantile; the
Wilson-Hilferty approximation of the chi-square quantile).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.geometry import wrap_angle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["bin_keys", "kld_bound", "kld_sample_size"]

_OFF = 1 << 20


def kld_bound(k: ArrayLike, err: float, z: float) -> FloatArray:
    """The particle count ``(…)`` KLD-sampling asks for with ``k`` occupied bins (1 for ``k <= 1``)."""
    kk = np.asarray(k, dtype=np.float64)
    km1 = np.maximum(kk - 1.0, 1.0)
    b = 2.0 / (9.0 * km1)
    n = km1 / (2.0 * err) * (1.0 - b + np.sqrt(b) * z) ** 3
    return np.where(kk <= 1.0, 1.0, n)


def bin_keys(poses: ArrayLike, bin_xy: float, bin_yaw: float) -> IntArray:
    """One int64 key per pose ``(N, 3)`` naming its bin (``bin_xy`` m, ``bin_yaw`` rad); ``(N,)``."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    ix = np.floor(p[:, 0] / bin_xy).astype(np.int64) + _OFF
    iy = np.floor(p[:, 1] / bin_xy).astype(np.int64) + _OFF
    it = np.floor((wrap_angle(p[:, 2]) + np.pi) / bin_yaw).astype(np.int64)
    return (np.clip(ix, 0, 2 * _OFF) << 42) | (np.clip(iy, 0, 2 * _OFF) << 21) | it


def kld_sample_size(keys: IntArray, err: float, z: float, n_min: int, n_max: int) -> int:
    """How many of the particles drawn in the order of ``keys`` ``(M,)`` (their bins) KLD-sampling
    keeps: the first ``n`` with ``n >= kld_bound(bins among the first n)``, within
    ``[n_min, min(n_max, M)]`` (AMCL's sequential rule, vectorised)."""
    m = int(keys.shape[0])
    if m == 0:
        return 0
    _, first = np.unique(keys, return_index=True)
    new = np.zeros(m, dtype=np.int64)
    new[first] = 1
    k = np.cumsum(new)
    n = np.arange(1, m + 1)
    ok = np.flatnonzero((n >= kld_bound(k, err, z)) & (n >= n_min))
    size = int(n[ok[0]]) if ok.size else m
    return int(min(max(size, min(n_min, m)), n_max, m))
