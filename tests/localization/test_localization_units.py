"""Unit tests of the localization package: likelihood field, KLD bound, motion step, resampling,
clusters, and global convergence on a synthetic map."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.config import LocalizeConfig, build_config
from slam2d.errors import ConfigError
from slam2d.localization.cluster import best_cluster, weighted_pose
from slam2d.localization.kld import bin_keys, kld_bound, kld_sample_size
from slam2d.localization.likelihood_field import build_likelihood_field, score_poses
from slam2d.localization.mcl import MonteCarloLocalizer
from slam2d.localization.resampling import effective_sample_size, low_variance_indices
from slam2d.maps.grid import GridSpec

RES = 0.05


def _room() -> tuple[np.ndarray, GridSpec]:
    """A 6 m x 4 m room (free inside, walls 1 cell) with an asymmetric box at (1.0, 1.0)."""
    spec = GridSpec(RES, 0.0, 0.0, 120, 80)
    s = np.full(spec.shape, -1, dtype=np.int8)
    s[1:-1, 1:-1] = 0
    s[0, :] = s[-1, :] = 1
    s[:, 0] = s[:, -1] = 1
    s[16:24, 16:30] = 1  # a 0.7 x 0.4 m box near (1.15, 1.0)
    return s, spec


def _scan(state: np.ndarray, spec: GridSpec, pose: np.ndarray, n: int = 90) -> np.ndarray:
    """End points (robot frame) of ``n`` beams over 360° ray-marched in 1 cm steps (test only)."""
    ang = np.linspace(-np.pi, np.pi, n, endpoint=False)
    r = np.arange(0.02, 8.0, 0.01)
    dirs = np.stack([np.cos(ang + pose[2]), np.sin(ang + pose[2])], axis=-1)
    pts = pose[:2] + r[None, :, None] * dirs[:, None, :]
    c = spec.world_to_cell(pts.reshape(-1, 2)).reshape(n, r.size, 2)
    inside = spec.contains(c)
    occ = np.zeros(inside.shape, dtype=bool)
    occ[inside] = state[c[inside][:, 1], c[inside][:, 0]] == 1
    hit = occ.argmax(axis=1)
    rr = r[hit]
    return np.stack([rr * np.cos(ang), rr * np.sin(ang)], axis=-1)[occ.any(axis=1)]


def test_likelihood_field_values() -> None:
    state, spec = _room()
    f = build_likelihood_field(state, spec, 0.1, 0.9, 0.1, 10.0, 1.0)
    assert f.distance[0, 5] == 0.0
    assert f.log_p[0, 5] == pytest.approx(np.log(0.9 + 0.01), rel=1e-5)
    assert f.distance[5, 60] == pytest.approx(5 * RES, abs=1e-6)  # 5 cells above the bottom wall
    assert f.distance[40, 60] == pytest.approx(1.0)  # 1.77 m from any wall: capped at max_dist
    far = f.point_log_p(np.array([[100.0, 100.0]]))[0]
    assert far == pytest.approx(f.outside)
    assert f.outside == pytest.approx(np.log(0.9 * np.exp(-(1.0**2) / 0.02) + 0.01))
    assert f.free_xy.shape[0] == int((state == 0).sum())


def test_score_is_best_at_the_true_pose() -> None:
    state, spec = _room()
    f = build_likelihood_field(state, spec, 0.1, 0.9, 0.1, 10.0, 1.0)
    truth = np.array([4.0, 2.5, 0.3])
    pts = _scan(state, spec, truth)
    cand = truth + np.array([[0, 0, 0], [0.2, 0, 0], [0, -0.2, 0], [0, 0, 0.1]])
    ll = score_poses(f, pts, cand)
    assert int(np.argmax(ll)) == 0


def test_kld_bound() -> None:
    assert kld_bound(1, 0.05, 2.33) == 1.0
    k = np.arange(2, 200)
    b = kld_bound(k, 0.05, 2.33)
    assert np.all(np.diff(b) > 0)
    # Fox 2003: n ≈ chi2_{k-1, 1-delta} / (2 err); the Wilson-Hilferty form for k = 11, z = 2.33
    assert kld_bound(11, 0.05, 2.33) == pytest.approx(10 / 0.1 * (1 - 2 / 90 + np.sqrt(2 / 90) * 2.33) ** 3)
    assert kld_bound(100, 0.01, 2.33) > kld_bound(100, 0.05, 2.33)


def test_kld_sample_size_follows_the_bins() -> None:
    one = np.zeros(1000, dtype=np.int64)
    assert kld_sample_size(one, 0.05, 2.33, 50, 1000) == 50
    many = np.arange(5000, dtype=np.int64)
    assert kld_sample_size(many, 0.05, 2.33, 50, 3000) == 3000
    keys = bin_keys(np.array([[0.1, 0.1, 0.0], [0.2, 0.2, 0.01], [0.7, 0.1, 0.0]]), 0.5, np.deg2rad(10))
    assert keys[0] == keys[1] != keys[2]


def test_low_variance_resampling_is_deterministic_and_systematic() -> None:
    w = np.array([0.5, 0.25, 0.125, 0.125])
    a = low_variance_indices(np.random.default_rng(3), w, 8)
    b = low_variance_indices(np.random.default_rng(3), w, 8)
    assert np.array_equal(a, b)
    assert np.bincount(a, minlength=4).tolist() == [4, 2, 1, 1]
    assert effective_sample_size(np.full(10, 0.1)) == pytest.approx(10.0)


def test_circular_mean_of_mixed_headings() -> None:
    p = np.array([[0.0, 0.0, np.pi - 0.1], [0.0, 0.0, -np.pi + 0.1]])
    mean, _, _, syaw = weighted_pose(p, np.ones(2))
    assert abs(abs(mean[2]) - np.pi) < 1e-9
    assert syaw == pytest.approx(0.1, rel=1e-2)
    keys = bin_keys(p, 0.5, np.deg2rad(10))
    c = best_cluster(p, np.array([0.5, 0.5]), keys, 1.0)
    assert c.mass == pytest.approx(1.0)


def test_motion_step_without_noise_follows_odometry() -> None:
    state, spec = _room()
    f = build_likelihood_field(state, spec, 0.1, 0.9, 0.1, 10.0, 1.0)
    cfg = LocalizeConfig(alpha1=0, alpha2=0, alpha3=0, alpha4=0, min_std_xy=0, min_std_yaw_deg=0)
    m = MonteCarloLocalizer(f, cfg, np.random.default_rng(0))
    m.start_at([1.0, 1.0, np.pi / 2])
    before = m.poses.copy()
    m.predict([0.0, 0.0, 0.0], [0.5, 0.0, 0.0])
    assert np.allclose(m.poses[:, 0], before[:, 0] + 0.5 * np.cos(before[:, 2]))
    assert np.allclose(m.poses[:, 1], before[:, 1] + 0.5 * np.sin(before[:, 2]))


def _global_run(seed: int) -> tuple[np.ndarray, bool, int]:
    state, spec = _room()
    f = build_likelihood_field(state, spec, 0.1, 0.9, 0.1, 10.0, 1.0)
    cfg = LocalizeConfig(max_particles=5000, min_particles=200)
    m = MonteCarloLocalizer(f, cfg, np.random.default_rng(seed))
    m.start_global()
    pose = np.array([4.5, 2.5, 2.0])
    for i in range(40):
        new = (
            pose + np.array([0.0, 0.0, 0.1])
            if i % 2
            else pose + np.array([0.05 * np.cos(pose[2]), 0.05 * np.sin(pose[2]), 0.0])
        )
        if i:
            m.predict(pose, new)
            pose = new
        m.correct(_scan(state, spec, pose), cfg.global_power if i < 20 else cfg.likelihood_power)
    est = m.estimate()
    d = est.pose - pose
    d[2] = np.angle(np.exp(1j * d[2]))
    return d, m.converged(est), len(m)


def test_global_localization_converges_on_a_synthetic_room() -> None:
    d, conv, n = _global_run(0)
    assert conv
    assert np.hypot(d[0], d[1]) < 0.1 and abs(d[2]) < np.deg2rad(3)
    assert n < 5000  # KLD shrank the set


def test_same_seed_same_result() -> None:
    assert np.array_equal(_global_run(1)[0], _global_run(1)[0])


def test_config_section_validates() -> None:
    assert build_config(None, ["localize.max_particles=1000"]).localize.max_particles == 1000
    with pytest.raises(ConfigError, match=r"localize\.max_particles"):
        build_config(None, ["localize.max_particles=5"])
    with pytest.raises(ConfigError, match="min_particles"):
        build_config(None, ["localize.min_particles=5000", "localize.max_particles=1000"])


def _tracker(state: np.ndarray, spec: GridSpec, **kw: object) -> tuple[object, object]:
    from slam2d.localization.tracker import ScanTracker, old_map_points

    f = build_likelihood_field(state, spec, 0.1, 0.9, 0.1, 10.0, 1.0)
    cfg = LocalizeConfig(**kw)  # type: ignore[arg-type]
    return ScanTracker(old_map_points(f), f, cfg), f


def test_tracker_corrects_a_biased_odometry_and_keeps_a_bounded_rolling_map() -> None:
    state, spec = _room()
    tr, f = _tracker(state, spec, track_keyframes=5)
    before = (f.log_p.copy(), f.distance.copy())
    pose = np.array([3.0, 2.0, 0.3])
    tr.reset(pose + np.array([0.06, -0.04, np.deg2rad(2.0)]), [0.0, 0.0, 0.0])
    odom = np.zeros(3)
    for _ in range(30):
        pose = pose + np.array([0.04 * np.cos(pose[2]), 0.04 * np.sin(pose[2]), 0.02])
        odom = odom + np.array([0.045, 0.0, 0.02])  # 1 cm per step too far: the scans must correct it
        st = tr.step(_scan(state, spec, pose), odom)
        assert st.matched
    d = st.pose - pose
    assert np.hypot(d[0], d[1]) < 0.02 and abs(d[2]) < np.deg2rad(0.5)
    assert st.old_fit > 0.95
    assert len(tr._keys) <= 5  # the rolling map drops old keyframes
    assert np.array_equal(before[0], f.log_p) and np.array_equal(before[1], f.distance)


def test_old_fit_is_high_at_the_true_pose_only() -> None:
    state, spec = _room()
    tr, _ = _tracker(state, spec)
    pose = np.array([3.0, 2.0, 0.3])
    pts = _scan(state, spec, pose)
    assert tr.old_fit(pts, pose) > 0.95
    assert tr.old_fit(pts, pose + np.array([0.5, 0.3, 0.4])) < 0.5
    assert tr.old_fit(np.zeros((0, 2)), pose) == 0.0


def test_tracker_follows_a_turn_the_odometry_missed() -> None:
    state, spec = _room()
    tr, _ = _tracker(state, spec)
    pose = np.array([3.0, 2.0, 0.0])
    tr.reset(pose, [0.0, 0.0, 0.0])
    tr.step(_scan(state, spec, pose), [0.0, 0.0, 0.0])
    turned = pose + np.array([0.0, 0.0, np.deg2rad(25.0)])  # the odometry saw no turn
    st = tr.step(_scan(state, spec, turned), [0.0, 0.0, 0.0])
    assert st.matched and abs(st.pose[2] - turned[2]) < np.deg2rad(1.0)
