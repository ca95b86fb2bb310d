"""Ray casting in the truth grid against a brute-force 1 mm ray march."""

from __future__ import annotations

import numpy as np

from slam2d.maps.grid import GridSpec
from slam2d.sim.lidar import cast_rays, cast_rays_batch


def _march(
    occ: np.ndarray, spec: GridSpec, pose: np.ndarray, angles: np.ndarray, max_range: float
) -> np.ndarray:
    """Reference: sample every beam at 1 mm steps; first sample inside an occupied cell (inf if none)."""
    t = np.arange(0.0, max_range, 0.001)
    a = pose[2] + angles
    x = pose[0] + np.cos(a)[:, None] * t
    y = pose[1] + np.sin(a)[:, None] * t
    ix = np.floor((x - spec.origin_x) / spec.resolution).astype(np.int64)
    iy = np.floor((y - spec.origin_y) / spec.resolution).astype(np.int64)
    inside = (ix >= 0) & (ix < spec.width) & (iy >= 0) & (iy < spec.height)
    hit = np.zeros_like(inside)
    hit[inside] = occ[iy[inside], ix[inside]]
    first = np.argmax(hit, axis=1)
    return np.where(hit.any(axis=1), t[first], np.inf)


def _in_occupied(occ: np.ndarray, spec: GridSpec, xy: np.ndarray) -> np.ndarray:
    c = spec.world_to_cell(xy)
    ok = spec.contains(c)
    out = np.zeros(len(xy), dtype=bool)
    out[ok] = occ[c[ok, 1], c[ok, 0]]
    return out


def test_matches_brute_force_march() -> None:
    rng = np.random.default_rng(1)
    spec = GridSpec(0.1, -1.3, 0.7, 40, 30)
    occ = rng.random(spec.shape) < 0.08
    angles = rng.uniform(-np.pi, np.pi, 300)
    n_bad = 0
    n = 0
    for _ in range(6):
        pose = np.array([rng.uniform(-1.3, 2.7), rng.uniform(0.7, 3.7), rng.uniform(-np.pi, np.pi)])
        pose[:2] = spec.cell_to_world(spec.world_to_cell(pose[:2]))  # a cell centre ...
        c = spec.world_to_cell(pose[:2])
        occ_p = occ.copy()
        occ_p[c[1], c[0]] = False  # ... that is free
        got = cast_rays(occ_p, spec, pose, angles, 3.0)
        ref = _march(occ_p, spec, pose, angles, 3.0)
        assert np.all(np.isinf(ref[np.isinf(got)]))  # the exact cast never misses a hit
        fin = np.isfinite(got)
        with np.errstate(invalid="ignore"):
            close = np.abs(got - ref) <= 0.002
        # a 1 mm march can step over a corner clip shorter than 1 mm; the exact cast is then earlier
        # and its end point must still lie in an occupied cell
        bad = fin & ~close
        assert np.all(got[bad] < ref[bad])
        a = pose[2] + angles[bad]
        r = got[bad] + 1e-7
        pts = np.stack([pose[0] + r * np.cos(a), pose[1] + r * np.sin(a)], axis=-1)
        assert np.all(_in_occupied(occ_p, spec, pts))
        n_bad += int(bad.sum())
        n += int(fin.sum())
    assert n > 1000
    assert n_bad <= 0.02 * n


def test_no_hit_is_inf_and_outside_origin() -> None:
    spec = GridSpec(0.05, 0.0, 0.0, 100, 100)
    occ = np.zeros(spec.shape, dtype=bool)
    r = cast_rays(occ, spec, np.array([2.5, 2.5, 0.0]), np.linspace(-np.pi, np.pi, 16), 10.0)
    assert np.all(np.isinf(r))
    occ[:, 60] = True  # wall at x in [3.0, 3.05)
    r = cast_rays(occ, spec, np.array([-1.0, 2.5, 0.0]), np.array([0.0, np.pi]), 10.0)
    assert abs(r[0] - 4.0) < 1e-9 and np.isinf(r[1])
    r = cast_rays(occ, spec, np.array([2.0, 2.5, 0.0]), np.array([0.0]), 0.99)
    assert np.isinf(r[0])  # beyond max_range


def test_axis_aligned_exact() -> None:
    spec = GridSpec(0.05, 0.0, 0.0, 100, 100)
    occ = np.zeros(spec.shape, dtype=bool)
    occ[70, :] = True  # wall at y in [3.5, 3.55)
    pose = np.array([1.234, 1.0, 0.0])
    r = cast_rays(occ, spec, pose, np.array([np.pi / 2, np.pi / 4]), 10.0)
    np.testing.assert_allclose(r, [2.5, 2.5 * np.sqrt(2.0)], atol=1e-9)


def test_batch_equals_single() -> None:
    rng = np.random.default_rng(3)
    spec = GridSpec(0.05, 0.0, 0.0, 80, 60)
    occ = rng.random(spec.shape) < 0.05
    poses = np.column_stack([rng.uniform(0, 4, 7), rng.uniform(0, 3, 7), rng.uniform(-3, 3, 7)])
    angles = np.linspace(-2, 2, 33)
    batch = cast_rays_batch(occ, spec, poses, angles, 5.0)
    for k in range(7):
        np.testing.assert_array_equal(batch[k], cast_rays(occ, spec, poses[k], angles, 5.0))
