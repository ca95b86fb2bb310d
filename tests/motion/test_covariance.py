"""Error propagation (seed 004 appendix B) against Monte Carlo."""

from __future__ import annotations

import numpy as np

from slam2d import geometry
from slam2d.motion.covariance import RelativePoseAccumulator, compound, differential_drive_step


def _mc_cov(samples: np.ndarray, mean: np.ndarray) -> np.ndarray:
    d = samples - mean
    d[:, 2] = geometry.wrap_angle(d[:, 2])
    return d.T @ d / samples.shape[0]


def test_compound_matches_monte_carlo() -> None:
    rng = np.random.default_rng(0)
    a = np.array([1.0, -0.5, 0.7])
    b = np.array([0.8, 0.3, -0.4])
    ca = np.diag([0.01, 0.02, 0.003]) ** 2
    cb = np.diag([0.03, 0.01, 0.01]) ** 2
    mean, cov = compound(a, ca, b, cb)
    n = 200_000
    sa = a + rng.standard_normal((n, 3)) @ np.sqrt(ca)
    sb = b + rng.standard_normal((n, 3)) @ np.sqrt(cb)
    out = geometry.compose(sa, sb)
    np.testing.assert_allclose(mean, geometry.compose(a, b))
    emp = _mc_cov(out, mean)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), np.sqrt(np.diag(emp)), rtol=0.03)
    assert abs(cov[0, 2] - emp[0, 2]) < 0.05 * np.sqrt(cov[0, 0] * cov[2, 2])


def test_differential_drive_matches_monte_carlo() -> None:
    rng = np.random.default_rng(1)
    pose = np.array([0.0, 0.0, 0.3])
    cov = np.zeros((3, 3))
    b, kr, kl = 0.33, 1e-3, 2e-3
    steps = [(0.1, 0.08), (0.12, 0.12), (0.05, 0.1)] * 5
    for dr, dl in steps:
        pose, cov = differential_drive_step(pose, cov, dr, dl, b, kr, kl)
    n = 100_000
    sp = np.tile(np.array([0.0, 0.0, 0.3]), (n, 1))
    for dr, dl in steps:
        r = dr + rng.standard_normal(n) * np.sqrt(kr * abs(dr))
        left = dl + rng.standard_normal(n) * np.sqrt(kl * abs(dl))
        ds = 0.5 * (r + left)
        dth = (r - left) / b
        h = sp[:, 2] + 0.5 * dth
        sp = sp + np.column_stack([ds * np.cos(h), ds * np.sin(h), dth])
    emp = _mc_cov(sp, sp.mean(axis=0))
    # First-order propagation: within 10 % of the sampled spread on every axis.
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), np.sqrt(np.diag(emp)), rtol=0.1)
    np.testing.assert_allclose(pose[:2], sp.mean(axis=0)[:2], atol=0.03)  # first-order mean


def test_accumulator_grows_with_distance_and_is_full_rank() -> None:
    acc = RelativePoseAccumulator((0.2, 0.005, 0.01, 0.005), (0.002, 0.001))
    odo = [np.array([0.05 * k, 0.0, 0.0]) for k in range(21)]
    sig = []
    for k in range(1, 21):
        acc.add(odo[k - 1], odo[k])
        sig.append(np.sqrt(acc.cov[0, 0]))
    np.testing.assert_allclose(acc.pose, [1.0, 0.0, 0.0], atol=1e-12)
    assert np.all(np.diff(sig) > 0)
    assert np.linalg.eigvalsh(acc.cov).min() > 0  # a straight run is still full rank
    acc.reset()
    assert np.all(acc.cov == 0) and np.all(acc.pose == 0)
