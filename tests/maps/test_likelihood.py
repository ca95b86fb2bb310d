"""Tile-wise smoothed evidence field against a brute-force max-convolution over the whole grid."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.config import GridConfig
from slam2d.kernels import SCORE_TILE_SHIFT
from slam2d.maps.likelihood import kernel_weights, refresh_tiles, tiles_shape
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.maps.raycast import integrate_beams


def brute_score(lo: np.ndarray, weights: np.ndarray, l_max: float) -> np.ndarray:
    """``max_n evidence(n) * w(c - n)`` with ``evidence = clip(l, 0, l_max) / l_max``, zero outside."""
    h, w = lo.shape
    r = weights.shape[0] // 2
    ev = np.minimum(np.maximum(lo.astype(np.float64), 0.0) * (1.0 / l_max), 1.0)
    pad = np.zeros((h + 2 * r, w + 2 * r))
    pad[r : r + h, r : r + w] = ev
    out = np.zeros((h, w))
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            shifted = pad[r + dy : r + dy + h, r + dx : r + dx + w]
            out = np.maximum(out, shifted * float(weights[dy + r, dx + r]))
    return out.astype(np.float32)


def test_kernel_weights() -> None:
    w = kernel_weights(2, 1.0)
    assert w.shape == (5, 5) and w[2, 2] == 1.0
    assert w[2, 3] == pytest.approx(np.exp(-0.5), rel=1e-6)
    assert w[0, 0] == pytest.approx(np.exp(-4.0), rel=1e-6)
    np.testing.assert_array_equal(w, w.T)


@pytest.mark.parametrize(("radius", "sigma", "seed"), [(2, 1.0, 0), (3, 1.5, 1), (0, 1.0, 2), (8, 3.0, 3)])
def test_refresh_tiles_matches_brute_force_after_updates(radius: int, sigma: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = 100, 131  # partial edge tiles on both axes
    l_max = 3.0
    lo = np.zeros((h, w), dtype=np.float32)
    weights = kernel_weights(radius, sigma)
    score = np.zeros((h, w), dtype=np.float32)
    dirty = np.ones(tiles_shape((h, w)), dtype=bool)
    assert dirty.shape == (4, 5)
    n = refresh_tiles(lo, score, dirty, weights, l_max)
    assert n == 20 and not dirty.any()
    for step in range(8):
        x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
        m = int(rng.integers(1, 40))
        # some short beams (local changes), some long ones
        span = 10 if step % 2 else 200
        ex = np.clip(x0 + rng.integers(-span, span, m), -5, w + 5)
        ey = np.clip(y0 + rng.integers(-span, span, m), -5, h + 5)
        ends = np.stack([ex, ey], axis=1).astype(np.int64)
        hits = rng.random(m) < 0.8
        integrate_beams(lo, x0, y0, ends, hits, -0.4, 0.85, -2.0, l_max, dirty, SCORE_TILE_SHIFT)
        refresh_tiles(lo, score, dirty, weights, l_max)
        assert not dirty.any()
        np.testing.assert_allclose(score, brute_score(lo, weights, l_max), rtol=1e-6, atol=1e-7)
    assert score.max() > 0.2 and (score == 0).mean() > 0.3


def test_refresh_only_touches_dirty_tiles_and_halo() -> None:
    h, w = 160, 160  # 5 x 5 tiles
    lo = np.zeros((h, w), dtype=np.float32)
    score = np.full((h, w), -1.0, dtype=np.float32)  # sentinel: untouched cells keep it
    dirty = np.zeros((5, 5), dtype=bool)
    dirty[2, 2] = True
    n = refresh_tiles(lo, score, dirty, kernel_weights(2, 1.0), 5.0)
    assert n == 9
    assert np.all(score[32:128, 32:128] == 0.0)
    assert np.all(score[:32] == -1.0) and np.all(score[128:] == -1.0)
    assert np.all(score[:, :32] == -1.0) and np.all(score[:, 128:] == -1.0)


def test_grid_score_consistent_after_growth() -> None:
    cfg = GridConfig(chunk_cells=32, score_radius_cells=3, score_sigma_cells=1.2)
    grid = OccupancyGrid(cfg, center=(0.0, 0.0))
    rng = np.random.default_rng(5)
    weights = kernel_weights(cfg.score_radius_cells, cfg.score_sigma_cells)
    for k in range(10):
        origin = rng.uniform(-1.0, 1.0, 2) + np.array([0.4 * k, -0.3 * k])
        ang = rng.uniform(-np.pi, np.pi, 60)
        rr = rng.uniform(0.2, 3.0 + 0.5 * k, 60)
        ends = origin + np.stack([rr * np.cos(ang), rr * np.sin(ang)], axis=1)
        grid.integrate(origin, ends, rng.random(60) < 0.9)
        if k in (0, 4, 9):
            # read the field only now and then, so several updates (and growths) accumulate
            np.testing.assert_allclose(grid.score, brute_score(grid.logodds, weights, cfg.l_max), atol=1e-7)
    assert grid.spec.width > 32 or grid.spec.height > 32
    np.testing.assert_allclose(grid.score, brute_score(grid.logodds, weights, cfg.l_max), atol=1e-7)
    assert grid.score.shape == grid.logodds.shape
    # growth again, then an update far from the previous map: the whole field is still right
    grid.integrate(np.array([10.0, 10.0]), np.array([[11.0, 10.5], [9.0, 12.0]]), np.array([True, True]))
    np.testing.assert_allclose(grid.score, brute_score(grid.logodds, weights, cfg.l_max), atol=1e-7)
