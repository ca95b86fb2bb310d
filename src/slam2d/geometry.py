"""SE(2) algebra on ``(x, y, theta)`` arrays, and the surface normals of 2D point clouds.

Every SE(2) function accepts a single pose of shape ``(3,)`` or a stack of poses ``(K, 3)`` and
broadcasts like numpy. Units: metres and radians. ``T_a_b`` maps b-coordinates into frame a;
``compose(T_a_b, T_b_c) = T_a_c``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from slam2d.kernels import transform_pose_points

FloatArray = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi


def _wrap1(t: float) -> float:
    """:func:`wrap_angle` of one float (the same arithmetic, so the same result to the bit)."""
    r = (t + math.pi) % _TWO_PI - math.pi
    return r - _TWO_PI if r >= math.pi else r


def _single(a: ArrayLike) -> bool:
    """True for one pose as a ``(3,)`` float64 array (the scalar fast paths take those)."""
    return isinstance(a, np.ndarray) and a.shape == (3,) and a.dtype == np.float64


def wrap_angle(theta: ArrayLike) -> FloatArray:
    """Wrap angles (radians) to [-pi, pi)."""
    t = np.asarray(theta, dtype=np.float64)
    r = (t + np.pi) % (2.0 * np.pi) - np.pi
    # Rounding can land exactly on +pi (e.g. for the float just below -pi): keep [-pi, pi).
    return np.where(r >= np.pi, r - 2.0 * np.pi, r)


def _as_poses(p: ArrayLike) -> FloatArray:
    a = np.asarray(p, dtype=np.float64)
    if a.shape[-1] != 3:
        raise ValueError(f"poses must have a last dimension of 3, got shape {a.shape}")
    return a


def compose(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Return ``a ⊕ b``: the pose b (expressed in a's frame) expressed in a's parent frame."""
    if _single(a) and _single(b):
        a0, a1, a2 = a.tolist()  # type: ignore[union-attr]
        b0, b1, b2 = b.tolist()  # type: ignore[union-attr]
        co, si = math.cos(a2), math.sin(a2)
        return np.array([a0 + co * b0 - si * b1, a1 + si * b0 + co * b1, _wrap1(a2 + b2)])
    a = _as_poses(a)
    b = _as_poses(b)
    c = np.cos(a[..., 2])
    s = np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    th = wrap_angle(a[..., 2] + b[..., 2])
    return np.stack(np.broadcast_arrays(x, y, th), axis=-1)


