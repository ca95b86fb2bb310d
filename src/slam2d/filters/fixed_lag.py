"""Fixed-lag moves of the recent trajectory of every particle (Beevers and Huang, "improving consistency").

Most particle filters never revisit a pose once sampled. Two cheap ways of using the newest
odometry and measurements to improve the last ``L`` multiscans' poses of each particle:

* **Fixed-lag roughening** (``roughening``): Metropolis-Hastings moves on the lag block with a
  Gaussian random-walk proposal (roughening noise shaped by the target's curvature), targeting
  the block's posterior given the previous pose, the recent odometry and the recent line
  measurements. The target is left
  invariant, so the weights are unchanged.
* **Block proposal** (``block``): redraw the lag block from a Gaussian approximation of that same
  joint posterior (one Gauss-Newton step from the current block, covariance ``(J^T J)^-1``) and
  weight by the ratio of the Laplace estimates of the block target's integral now and over the
  previous block (Doucet, Briers & Senecal's block sampling with the optimal backward kernel,
  approximated; with ``L = 1`` this is the FastSLAM 2.0 proposal and weight).

The block is parametrised by the relative poses ``delta_j = between(K_{j-1}, K_j)`` between the
*keyframes* (each multiscan's last pose; ``K_0``, the pose before the lag, stays fixed). The poses
inside a multiscan follow their keyframes: a move applies to each pose the world-frame correction
interpolated (SE(2) geodesic) between the corrections of the multiscan's first and last keyframe.

The target, per particle: ``sum_j log N(delta_j - u_j; 0, Sigma_j)`` (the odometry between the
keyframes and its propagated covariance) plus, for every line extracted from a lag multiscan,
the log-likelihood of the line refitted under the moved trajectory against the landmark it was
associated with (the current landmark estimates; they are not re-estimated after a move).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.maps.landmarks import LandmarkMaps, predict_measurement
from slam2d.matching.features import LineFit, fit_lines

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "LagMultiscan",
    "LagWindow",
    "block_normaliser",
    "block_proposal",
    "bridge_noise",
    "lag_log_target",
    "roughen",
]


@dataclass(eq=False)
class LagMultiscan:
    """What a fixed-lag move needs of one multiscan.

    Attributes:
        anchor: trajectory index of the pose before the multiscan (the previous keyframe).
        start, stop: trajectory indices ``[start, stop)`` of the multiscan's scans; the keyframe
            is ``stop - 1``.
        points: ``(P, 2)`` beam end points in the robot frame of their scan (m), sequence order.
        step: ``(P,)`` trajectory index of each point's scan.
        seg: ``(N, P)`` segment id of each point per particle (-1: none).
        assoc: ``(N, S)`` landmark index of each particle's segment (-1: none).
        odom_delta: ``(3,)`` odometry relative pose from anchor to keyframe (m, rad).
        odom_chol: ``(3, 3)`` lower Cholesky factor of its covariance.
    """

    anchor: int
    start: int
    stop: int
    points: FloatArray
    step: IntArray
    seg: IntArray
    assoc: IntArray
    odom_delta: FloatArray
    odom_chol: FloatArray

    @property
    def odom_cov(self) -> FloatArray:
        return np.asarray(self.odom_chol @ self.odom_chol.T, dtype=np.float64)

    def take(self, idx: IntArray) -> LagMultiscan:
        return LagMultiscan(
            self.anchor,
            self.start,
            self.stop,
            self.points,
            self.step,
            self.seg[idx],
            self.assoc[idx],
            self.odom_delta,
            self.odom_chol,
        )


class LagWindow:
    """The last ``lag`` multiscans (oldest first)."""

    def __init__(self, lag: int) -> None:
        self.items: deque[LagMultiscan] = deque(maxlen=lag)

    def __len__(self) -> int:
        return len(self.items)

    def push(self, item: LagMultiscan) -> None:
        self.items.append(item)

    def take(self, idx: IntArray) -> None:
        """Reindex the per-particle data after resampling."""
        for k in range(len(self.items)):
            self.items[k] = self.items[k].take(idx)


@dataclass(frozen=True)
class LineModel:
    """Line-fit settings shared by extraction and the lag target (see :mod:`slam2d.matching.features`)."""

    sigma_floor: float
    max_points_info: int
    alpha_floor: float
    bridge: bool = True


def keyframe_deltas(traj: FloatArray, window: LagWindow) -> FloatArray:
    """``(N, L, 3)`` relative poses between consecutive keyframes of the lag block."""
    out = []
    for it in window.items:
        out.append(geometry.between(traj[:, it.anchor], traj[:, it.stop - 1]))
    return np.stack(out, axis=1)


def moved_poses(traj: FloatArray, window: LagWindow, deltas: FloatArray) -> list[FloatArray]:
    """Poses ``(N, stop - anchor, 3)`` of every lag multiscan (anchor first) after setting the
    keyframe relative poses to ``deltas (N, L, 3)``; the intermediate poses follow their keyframes."""
    first = window.items[0]
    k_prev_new = traj[:, first.anchor]
    d_prev = np.zeros_like(k_prev_new)
    out = []
    for j, it in enumerate(window.items):
        k_old = traj[:, it.stop - 1]
        k_new = geometry.compose(k_prev_new, deltas[:, j])
        d_new = geometry.compose(k_new, geometry.inverse(k_old))
        seg = traj[:, it.anchor : it.stop]
        n = seg.shape[1]
        f = np.arange(n, dtype=np.float64) / max(n - 1, 1)
        d = geometry.interpolate(d_prev[:, None, :], d_new[:, None, :], f[None, :])
        poses = geometry.compose(d, seg)
        poses[:, -1] = k_new
        out.append(poses)
        k_prev_new, d_prev = k_new, d_new
    return out


def write_moved(traj: FloatArray, window: LagWindow, moved: list[FloatArray], which: BoolArray) -> None:
    """Store moved poses into ``traj`` for the particles selected by ``which (N,)``."""
    for it, poses in zip(window.items, moved, strict=True):
        traj[which, it.anchor + 1 : it.stop] = poses[which, 1:]


def bridge_noise(
    fit: LineFit,
    seg: IntArray,
    n_segments: int,
    frac: FloatArray,
    scan_xy: FloatArray,
    odom_cov: FloatArray,
    odom_turn: float,
) -> LineFit:
    """Add to every line's covariance the uncertainty of the multiscan's shape.

    A particle's multiscan follows the odometry between its two keyframes, corrected linearly; the
    true path deviates from that like a Brownian bridge: a scan at fraction ``f`` of the
    multiscan has a pose error of covariance ``f (1 - f) Sigma`` relative to the interpolation
    (``Sigma = odom_cov``: the odometry covariance between the keyframes, anchor frame; rotated
    by ``-odom_turn`` into the keyframe frame). The error is common to all particles, so it is
    measurement noise: a scan pose error ``(dx, dy, dtheta)`` at ``c`` (keyframe frame) moves a
    line by ``dr = dx cos a + dy sin a - dtheta (c . t)``, ``dalpha = dtheta`` (``t`` the line's
    direction). Per line the mean ``f (1 - f)`` and mean ``c`` of its points are used.

    Args:
        fit: lines of the particles (keyframe frame).
        seg: ``(N, P)`` segment ids of the points; ``n_segments`` as passed to :func:`fit_lines`.
        frac: ``(P,)`` fraction of the multiscan at each point's scan.
        scan_xy: ``(N, P, 2)`` position of each point's scan pose in the keyframe frame (m).
        odom_cov: ``(3, 3)``; odom_turn: rotation (rad) from anchor to keyframe.
    """
    n = seg.shape[0]
    used = seg >= 0
    key = (np.arange(n)[:, None] * n_segments + seg)[used]
    want = fit.particle * n_segments + fit.segment
    size = n * n_segments
    cnt = np.bincount(key, minlength=size)[want].astype(np.float64)
    b = np.bincount(key, np.broadcast_to(frac * (1.0 - frac), seg.shape)[used], size)[want] / cnt
    cx = np.bincount(key, scan_xy[..., 0][used], size)[want] / cnt
    cy = np.bincount(key, scan_xy[..., 1][used], size)[want] / cnt
    c, s = math.cos(-odom_turn), math.sin(-odom_turn)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    sig = rot @ odom_cov @ rot.T
    a = fit.params[:, 1]
    ca, sa = np.cos(a), np.sin(a)
    lever = -(cx * -sa + cy * ca)
    jac = np.zeros((len(fit), 2, 3))
    jac[:, 0, 0] = ca
    jac[:, 0, 1] = sa
    jac[:, 0, 2] = lever
    jac[:, 1, 2] = 1.0
    extra = np.einsum("lij,jk,lmk->lim", jac, sig, jac) * b[:, None, None]
    return replace(fit, covs=fit.covs + extra)


@njit(cache=True)
def _line_terms(
    lm_mean: FloatArray,
    lm_cov: FloatArray,
    part: IntArray,
    lmk: IntArray,
    z: FloatArray,
    R: FloatArray,
    ref: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Log-likelihood ``(L,)`` and whitened innovation ``(L, 2)`` of lines against their landmarks."""
    n = part.shape[0]
    ll = np.zeros(n)
    white = np.zeros((n, 2))
    for i in range(n):
        p = part[i]
        k = lmk[i]
        if k < 0:
            continue
        mean = lm_mean[p, k]
        cov = lm_cov[p, k]
        r, a, sign, d = predict_measurement(mean, ref[p])
        h00 = sign
        h01 = sign * d
        p00, p01, p11 = cov[0, 0], cov[0, 1], cov[1, 1]
        hp00 = h00 * p00 + h01 * p01
        hp01 = h00 * p01 + h01 * p11
        s00 = hp00 * h00 + hp01 * h01 + R[i, 0, 0]
        s01 = hp01 + R[i, 0, 1]
        s11 = p11 + R[i, 1, 1]
        det = s00 * s11 - s01 * s01
        if det <= 0.0 or s00 <= 0.0:
            continue
        v0 = z[i, 0] - r
        v1 = (z[i, 1] - a + math.pi) % (2.0 * math.pi) - math.pi
        # Cholesky S = C C^T, whitened = C^-1 v
        c00 = math.sqrt(s00)
        c10 = s01 / c00
        c11 = math.sqrt(max(s11 - c10 * c10, 1e-300))
        w0 = v0 / c00
        w1 = (v1 - c10 * w0) / c11
        white[i, 0] = w0
        white[i, 1] = w1
        ll[i] = -0.5 * (w0 * w0 + w1 * w1) - math.log(2.0 * math.pi) - 0.5 * math.log(det)
    return ll, white


