"""End-point likelihood, hill climbing and the improved proposal on tiled maps of simulated scans."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from slam2d.config import GridConfig, RBPFConfig
from slam2d.maps.tiled import TiledMaps
from slam2d.matching.likelihood import LogOddsCells, hill_climb, proposal_kernel, propose, scan_likelihood
from slam2d.sim.lidar import cast_rays
from slam2d.sim.worlds import World, office_world

CFG = GridConfig()
# The weight checks below were measured with the likelihood scaled by 0.2: at gain 1 a map written
# at a shifted pose can out-score the true one on these noiseless, cell-edge end points.
RC = RBPFConfig(gain=0.2)
RES = CFG.resolution

FloatArray = NDArray[np.float64]
Scan = tuple[FloatArray, NDArray[np.bool_]]


@pytest.fixture(scope="module")
def world() -> World:
    return office_world(np.random.default_rng(7), resolution=RES)


def random_pose(world: World, rng: np.random.Generator) -> FloatArray:
    iy, ix = np.nonzero(world.free_space)
    k = int(rng.integers(len(ix)))
    xy = world.spec.cell_to_world(np.array([ix[k], iy[k]])) + rng.uniform(-0.02, 0.02, 2)
    return np.array([xy[0], xy[1], rng.uniform(-np.pi, np.pi)])


def simulate(world: World, pose: FloatArray, beams: int = 360, max_range: float = 8.0) -> Scan:
    """Noiseless scan from ``pose``: robot-frame end points of all beams ``(M, 2)`` and the hit mask.

    ``cast_rays`` gives the distance at which a beam *enters* the wall cell; 1 um further puts the
    end point inside that cell, so ``floor`` never picks the free cell in front of it (which would
    shift every mapped wall by half a cell towards +x/+y). No-return beams end at ``max_range``.
    """
    angles = np.linspace(-np.pi, np.pi, beams, endpoint=False)
    r = cast_rays(world.occupied, world.spec, pose, angles, max_range)
    hits = np.isfinite(r)
    rr = np.where(hits, r + 1e-6, max_range)
    return rr[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1), hits


def write(tm: TiledMaps, k: int, scan: Scan, at: FloatArray) -> None:
    """Integrate ``scan`` into particle ``k``'s map as if it was taken from pose ``at``."""
    local, hits = scan
    c, s = np.cos(at[2]), np.sin(at[2])
    ends = at[:2] + local @ np.array([[c, s], [-s, c]])
    tm.integrate(k, at[:2].copy(), ends, hits)


def hit_points(scan: Scan) -> FloatArray:
    return np.ascontiguousarray(scan[0][scan[1]])


def cells(tm: TiledMaps) -> LogOddsCells:
    return LogOddsCells(tm.pool, tm.origin_x, tm.origin_y, RES, RC.occ_threshold)


def score(tm: TiledMaps, k: int, pts: FloatArray, pose: FloatArray) -> tuple[float, float, int]:
    return scan_likelihood(cells(tm), tm.tables[k], pts, pose[0], pose[1], pose[2], RC.sigma)


def new_maps(n: int) -> TiledMaps:
    return TiledMaps(CFG, n, center=(15.0, 10.0), tiles=16)


def test_scan_likelihood_peaks_at_the_true_pose(world: World) -> None:
    rng = np.random.default_rng(11)
    for _ in range(5):
        pose = random_pose(world, rng)
        scan = simulate(world, pose)
        tm = new_maps(1)
        write(tm, 0, scan, pose)
        pts = hit_points(scan)
        m = len(pts)
        assert m > 100
        sc, ll, matched = score(tm, 0, pts, pose)
        assert matched == m  # every end point lies in (or next to) a cell it marked occupied
        assert 0.0 < sc <= m and 0.8 * m < sc  # each point scores at most 1; here nearly 1
        assert ll <= 0.0
        # the GMapping kernel: d^2 to the nearest occupied cell centre is at most half a cell diagonal
        assert -ll <= m * (0.5 * RES) ** 2 / RC.sigma**2 + 1e-9
        d, a = 0.1, np.deg2rad(2.0)
        for delta in ([d, 0, 0], [-d, 0, 0], [0, d, 0], [0, -d, 0], [0, 0, a], [0, 0, -a], [d, d, a]):
            sc_p, ll_p, matched_p = score(tm, 0, pts, pose + np.array(delta))
            assert sc_p < 0.85 * sc and ll_p < ll - 10.0
            assert matched_p <= matched
        # unmapped space costs the capped penalty for every point
        sc0, ll0, m0 = score(new_maps(1), 0, pts, pose)
        assert sc0 == 0.0 and m0 == 0
        assert ll0 == pytest.approx(-m * (1.5 * RES) ** 2 / (2 * RC.sigma**2), rel=1e-12)


