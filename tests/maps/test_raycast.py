"""Bresenham ray casting and the log-odds beam update against plain-Python references."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.maps.raycast import bresenham_cells, integrate_beams


def ref_bresenham(x0: int, y0: int, x1: int, y1: int) -> list[tuple[int, int]]:
    """Textbook all-octant integer Bresenham (error-term form), both ends included."""
    dx = abs(x1 - x0)
    dy = -abs(y1 - y0)
    sx = 1 if x0 < x1 else -1
    sy = 1 if y0 < y1 else -1
    err = dx + dy
    x, y = x0, y0
    out = [(x, y)]
    while (x, y) != (x1, y1):
        e2 = 2 * err
        if e2 >= dy:
            err += dy
            x += sx
        if e2 <= dx:
            err += dx
            y += sy
        out.append((x, y))
    return out


def _segments(rng: np.random.Generator, n: int) -> list[tuple[int, int, int, int]]:
    segs: list[tuple[int, int, int, int]] = []
    # every octant and axis direction explicitly, plus degenerate ones
    for dx, dy in [(7, 3), (3, 7), (-3, 7), (-7, 3), (-7, -3), (-3, -7), (3, -7), (7, -3)]:
        segs.append((2, -1, 2 + dx, -1 + dy))
    for dx, dy in [(0, 0), (5, 0), (-5, 0), (0, 5), (0, -5), (4, 4), (-4, 4), (-4, -4), (4, -4), (1, 0)]:
        segs.append((-3, 6, -3 + dx, 6 + dy))
    for _ in range(n):
        x0, y0 = rng.integers(-40, 40, 2)
        x1, y1 = rng.integers(-40, 40, 2)
        segs.append((int(x0), int(y0), int(x1), int(y1)))
    return segs


def test_bresenham_matches_reference_and_is_a_valid_line() -> None:
    rng = np.random.default_rng(3)
    for x0, y0, x1, y1 in _segments(rng, 2000):
        cells = bresenham_cells(x0, y0, x1, y1)
        n = max(abs(x1 - x0), abs(y1 - y0)) + 1
        assert cells.shape == (n, 2) and cells.dtype == np.int64
        assert tuple(cells[0]) == (x0, y0) and tuple(cells[-1]) == (x1, y1)
        steps = np.diff(cells, axis=0)
        # 8-connected, monotone: every step moves one cell along the major axis
        assert np.all(np.abs(steps) <= 1)
        if abs(x1 - x0) >= abs(y1 - y0) and n > 1:
            assert np.all(np.abs(steps[:, 0]) == 1)
        elif n > 1:
            assert np.all(np.abs(steps[:, 1]) == 1)
        # every cell centre lies within half a diagonal of the ideal segment
        p = cells.astype(np.float64) - (x0, y0)
        d = np.array([x1 - x0, y1 - y0], dtype=np.float64)
        L = float(np.hypot(*d))
        dist = np.abs(p[:, 0] * d[1] - p[:, 1] * d[0]) / L if L > 0 else np.hypot(p[:, 0], p[:, 1])
        assert np.all(dist <= 0.5 * np.sqrt(2.0) + 1e-12)
        # Bresenham is the closest-cell line: within half a cell of the ideal minor coordinate
        tie = np.zeros(n, dtype=bool)
        if L > 0:
            if abs(d[0]) >= abs(d[1]):
                off = p[:, 1] - p[:, 0] * d[1] / d[0]
            else:
                off = p[:, 0] - p[:, 1] * d[0] / d[1]
            assert np.all(np.abs(off) <= 0.5 + 1e-12)
            tie = np.abs(np.abs(off) - 0.5) < 1e-12
        # identical to the textbook line except where the ideal line passes exactly between two
        # cells (both choices are valid Bresenham lines)
        ref = np.array(ref_bresenham(x0, y0, x1, y1))
        assert len(ref) == n
        differ = np.any(cells != ref, axis=1)
        assert not np.any(differ & ~tie), (x0, y0, x1, y1)


def ref_integrate(
    lo: np.ndarray,
    x0: int,
    y0: int,
    ends: np.ndarray,
    hits: np.ndarray,
    l_free: float,
    l_occ: float,
    l_min: float,
    l_max: float,
    dirty: np.ndarray,
    tile_shift: int,
) -> None:
    """Plain-Python version of the documented update rule (float64 arithmetic, float32 storage)."""
    h, w = lo.shape
    for (x1, y1), hit in zip(ends.tolist(), hits.tolist(), strict=True):
        cells = [tuple(c) for c in bresenham_cells(x0, y0, x1, y1).tolist()]
        if hit:
            cells = cells[:-1]
        for x, y in cells:
            if 0 <= x < w and 0 <= y < h:
                old = float(lo[y, x])
                if old > 0.0:
                    dirty[y >> tile_shift, x >> tile_shift] = True
                lo[y, x] = np.float32(max(old + l_free, l_min))
    for (x1, y1), hit in zip(ends.tolist(), hits.tolist(), strict=True):
        if hit and 0 <= x1 < w and 0 <= y1 < h:
            lo[y1, x1] = np.float32(min(float(lo[y1, x1]) + l_occ, l_max))
            dirty[y1 >> tile_shift, x1 >> tile_shift] = True


@pytest.mark.parametrize("seed", range(12))
def test_integrate_beams_matches_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(5, 40)), int(rng.integers(5, 40))
    shift = 3
    l_free, l_occ, l_min, l_max = -0.4, 0.85, -2.0, 1.5  # tight clamps so clamping happens
    lo = rng.choice([0.0, -0.4, 0.85, 1.3, -1.9, 0.2], size=(h, w)).astype(np.float32)
    ref = lo.copy()
    tshape = ((h + 7) >> shift, (w + 7) >> shift)
    dirty = np.zeros(tshape, dtype=bool)
    dref = np.zeros(tshape, dtype=bool)
    for _scan in range(6):
        x0, y0 = int(rng.integers(-3, w + 3)), int(rng.integers(-3, h + 3))
        m = int(rng.integers(1, 60))
        ends = np.stack([rng.integers(-8, w + 8, m), rng.integers(-8, h + 8, m)], axis=1).astype(np.int64)
        ends[0] = (x0, y0)  # a degenerate zero-length beam
        hits = rng.random(m) < 0.7
        before = ref.copy()
        integrate_beams(lo, x0, y0, ends, hits, l_free, l_occ, l_min, l_max, dirty, shift)
        ref_integrate(ref, x0, y0, ends, hits, l_free, l_occ, l_min, l_max, dref, shift)
        np.testing.assert_array_equal(lo, ref)
        np.testing.assert_array_equal(dirty, dref)
        # every tile in which some cell's positive evidence changed is flagged
        changed = np.maximum(before, 0) != np.maximum(ref, 0)
        ys, xs = np.nonzero(changed)
        assert np.all(dirty[ys >> shift, xs >> shift])
    assert lo.min() >= l_min and lo.max() <= l_max
    assert np.any(lo == np.float32(l_min))


def test_free_before_occupied_and_no_return_semantics() -> None:
    lo = np.zeros((1, 12), dtype=np.float32)
    dirty = np.zeros((1, 1), dtype=bool)
    # beam A ends at x=5 (hit); beam B passes through x=5 to x=10 (hit); beam C no-return to x=3
    ends = np.array([[5, 0], [10, 0], [3, 0]], dtype=np.int64)
    hits = np.array([True, True, False])
    integrate_beams(lo, 0, 0, ends, hits, -0.4, 0.85, -5.0, 5.0, dirty, 5)
    f, o = np.float32(-0.4), np.float32(0.85)
    # x=0..3: passed by all three beams (C includes its end cell 3)
    np.testing.assert_allclose(lo[0, :4], 3 * f, rtol=1e-6)
    np.testing.assert_allclose(lo[0, 4], 2 * f, rtol=1e-6)
    # x=5: free from B, then occupied from A: stays positive (not erased)
    assert lo[0, 5] == pytest.approx(-0.4 + 0.85, abs=1e-6)
    np.testing.assert_allclose(lo[0, 6:10], f, rtol=1e-6)
    assert lo[0, 10] == pytest.approx(o, abs=1e-6)
    assert lo[0, 11] == 0.0
    assert dirty[0, 0]
    for _ in range(20):
        integrate_beams(lo, 0, 0, ends, hits, -0.4, 0.85, -5.0, 5.0, dirty, 5)
    assert lo[0, 10] == np.float32(5.0)  # clamped at l_max
    assert lo[0, 0] == np.float32(-5.0)  # clamped at l_min
    assert lo[0, 5] == np.float32(5.0)  # +0.45 per scan, still clamped


def test_dirty_not_flagged_for_free_updates_of_non_positive_cells() -> None:
    lo = np.full((64, 64), -0.5, dtype=np.float32)
    lo[40, 40] = 1.0  # a positive cell in tile (1, 1)
    dirty = np.zeros((2, 2), dtype=bool)
    miss = np.array([False])
    integrate_beams(lo, 2, 2, np.array([[30, 2]], dtype=np.int64), miss, -0.4, 0.85, -5, 5, dirty, 5)
    assert not dirty.any()
    integrate_beams(lo, 35, 40, np.array([[45, 40]], dtype=np.int64), miss, -0.4, 0.85, -5, 5, dirty, 5)
    assert dirty[1, 1] and not dirty[0, 0]
    assert lo[40, 40] == pytest.approx(0.6)