def inverse(a: ArrayLike) -> FloatArray:
    """Return ``a⁻¹`` so that ``compose(a, inverse(a))`` is the identity."""
    a = _as_poses(a)
    c = np.cos(a[..., 2])
    s = np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def between(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Return ``a⁻¹ ⊕ b``: pose b expressed in the frame of pose a."""
    if _single(a) and _single(b):
        a0, a1, a2 = a.tolist()  # type: ignore[union-attr]
        b0, b1, b2 = b.tolist()  # type: ignore[union-attr]
        co, si = math.cos(a2), math.sin(a2)
        ex, ey = b0 - a0, b1 - a1
        return np.array([co * ex + si * ey, -si * ex + co * ey, _wrap1(b2 - a2)])
    a = _as_poses(a)
    b = _as_poses(b)
    c = np.cos(a[..., 2])
    s = np.sin(a[..., 2])
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    x = c * dx + s * dy
    y = -s * dx + c * dy
    th = wrap_angle(b[..., 2] - a[..., 2])
    return np.stack(np.broadcast_arrays(x, y, th), axis=-1)


def transform_points(pose: ArrayLike, points: ArrayLike) -> FloatArray:
    """Map ``(N, 2)`` points from the frame of ``pose`` (3,) into its parent frame."""
    if _single(pose):
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim == 2 and pts.shape[1] == 2:
            # compiled: the same sums in the same order (bit for bit), without numpy's per-call
            # overhead (about 25 us against 3 for a scan; called ~200,000 times on Intel)
            return transform_pose_points(pose, pts)  # type: ignore[arg-type]
    p = _as_poses(pose)
    pts = np.asarray(points, dtype=np.float64)
    c = np.cos(p[..., 2])
    s = np.sin(p[..., 2])
    x = p[..., 0, None] + c[..., None] * pts[..., 0] - s[..., None] * pts[..., 1]
    y = p[..., 1, None] + s[..., None] * pts[..., 0] + c[..., None] * pts[..., 1]
    return np.stack([x, y], axis=-1)


def log_map(a: ArrayLike) -> FloatArray:
    """SE(2) logarithm: pose -> twist ``(vx, vy, omega)`` with ``exp_map(log_map(a)) == a``."""
    a = _as_poses(a)
    th = wrap_angle(a[..., 2])
    half = 0.5 * th
    small = np.abs(th) < 1e-4
    safe_half = np.where(small, 1.0, half)
    # V^-1 for SE(2): [[A, B], [-B, A]] with A = (th/2) cot(th/2), B = th/2 (series near 0).
    a_coef = np.where(small, 1.0 - th**2 / 12.0, safe_half / np.tan(safe_half))
    b_coef = half
    vx = a_coef * a[..., 0] + b_coef * a[..., 1]
    vy = -b_coef * a[..., 0] + a_coef * a[..., 1]
    return np.stack([vx, vy, th], axis=-1)


def exp_map(v: ArrayLike) -> FloatArray:
    """SE(2) exponential: twist ``(vx, vy, omega)`` -> pose."""
    v = _as_poses(v)
    th = v[..., 2]
    small = np.abs(th) < 1e-9
    safe = np.where(small, 1.0, th)
    s_coef = np.where(small, 1.0 - th**2 / 6.0, np.sin(safe) / safe)
    c_coef = np.where(small, th / 2.0, 2.0 * np.sin(safe / 2.0) ** 2 / safe)
    x = s_coef * v[..., 0] - c_coef * v[..., 1]
    y = c_coef * v[..., 0] + s_coef * v[..., 1]
    return np.stack([x, y, wrap_angle(th)], axis=-1)


def interpolate(a: ArrayLike, b: ArrayLike, alpha: ArrayLike) -> FloatArray:
    """Geodesic interpolation in SE(2): ``a ⊕ exp(alpha · log(a⁻¹ ⊕ b))``; alpha in [0, 1]."""
    a = _as_poses(a)
    d = log_map(between(a, b))
    al = np.asarray(alpha, dtype=np.float64)[..., None]
    return compose(a, exp_map(d * al))


def to_matrix(pose: ArrayLike) -> FloatArray:
    """Homogeneous 3x3 matrix (or (K, 3, 3)) of a pose."""
    p = _as_poses(pose)
    c = np.cos(p[..., 2])
    s = np.sin(p[..., 2])
    m = np.zeros((*p.shape[:-1], 3, 3))
    m[..., 0, 0] = c
    m[..., 0, 1] = -s
    m[..., 1, 0] = s
    m[..., 1, 1] = c
    m[..., 0, 2] = p[..., 0]
    m[..., 1, 2] = p[..., 1]
    m[..., 2, 2] = 1.0
    return m


def from_matrix(m: ArrayLike) -> FloatArray:
    """Pose(s) from homogeneous 3x3 matrices."""
    mm = np.asarray(m, dtype=np.float64)
    return np.stack([mm[..., 0, 2], mm[..., 1, 2], np.arctan2(mm[..., 1, 0], mm[..., 0, 0])], axis=-1)


def estimate_normals(
    points: ArrayLike,
    k: int = 15,
    tree: cKDTree | None = None,
    viewpoint: ArrayLike = (0.0, 0.0),
) -> FloatArray:
    """Unit surface normals ``(N, 2)`` by PCA over the ``k`` nearest neighbours of each point.

    The normal is the eigenvector of the smallest eigenvalue of the neighbourhood covariance,
    flipped to point towards ``viewpoint`` (m, same frame as ``points``; the sensor at the
    frame origin by default), since a laser only sees the side of a surface that faces it.

    Args:
        points: ``(N, 2)`` points (m).
        k: neighbours per point, including the point itself (clipped to ``N``).
        tree: a prebuilt 2D :class:`cKDTree` over ``points`` (built here when ``None``).
        viewpoint: ``(2,)`` point the normals face (m).
    """
    pts = np.asarray(points, dtype=np.float64)
    n = pts.shape[0]
    if n < 2:
        return np.tile(np.array([[1.0, 0.0]]), (n, 1))
    kk = int(min(max(k, 2), n))
    t = tree if tree is not None else cKDTree(pts)
    _, idx = t.query(pts, k=kk)
    nb = pts[idx]  # (N, k, 2)
    centred = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred) / kk
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues
    normals = vecs[:, :, 0]
    to_view = np.asarray(viewpoint, dtype=np.float64) - pts
    flip = np.einsum("ni,ni->n", normals, to_view) < 0.0
    normals[flip] *= -1.0
    return np.ascontiguousarray(normals)