def _measurement_terms(
    moved: list[FloatArray], window: LagWindow, maps: LandmarkMaps, model: LineModel
) -> tuple[FloatArray, list[tuple[IntArray, IntArray, FloatArray]]]:
    """Per-particle measurement log-likelihood ``(N,)`` and, per multiscan, the whitened
    innovations with their (particle, slot) addresses."""
    n = moved[0].shape[0]
    total = np.zeros(n)
    parts: list[tuple[IntArray, IntArray, FloatArray]] = []
    for it, poses in zip(window.items, moved, strict=True):
        ref = poses[:, -1]
        scan_poses = poses[:, it.step - it.anchor]  # (N, P, 3)
        rel = geometry.between(ref[:, None, :], scan_poses)
        c, s = np.cos(rel[..., 2]), np.sin(rel[..., 2])
        px, py = it.points[:, 0], it.points[:, 1]
        pts = np.stack([rel[..., 0] + c * px - s * py, rel[..., 1] + s * px + c * py], axis=-1)
        n_seg = it.assoc.shape[1]
        fit = fit_lines(pts, it.seg, n_seg, model.sigma_floor, model.max_points_info, model.alpha_floor)
        if model.bridge:
            frac = (it.step - it.anchor) / max(it.stop - 1 - it.anchor, 1)
            fit = bridge_noise(fit, it.seg, n_seg, frac, rel[..., :2], it.odom_cov, float(it.odom_delta[2]))
        lmk = it.assoc[fit.particle, fit.segment]
        ll, white = _line_terms(maps.mean, maps.cov, fit.particle, lmk, fit.params, fit.covs, ref)
        total += np.bincount(fit.particle, ll, n)
        parts.append((fit.particle, fit.segment, white))
    return total, parts