def test_hill_climb_recovers_the_true_pose(world: World) -> None:
    rng = np.random.default_rng(5)
    trials = 50
    errs = np.empty((trials, 3))
    start_err = np.empty(trials)
    for i in range(trials):
        pose = random_pose(world, rng)
        scan = simulate(world, pose)
        tm = new_maps(1)
        write(tm, 0, scan, pose)
        pts = hit_points(scan)
        d_xy = rng.uniform(-0.1, 0.1, 2)
        start = pose + np.array([d_xy[0], d_xy[1], np.deg2rad(rng.uniform(-3.0, 3.0))])
        got, sc = hill_climb(
            cells(tm), tm.tables[0], pts, start, RC.sigma, RC.linear_step, RC.angular_step, RC.refinements
        )
        assert sc == pytest.approx(score(tm, 0, pts, got)[0], rel=1e-12)
        assert sc >= score(tm, 0, pts, start)[0]
        errs[i] = got - pose
        start_err[i] = np.hypot(*(start - pose)[:2])
    pos = np.hypot(errs[:, 0], errs[:, 1])
    yaw = np.abs(np.rad2deg(errs[:, 2]))
    ok = (pos <= RES) & (yaw <= 1.0)
    # measured: 50/50 within 1 cell and 1 deg, worst 2.0 cm / 0.17 deg, median 0.7 cm
    assert ok.mean() >= 0.96, (ok.mean(), pos.max(), yaw.max())
    assert np.median(pos) <= 0.015
    assert np.mean(start_err > RES) > 0.5  # the starts were mostly off by more than the tolerance
    # no systematic offset (measured mean error 1.2 mm / 0.2 mm)
    assert np.all(np.abs(errs[:, :2].mean(axis=0)) <= 0.005)


