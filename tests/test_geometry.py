"""SE(2) algebra: group laws, maps and vectorisation, property-based (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from slam2d import geometry as g

SETTINGS = settings(max_examples=200, deadline=None)

coord = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
angle = st.floats(-np.pi, np.pi, allow_nan=False, allow_infinity=False)
wide_angle = st.floats(-30.0, 30.0, allow_nan=False, allow_infinity=False)
pose = st.tuples(coord, coord, angle).map(lambda t: np.array(t, dtype=np.float64))
unit = st.floats(0.0, 1.0, allow_nan=False, allow_infinity=False)


def angle_diff(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """Absolute difference of angles modulo 2 pi, in [0, pi]."""
    d = np.mod(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64), 2.0 * np.pi)
    return np.minimum(d, 2.0 * np.pi - d)


def assert_pose_close(a: np.ndarray, b: np.ndarray, atol: float = 1e-9) -> None:
    a = np.asarray(a)
    b = np.asarray(b)
    assert a.shape == b.shape
    np.testing.assert_allclose(a[..., :2], b[..., :2], rtol=0.0, atol=atol)
    assert np.all(angle_diff(a[..., 2], b[..., 2]) <= atol), (a, b)


@SETTINGS
@given(pose, pose, pose)
def test_compose_associative(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> None:
    assert_pose_close(g.compose(g.compose(a, b), c), g.compose(a, g.compose(b, c)), atol=1e-9)


@SETTINGS
@given(pose)
def test_inverse(a: np.ndarray) -> None:
    assert_pose_close(g.compose(a, g.inverse(a)), np.zeros(3), atol=1e-10)
    assert_pose_close(g.compose(g.inverse(a), a), np.zeros(3), atol=1e-10)
    assert_pose_close(g.inverse(g.inverse(a)), a, atol=1e-10)


@SETTINGS
@given(pose, pose)
def test_between_is_inverse_compose(a: np.ndarray, b: np.ndarray) -> None:
    assert_pose_close(g.between(a, b), g.compose(g.inverse(a), b), atol=1e-9)
    assert_pose_close(g.compose(a, g.between(a, b)), b, atol=1e-9)


@SETTINGS
@given(pose, arrays(np.float64, (7, 2), elements=coord))
def test_transform_points_matches_matrix(a: np.ndarray, pts: np.ndarray) -> None:
    homo = np.hstack([pts, np.ones((len(pts), 1))])
    ref = (g.to_matrix(a) @ homo.T).T[:, :2]
    np.testing.assert_allclose(g.transform_points(a, pts), ref, rtol=0.0, atol=1e-9)


@SETTINGS
@given(pose, pose)
def test_compose_matches_matrix_product(a: np.ndarray, b: np.ndarray) -> None:
    assert_pose_close(g.from_matrix(g.to_matrix(a) @ g.to_matrix(b)), g.compose(a, b), atol=1e-9)


@SETTINGS
@given(pose)
def test_exp_log_roundtrip(a: np.ndarray) -> None:
    assert_pose_close(g.exp_map(g.log_map(a)), a, atol=1e-8)


@SETTINGS
@given(
    coord,
    coord,
    st.one_of(
        st.floats(-1e-4, 1e-4, allow_nan=False, allow_infinity=False),
        st.sampled_from([1e-10, 5e-9, 1e-8, 2e-8, 1e-7, -1e-7, 1e-6, 1e-5]),
    ),
)
def test_exp_log_roundtrip_small_angles(x: float, y: float, th: float) -> None:
    """Near-zero rotations: the twist must stay finite and exact (no 1 - cos(th) cancellation)."""
    a = np.array([x, y, th])
    v = g.log_map(a)
    assert np.all(np.isfinite(v)), v
    assert_pose_close(g.exp_map(v), a, atol=1e-8)


@SETTINGS
@given(pose, pose)
def test_interpolate_endpoints_and_midpoint(a: np.ndarray, b: np.ndarray) -> None:
    assert_pose_close(g.interpolate(a, b, 0.0), a, atol=1e-8)
    assert_pose_close(g.interpolate(a, b, 1.0), b, atol=1e-7)
    m = g.interpolate(a, b, 0.5)
    # the midpoint is half way along the geodesic: a -> m equals m -> b
    assert_pose_close(g.between(a, m), g.between(m, b), atol=1e-7)
    # and interpolating from the other end gives the same point, unless the relative rotation is
    # exactly +-pi (there the geodesic is ambiguous)
    if angle_diff(a[2], b[2] + np.pi) > 1e-6:
        assert_pose_close(g.interpolate(b, a, 0.5), m, atol=1e-7)


@SETTINGS
@given(wide_angle)
def test_wrap_angle_range(t: float) -> None:
    w = float(g.wrap_angle(t))
    assert -np.pi <= w < np.pi
    assert angle_diff(w, t) <= 1e-12


def test_wrap_angle_half_open_at_pi() -> None:
    """[-pi, pi): values just below -pi and pi itself must map to -pi, never to +pi."""
    t = np.array(
        [np.pi, -np.pi, np.nextafter(-np.pi, -np.inf), -3.0 * np.pi, 3.0 * np.pi, np.nextafter(np.pi, 0)]
    )
    w = g.wrap_angle(t)
    assert np.all(w >= -np.pi), w
    assert np.all(w < np.pi), w
    assert np.all(angle_diff(w, t) <= 1e-12)


@SETTINGS
@given(pose)
def test_from_to_matrix_roundtrip(a: np.ndarray) -> None:
    m = g.to_matrix(a)
    np.testing.assert_allclose(m[:2, :2] @ m[:2, :2].T, np.eye(2), atol=1e-12)
    assert_pose_close(g.from_matrix(m), a, atol=1e-12)


@SETTINGS
@given(
    arrays(np.float64, (6, 3), elements=st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)),
    arrays(np.float64, (6, 3), elements=st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)),
    arrays(np.float64, (6,), elements=unit),
)
def test_vectorised_equals_per_row(a: np.ndarray, b: np.ndarray, alpha: np.ndarray) -> None:
    pts = np.linspace(-1.0, 2.0, 8).reshape(4, 2)
    cases = [
        (g.compose(a, b), [g.compose(a[i], b[i]) for i in range(6)]),
        (g.inverse(a), [g.inverse(a[i]) for i in range(6)]),
        (g.between(a, b), [g.between(a[i], b[i]) for i in range(6)]),
        (g.log_map(a), [g.log_map(a[i]) for i in range(6)]),
        (g.exp_map(a), [g.exp_map(a[i]) for i in range(6)]),
        (g.interpolate(a, b, alpha), [g.interpolate(a[i], b[i], alpha[i]) for i in range(6)]),
        (g.from_matrix(g.to_matrix(a)), [g.from_matrix(g.to_matrix(a[i])) for i in range(6)]),
        (g.wrap_angle(a[:, 2]), [g.wrap_angle(a[i, 2]) for i in range(6)]),
    ]
    for vec, rows in cases:
        np.testing.assert_allclose(vec, np.stack(rows), rtol=0.0, atol=1e-12)
    # (K, 3) poses with shared (N, 2) points -> (K, N, 2)
    tp = g.transform_points(a, pts)
    np.testing.assert_allclose(tp, np.stack([g.transform_points(a[i], pts) for i in range(6)]), atol=1e-12)
    # broadcasting one pose against many
    np.testing.assert_allclose(g.compose(a[0], b), np.stack([g.compose(a[0], b[i]) for i in range(6)]))


def test_single_pose_fast_paths_match_the_vectorised_code_to_the_bit() -> None:
    """compose / between / transform_points of one (3,) pose take a scalar path; it must give
    exactly what the batched code gives (estimators' decisions depend on the last bits)."""
    rng = np.random.default_rng(11)
    for k in range(3000):
        a = rng.normal(size=3) * [5.0, 5.0, 4.0]
        b = rng.normal(size=3) * [5.0, 5.0, 4.0]
        if k % 50 == 0:
            a[2] = np.nextafter(-np.pi, 0.0)
            b[2] = -np.pi
        np.testing.assert_array_equal(g.compose(a, b), g.compose(a[None], b[None])[0])
        np.testing.assert_array_equal(g.between(a, b), g.between(a[None], b[None])[0])
        pts = rng.normal(size=(4, 2))
        np.testing.assert_array_equal(g.transform_points(a, pts), g.transform_points(a[None], pts[None])[0])
        assert -np.pi <= g.compose(a, b)[2] < np.pi
