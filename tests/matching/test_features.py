"""Line extraction from multiscan point sequences, checked against known lines."""

from __future__ import annotations

import numpy as np

from slam2d.matching.features import fit_lines, segment_sequences


def _wall_points(rng: np.random.Generator, noise: float) -> tuple[np.ndarray, np.ndarray]:
    """One beam trace along an L-shaped corner: y = 1 for x in [0, 2], then x = 2 for y in [1, 3]."""
    t = np.linspace(0.0, 2.0, 40)
    a = np.stack([t, np.ones_like(t)], axis=1)
    b = np.stack([np.full_like(t, 2.0), 1.0 + t], axis=1)[1:]
    pts = np.vstack([a, b])
    return pts + noise * rng.standard_normal(pts.shape), np.ones(pts.shape[0], dtype=bool)


def test_split_finds_both_walls_and_tls_recovers_them() -> None:
    rng = np.random.default_rng(0)
    pts, valid = _wall_points(rng, 0.005)
    seg = segment_sequences(pts[None], valid, np.array([0, pts.shape[0]]), 0.05, 0.5, 5, 0.3)
    n_seg = int(seg.max()) + 1
    assert n_seg == 2
    fit = fit_lines(pts[None], seg, n_seg, 0.005, 1000)
    order = np.argsort(fit.params[:, 1])
    r, a = fit.params[order].T
    # truth: y = 1 -> (r=1, alpha=pi/2); x = 2 -> (r=2, alpha=0)
    np.testing.assert_allclose(r, [2.0, 1.0], atol=0.01)
    np.testing.assert_allclose(a, [0.0, np.pi / 2], atol=0.01)
    assert np.all(fit.rms < 0.01)


def test_line_covariance_matches_monte_carlo() -> None:
    """The TLS covariance of (r, alpha) matches the spread over many noisy draws (within 25 %)."""
    rng = np.random.default_rng(1)
    t = np.linspace(-1.0, 3.0, 30)  # a wall y = 2 - 0.3 x seen off-centre (r-alpha correlated)
    base = np.stack([t, 2.0 - 0.3 * t], axis=1)
    noise = 0.01
    draws = base[None] + noise * rng.standard_normal((400, *base.shape))
    seg = np.zeros((400, base.shape[0]), dtype=np.int64)
    fit = fit_lines(draws, seg, 1, noise, 1000)
    emp = np.cov(fit.params.T)
    pred = fit.covs.mean(axis=0)
    np.testing.assert_allclose(np.sqrt(np.diag(emp)), np.sqrt(np.diag(pred)), rtol=0.25)
    assert np.sign(emp[0, 1]) == np.sign(pred[0, 1])
    true_alpha = np.arctan2(1.0, 0.3)
    assert abs(fit.params[:, 1].mean() - true_alpha) < 3 * np.sqrt(pred[1, 1] / 400) + 1e-4


def test_gaps_split_and_short_runs_are_dropped() -> None:
    """Two collinear pieces 1 m apart are separate segments; a 4-point run gives none."""
    x = np.concatenate([np.linspace(0, 1, 20), np.linspace(2, 3, 20), [5.0, 5.05, 5.1, 5.15]])
    pts = np.stack([x, np.zeros_like(x)], axis=1)
    valid = np.ones(x.size, dtype=bool)
    valid[5] = False
    seg = segment_sequences(pts[None], valid, np.array([0, x.size]), 0.05, 0.5, 8, 0.3)[0]
    assert seg[:20][valid[:20]].tolist() == [0] * 19 and seg[5] == -1
    assert np.all(seg[20:40] == 1)
    assert np.all(seg[40:] == -1)