def _propose(
    tm: TiledMaps, pts: FloatArray, predicted: FloatArray, std: list[float]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    return propose(
        cells(tm),
        tm.tables,
        pts,
        predicted,
        np.array(std),
        RC.sigma,
        RC.linear_step,
        RC.angular_step,
        RC.refinements,
        RC.gain,
        proposal_kernel(),
    )


def reference_proposal(
    tm: TiledMaps, k: int, pts: FloatArray, match: FloatArray, predicted: FloatArray, std: list[float]
) -> tuple[FloatArray, FloatArray, float]:
    """Mean, covariance and log-sum of ``gain * loglik + log prior`` over the 27 stencil poses (numpy)."""
    step = np.array([RES, RES, 0.25 * RC.angular_step])
    cand = match + proposal_kernel() * step
    ll = np.array([score(tm, k, pts, c)[1] for c in cand])
    err = cand - predicted
    err[:, 2] = np.arctan2(np.sin(err[:, 2]), np.cos(err[:, 2]))
    logw = RC.gain * ll - 0.5 * np.sum((err / np.array(std)) ** 2, axis=1)
    mx = logw.max()
    w = np.exp(logw - mx)
    w /= w.sum()
    mean = w @ cand
    d = cand - mean
    return mean, (w[:, None] * d).T @ d, float(mx + np.log(np.exp(logw - mx).sum()))


def test_propose_prior_covariance_and_weights(world: World) -> None:
    rng = np.random.default_rng(3)
    kernel = proposal_kernel()
    assert kernel.shape == (27, 3) and set(np.unique(kernel).tolist()) == {-1.0, 0.0, 1.0}
    assert len({tuple(r) for r in kernel.tolist()}) == 27
    for _ in range(4):
        pose = random_pose(world, rng)
        scan = simulate(world, pose)
        pts = hit_points(scan)
        tm = new_maps(2)
        write(tm, 0, scan, pose)
        write(tm, 1, scan, pose + np.array([0.3, -0.25, np.deg2rad(8.0)]))  # a misaligned map
        tm.resample(np.array([0, 0, 1]))  # particles 0, 1: the true map; 2: the shifted one

        # a prior centred at a wrong pose: tight pulls the mean to it, loose leaves it at the match
        wrong = pose + np.array([0.08, -0.06, np.deg2rad(2.0)])
        pred = np.tile(wrong, (3, 1))
        d_mean = {}
        for name, std in (("tight", [0.005, 0.005, 0.002]), ("loose", [1.0, 1.0, 1.0])):
            match, mean, cov, log_eta, frac = _propose(tm, pts, pred, std)
            for k in range(3):
                r_mean, r_cov, r_eta = reference_proposal(tm, k, pts, match[k], pred[k], std)
                np.testing.assert_allclose(mean[k, :2], r_mean[:2], rtol=0, atol=1e-9)
                dth = mean[k, 2] - r_mean[2]
                assert abs(np.arctan2(np.sin(dth), np.cos(dth))) <= 1e-9  # mean yaw is wrapped
                np.testing.assert_allclose(cov[k], r_cov, rtol=1e-6, atol=1e-15)
                assert log_eta[k] == pytest.approx(r_eta, rel=1e-9)
            d_mean[name] = float(np.hypot(*(mean[0] - pose)[:2]))
            assert np.hypot(*(match[0] - pose)[:2]) <= RES  # hill climbing found the true pose
            assert frac[0] == 1.0
            for k in range(3):
                np.testing.assert_array_equal(cov[k], cov[k].T)
                assert np.linalg.eigvalsh(cov[k]).min() >= -1e-15
                # the fitted Gaussian stays inside the 27-pose stencil around the match
                assert np.all(np.abs(mean[k, :2] - match[k, :2]) <= RES + 1e-12)
                assert np.all(np.diag(cov[k])[:2] <= RES**2 + 1e-12)
            if name == "loose":
                # nearly flat prior: mean within a quarter cell of the truth, spread of the likelihood
                assert d_mean[name] <= 0.25 * RES + np.hypot(*(match[0] - pose)[:2])
                # a noiseless scan peaks sharply: the 27-pose fit is ~1e-11 m^2 (the filter floors it)
                assert 0.0 < np.trace(cov[0]) < (0.1 * RES) ** 2
        # measured: tight ~7.3 cm from the truth (2.8 cm from the prior centre), loose ~1-2 cm
        assert d_mean["loose"] < 0.5 * d_mean["tight"], d_mean
        assert d_mean["tight"] > RES

        # weights: same map and prediction -> same log_eta; maps that disagree -> lower
        far = new_maps(1)
        write(far, 0, scan, pose + np.array([1.0, -0.8, np.deg2rad(25.0)]))  # beyond hill climbing's reach
        pred = pose + np.array([0.02, -0.02, np.deg2rad(1.0)])
        for name, std in (("moderate", [0.05, 0.05, 0.05]), ("loose", [1.0, 1.0, 1.0])):
            _, _, _, log_eta, frac = _propose(tm, pts, np.tile(pred, (3, 1)), std)
            _, _, _, log_eta_far, frac_far = _propose(far, pts, pred[None, :], std)
            assert log_eta[0] == log_eta[1] and frac[0] == 1.0
            # measured: the 0.3 m map is re-matched at its offset, the prior then costs 23-46 nats
            if name == "moderate":
                assert log_eta[2] < log_eta[0] - 15.0, log_eta
            # measured: the far map matches <= 11% of the points and loses 57-76 nats
            assert frac_far[0] < 0.2
            assert log_eta_far[0] < log_eta[0] - 40.0, (log_eta, log_eta_far)