def _motion_residual(deltas: FloatArray, window: LagWindow) -> FloatArray:
    """Whitened odometry residuals ``(N, L, 3)``."""
    out = np.empty_like(deltas)
    for j, it in enumerate(window.items):
        e = deltas[:, j] - it.odom_delta
        e[:, 2] = geometry.wrap_angle(e[:, 2])
        out[:, j] = np.linalg.solve(it.odom_chol, e.T).T
    return out


def lag_log_target(
    traj: FloatArray, window: LagWindow, maps: LandmarkMaps, model: LineModel, deltas: FloatArray
) -> FloatArray:
    """Unnormalised log posterior ``(N,)`` of the lag block with keyframe relative poses ``deltas``."""
    moved = moved_poses(traj, window, deltas)
    meas, _ = _measurement_terms(moved, window, maps, model)
    mot = _motion_residual(deltas, window)
    return meas - 0.5 * np.sum(mot**2, axis=(1, 2))


def roughen(
    rng: np.random.Generator,
    traj: FloatArray,
    window: LagWindow,
    maps: LandmarkMaps,
    model: LineModel,
    moves: int,
    scale: float,
    step: float = 1e-4,
) -> float:
    """Metropolis-Hastings moves of every particle's lag block, in place; returns the acceptance rate.

    The random-walk proposal adds ``scale * N(0, (J^T J)^-1)`` to the ``3 L`` keyframe relative
    poses, with ``J^T J`` the Gauss-Newton curvature of the block target at the particle's
    current block (so the moves are as wide as the posterior in every direction). The proposal is
    symmetric only approximately (the curvature is taken at the start of the moves and kept).
    """
    if len(window) == 0 or moves <= 0:
        return float("nan")
    n = traj.shape[0]
    deltas = keyframe_deltas(traj, window)
    _, chol, _, shape = _laplace(traj, window, maps, model, step)
    chol_t = np.swapaxes(chol, 1, 2)
    cur = lag_log_target(traj, window, maps, model, deltas)
    accepted = 0
    for _ in range(moves):
        xi = rng.standard_normal((n, chol.shape[1]))
        offs = np.linalg.solve(chol_t, xi[..., None])[..., 0]
        prop = deltas + scale * offs.reshape(shape)
        prop[..., 2] = geometry.wrap_angle(prop[..., 2])
        new = lag_log_target(traj, window, maps, model, prop)
        ok = np.log(rng.random(n)) < new - cur
        deltas[ok] = prop[ok]
        cur[ok] = new[ok]
        accepted += int(ok.sum())
    moved = moved_poses(traj, window, deltas)
    write_moved(traj, window, moved, np.ones(n, dtype=bool))
    return accepted / (moves * n)


