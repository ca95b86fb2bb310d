"""Particle weights, effective sample size and resampling.

Weights are kept as log-weights ``(N,)`` so that products of many likelihoods do not underflow.
Every resampler returns ``(N,)`` int64 ancestor indices and draws only from the given Generator.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def normalize_log_weights(logw: ArrayLike) -> FloatArray:
    """Return normalised weights ``(N,)`` (sum 1) from log-weights, stably (log-sum-exp)."""
    lw = np.asarray(logw, dtype=np.float64)
    m = np.max(lw)
    if not np.isfinite(m):
        return np.full(lw.shape, 1.0 / lw.size)
    w = np.exp(lw - m)
    return w / w.sum()


def softmax(scores: ArrayLike, temperature: float = 1.0) -> FloatArray:
    """Softmax of ``scores / temperature`` ``(N,)`` (the RGB-D particle-filter report's weight update)."""
    return normalize_log_weights(np.asarray(scores, dtype=np.float64) / temperature)


def n_eff(weights: ArrayLike) -> float:
    """Effective number of particles ``1 / sum(w_k^2)`` of normalised weights."""
    w = np.asarray(weights, dtype=np.float64)
    return float(1.0 / np.sum(w * w))


def _select(cumulative: FloatArray, u: FloatArray) -> IntArray:
    idx = np.searchsorted(cumulative, u, side="right")
    return np.minimum(idx, cumulative.size - 1).astype(np.int64)


def _cumulative(weights: ArrayLike) -> FloatArray:
    w = np.asarray(weights, dtype=np.float64)
    c = np.cumsum(w)
    return c / c[-1]


def stratified_resample(weights: ArrayLike, rng: np.random.Generator, n: int | None = None) -> IntArray:
    """Stratified resampling: one independent uniform draw inside each of the N strata [k/N, (k+1)/N)."""
    c = _cumulative(weights)
    m = c.size if n is None else n
    u = (np.arange(m) + rng.random(m)) / m
    return _select(c, u)


def systematic_resample(weights: ArrayLike, rng: np.random.Generator, n: int | None = None) -> IntArray:
    """Systematic (low-variance) resampling: one uniform offset shared by all strata."""
    c = _cumulative(weights)
    m = c.size if n is None else n
    u = (np.arange(m) + rng.random()) / m
    return _select(c, u)


def multinomial_resample(weights: ArrayLike, rng: np.random.Generator, n: int | None = None) -> IntArray:
    """Multinomial resampling: N independent draws with replacement (importance resampling)."""
    c = _cumulative(weights)
    m = c.size if n is None else n
    return _select(c, np.sort(rng.random(m)))


RESAMPLERS: dict[str, Callable[[ArrayLike, np.random.Generator, int | None], IntArray]] = {
    "stratified": stratified_resample,
    "systematic": systematic_resample,
    "multinomial": multinomial_resample,
}


def resample(method: str, weights: ArrayLike, rng: np.random.Generator, n: int | None = None) -> IntArray:
    """Resample with the named method (``stratified``, ``systematic`` or ``multinomial``)."""
    try:
        fn = RESAMPLERS[method]
    except KeyError:
        raise ValueError(f"unknown resampler '{method}' (choose from {sorted(RESAMPLERS)})") from None
    return fn(weights, rng, n)
