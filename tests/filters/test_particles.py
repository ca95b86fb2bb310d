"""Resamplers (statistical, seeded), effective sample size and log-weight normalisation."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.filters.particles import RESAMPLERS, n_eff, normalize_log_weights, resample, softmax

N = 50
TRIALS = 4000
METHODS = ["stratified", "systematic", "multinomial"]


def _weights() -> np.ndarray:
    rng = np.random.default_rng(42)
    w = rng.dirichlet(np.full(N, 0.7))
    w[3] = 0.0  # a particle with zero weight is never drawn
    return w / w.sum()


def _counts(method: str, w: np.ndarray, seed: int = 0, trials: int = TRIALS) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = np.empty((trials, w.size), dtype=np.int64)
    for t in range(trials):
        idx = resample(method, w, rng)
        assert idx.shape == (w.size,) and idx.dtype == np.int64
        out[t] = np.bincount(idx, minlength=w.size)
    return out


@pytest.fixture(scope="module")
def counts() -> dict[str, np.ndarray]:
    w = _weights()
    return {m: _counts(m, w, seed=i) for i, m in enumerate(METHODS)}


@pytest.mark.parametrize("method", METHODS)
def test_mean_counts_unbiased(method: str, counts: dict[str, np.ndarray]) -> None:
    w = _weights()
    c = counts[method]
    assert np.all(c.sum(axis=1) == N)
    assert np.all(c[:, 3] == 0)
    mean = c.mean(axis=0)
    expected = N * w
    # multinomial variance bounds every method's count variance
    se = np.sqrt(N * w * (1.0 - w) / TRIALS)
    ok = w > 0
    z = (mean[ok] - expected[ok]) / se[ok]
    assert np.max(np.abs(z)) < 4.5, np.max(np.abs(z))
    # chi-square on the pooled draws: for N*TRIALS draws, sum (O-E)^2/E ~ chi2(df)
    if method == "multinomial":
        obs = c.sum(axis=0)[ok]
        exp_ = expected[ok] * TRIALS
        chi2 = float(np.sum((obs - exp_) ** 2 / exp_))
        df = int(ok.sum()) - 1
        assert chi2 < df + 5.0 * np.sqrt(2.0 * df), chi2


def test_low_variance_resamplers_beat_multinomial(counts: dict[str, np.ndarray]) -> None:
    w = _weights()
    var = {m: float(counts[m].var(axis=0).sum()) for m in METHODS}
    expected_multi = float(np.sum(N * w * (1.0 - w)))
    assert var["multinomial"] == pytest.approx(expected_multi, rel=0.1)
    assert var["systematic"] < 0.5 * var["multinomial"], var
    assert var["stratified"] < 0.5 * var["multinomial"], var
    # per index, systematic never exceeds the Bernoulli bound 1/4
    assert np.all(counts["systematic"].var(axis=0) <= 0.25 + 1e-9)


def test_systematic_counts_are_floor_or_ceil(counts: dict[str, np.ndarray]) -> None:
    nw = N * _weights()
    c = counts["systematic"]
    assert np.all((c == np.floor(nw)) | (c == np.ceil(nw)))


def test_stratified_counts_stay_within_one_of_floor_ceil(counts: dict[str, np.ndarray]) -> None:
    nw = N * _weights()
    c = counts["stratified"]
    assert np.all(c >= np.floor(nw) - 1) and np.all(c <= np.ceil(nw) + 1)
    # multinomial does not have this property with these weights
    m = counts["multinomial"]
    assert np.any((m < np.floor(nw) - 1) | (m > np.ceil(nw) + 1))


@pytest.mark.parametrize("method", METHODS)
def test_degenerate_and_uniform_weights(method: str) -> None:
    rng = np.random.default_rng(1)
    w = np.zeros(20)
    w[7] = 1.0
    assert np.all(resample(method, w, rng) == 7)
    u = np.full(20, 1.0 / 20)
    if method != "multinomial":
        np.testing.assert_array_equal(np.sort(resample(method, u, rng)), np.arange(20))
    # unnormalised weights are accepted; n draws other than N
    idx = resample(method, np.array([2.0, 6.0]), rng, 4000)
    assert idx.shape == (4000,)
    assert np.mean(idx == 1) == pytest.approx(0.75, abs=0.03)


@pytest.mark.parametrize("method", METHODS)
def test_determinism(method: str) -> None:
    w = _weights()
    a = resample(method, w, np.random.default_rng(9))
    b = resample(method, w, np.random.default_rng(9))
    c = resample(method, w, np.random.default_rng(10))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert RESAMPLERS[method](w, np.random.default_rng(9), None).tolist() == a.tolist()


def test_unknown_resampler() -> None:
    with pytest.raises(ValueError, match="unknown resampler 'residual'"):
        resample("residual", np.ones(3) / 3, np.random.default_rng(0))


def test_n_eff() -> None:
    assert n_eff(np.full(37, 1.0 / 37)) == pytest.approx(37.0)
    d = np.zeros(37)
    d[5] = 1.0
    assert n_eff(d) == pytest.approx(1.0)
    assert n_eff(np.array([0.5, 0.5, 0.0, 0.0])) == pytest.approx(2.0)


def test_normalize_log_weights() -> None:
    rng = np.random.default_rng(0)
    lw = rng.normal(0.0, 3.0, 25)
    w = normalize_log_weights(lw)
    ref = np.exp(lw) / np.exp(lw).sum()
    np.testing.assert_allclose(w, ref, rtol=1e-12)
    assert w.sum() == pytest.approx(1.0, abs=1e-15)
    for c in (-1e4, 1e4, 123.456):
        np.testing.assert_allclose(normalize_log_weights(lw + c), w, rtol=1e-9, atol=1e-300)
    # log-weights far below exp's range: still finite and exact
    big = np.array([-1e4, -1e4 - 1.0, -1e4 - 2.0, -2e4])
    wb = normalize_log_weights(big)
    assert np.all(np.isfinite(wb))
    e = np.exp([0.0, -1.0, -2.0])
    np.testing.assert_allclose(wb[:3], e / e.sum(), rtol=1e-12)
    assert wb[3] == 0.0
    # all -inf (every particle impossible): uniform rather than NaN
    np.testing.assert_allclose(normalize_log_weights(np.full(4, -np.inf)), 0.25)


def test_softmax_temperature() -> None:
    s = np.array([10.0, 20.0, 30.0])
    np.testing.assert_allclose(softmax(s, 10.0), np.exp([0.0, 1.0, 2.0]) / np.exp([0.0, 1.0, 2.0]).sum())
    assert softmax(s, 1e-3)[2] == pytest.approx(1.0)