def _residual_vector(
    traj: FloatArray, window: LagWindow, maps: LandmarkMaps, model: LineModel, deltas: FloatArray
) -> FloatArray:
    """Stacked whitened residuals ``(N, D)`` in a fixed per-particle layout (for Gauss-Newton)."""
    moved = moved_poses(traj, window, deltas)
    _, parts = _measurement_terms(moved, window, maps, model)
    n = traj.shape[0]
    blocks = [_motion_residual(deltas, window).reshape(n, -1)]
    for it, (part, slot, white) in zip(window.items, parts, strict=True):
        r = np.zeros((n, it.assoc.shape[1], 2))
        r[part, slot] = white
        blocks.append(r.reshape(n, -1))
    return np.concatenate(blocks, axis=1)


def _laplace(
    traj: FloatArray, window: LagWindow, maps: LandmarkMaps, model: LineModel, step: float
) -> tuple[FloatArray, FloatArray, FloatArray, tuple[int, ...]]:
    """One Gauss-Newton step from the current block: mode ``(N, 3L)``, the Cholesky factor of
    ``J^T J`` ``(N, 3L, 3L)``, the Laplace log-normaliser ``(N,)`` and the block shape."""
    n = traj.shape[0]
    deltas = keyframe_deltas(traj, window)
    dim = deltas.shape[1] * 3
    flat = deltas.reshape(n, dim)
    r0 = _residual_vector(traj, window, maps, model, deltas)
    jac = np.empty((n, r0.shape[1], dim))
    for d in range(dim):
        pert = flat.copy()
        pert[:, d] += step
        rd = _residual_vector(traj, window, maps, model, pert.reshape(deltas.shape))
        jac[:, :, d] = (rd - r0) / step
    jtj = np.einsum("nri,nrj->nij", jac, jac) + 1e-9 * np.eye(dim)
    jtr = np.einsum("nri,nr->ni", jac, r0)
    mode = flat - np.linalg.solve(jtj, jtr[..., None])[..., 0]
    mode_b = mode.reshape(deltas.shape)
    mode_b[..., 2] = geometry.wrap_angle(mode_b[..., 2])
    chol = np.linalg.cholesky(jtj)
    # log Z = log target(mode) + (dim / 2) log 2 pi - 0.5 log det(J^T J)
    log_half_det = np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)
    log_z = (
        lag_log_target(traj, window, maps, model, mode_b) + 0.5 * dim * math.log(2.0 * math.pi) - log_half_det
    )
    return mode, chol, log_z, deltas.shape


def block_normaliser(
    traj: FloatArray, window: LagWindow, maps: LandmarkMaps, model: LineModel, step: float = 1e-4
) -> FloatArray:
    """Laplace estimate ``(N,)`` of the log of the block target's integral over the block poses."""
    return _laplace(traj, window, maps, model, step)[2]


def block_proposal(
    rng: np.random.Generator,
    traj: FloatArray,
    window: LagWindow,
    maps: LandmarkMaps,
    model: LineModel,
    step: float = 1e-4,
) -> FloatArray:
    """Redraw every particle's lag block from a Gaussian fit of its posterior, in place.

    One Gauss-Newton step (finite-difference Jacobian of the whitened residuals w.r.t. the
    ``3 L`` keyframe relative poses) gives the mean, ``(J^T J)^-1`` the covariance. Returns the
    Laplace estimate ``(N,)`` of the log of the block target's integral (the incremental weight
    is its ratio to the same integral over the previous block, :func:`block_normaliser`).
    """
    n = traj.shape[0]
    mode, chol, log_z, shape = _laplace(traj, window, maps, model, step)
    xi = rng.standard_normal(mode.shape)
    offs = np.linalg.solve(np.swapaxes(chol, 1, 2), xi[..., None])[..., 0]
    new = (mode + offs).reshape(shape)
    new[..., 2] = geometry.wrap_angle(new[..., 2])
    moved = moved_poses(traj, window, new)
    write_moved(traj, window, moved, np.ones(n, dtype=bool))
    return np.asarray(log_z)
