"""Simulator: collision-free exploring trajectories, odometry noise model, laser, files, seeds."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from slam2d.config import SimConfig
from slam2d.geometry import compose
from slam2d.motion.odometry import decompose, motion_stds
from slam2d.sim.lidar import cast_rays_batch
from slam2d.sim.simulate import (
    T0,
    SimResult,
    _decompose_batch,
    load_world,
    simulate,
    simulate_odometry,
    write_simulation,
)


def _cfg(**kw: object) -> SimConfig:
    return SimConfig.model_validate(kw)


@pytest.fixture(scope="module")
def default_run() -> SimResult:
    simulate(_cfg(steps=5))  # numba compile / cache load
    t = time.perf_counter()
    res = simulate(_cfg())
    dt = time.perf_counter() - t
    print(f"\nsimulate(SimConfig()) took {dt:.2f} s")
    assert dt < 10.0
    return res


def _min_clearance(res: SimResult) -> float:
    c = res.world.spec.world_to_cell(res.truth.poses[:, :2])
    return float(res.world.clearance()[c[:, 1], c[:, 0]].min())


def _observed_fraction(res: SimResult, every: int = 5) -> float:
    """Fraction of the reachable free space swept by (every ``every``-th scan's) beams."""
    spec = res.world.spec
    seen = np.zeros(spec.shape, dtype=bool)
    t = np.arange(0.0, res.config.max_range, 0.5 * spec.resolution)
    for f, p in zip(res.frames[::every], res.truth.poses[::every], strict=True):
        lp = compose(p, f.scan.T_robot_laser)
        a = lp[2] + f.scan.angles
        m = t[None, :] < f.scan.ranges[:, None]
        xs = lp[0] + np.cos(a)[:, None] * t[None, :]
        ys = lp[1] + np.sin(a)[:, None] * t[None, :]
        c = spec.world_to_cell(np.stack([xs[m], ys[m]], axis=-1))
        c = c[spec.contains(c)]
        seen[c[:, 1], c[:, 0]] = True
    return float((seen & res.world.free_space).sum() / res.world.free_space.sum())


def test_default_run_shape_and_stamps(default_run: SimResult) -> None:
    res = default_run
    assert len(res.frames) == len(res.truth) == SimConfig().steps == 2400
    np.testing.assert_allclose(np.diff(res.truth.stamps), 0.1)
    assert res.truth.stamps[0] == T0 == res.frames[0].stamp
    np.testing.assert_array_equal(res.truth.poses[0], res.world.start)
    np.testing.assert_array_equal(res.frames[0].odom, res.world.start)  # odom == world at start
    scan = res.frames[0].scan
    assert len(scan) == 181 and scan.angles[0] == pytest.approx(-np.pi / 2)
    assert scan.range_max == 12.0 and np.all(scan.ranges <= 12.0)


def test_trajectory_safe_smooth_and_exploring(default_run: SimResult) -> None:
    res = default_run
    cfg = res.config
    assert _min_clearance(res) >= 0.25
    p = res.truth.poses
    step = np.hypot(*np.diff(p[:, :2], axis=0).T)
    dyaw = np.abs(np.angle(np.exp(1j * np.diff(p[:, 2]))))
    assert step.max() <= cfg.speed / cfg.rate_hz * (1 + 1e-5)
    assert dyaw.max() <= cfg.turn_rate / cfg.rate_hz + 1e-9
    assert step.sum() > 0.6 * cfg.speed * cfg.steps / cfg.rate_hz  # moving most of the time
    frac = _observed_fraction(res)
    print(f"observed fraction of the office (default run): {frac:.2f}")
    assert frac >= 0.5
    # revisits: two poses > 30 s apart within 1 m of each other (a loop-closure opportunity)
    idx = np.arange(0, len(p), 5)
    d = np.hypot(p[idx, None, 0] - p[None, idx, 0], p[idx, None, 1] - p[None, idx, 1])
    far_in_time = np.abs(idx[:, None] - idx[None, :]) > 300
    assert np.any((d < 1.0) & far_in_time)


@pytest.mark.parametrize(("kind", "seed"), [("office", 3), ("random", 1), ("corridor", 2)])
def test_other_worlds_collision_free(kind: str, seed: int) -> None:
    res = simulate(_cfg(world=kind, seed=seed, steps=1500))
    assert _min_clearance(res) >= 0.25
    assert np.all(res.world.free_space[tuple(res.world.spec.world_to_cell(res.truth.poses[:, :2]).T[::-1])])


def test_long_office_run_covers_most() -> None:
    res = simulate(_cfg(seed=1, steps=3000))
    assert _min_clearance(res) >= 0.25
    assert _observed_fraction(res, every=10) >= 0.8


def test_decompose_batch_matches_scalar() -> None:
    rng = np.random.default_rng(0)
    poses = np.column_stack(
        [np.cumsum(rng.normal(0, 0.1, 50)), np.cumsum(rng.normal(0, 0.1, 50)), rng.uniform(-np.pi, np.pi, 50)]
    )
    r1, t, r2 = _decompose_batch(poses)
    for k in range(49):
        np.testing.assert_allclose((r1[k], t[k], r2[k]), decompose(poses[k], poses[k + 1]), atol=1e-12)


def test_odometry_noise_matches_alpha_model() -> None:
    alphas = (0.05, 0.02, 0.05, 0.01)
    rot1, trans, rot2 = 0.1, 0.2, -0.05
    n = 40000
    truth = np.zeros((n + 1, 3))
    for k in range(n):  # constant true increment
        h = truth[k, 2] + rot1
        truth[k + 1] = (truth[k, 0] + trans * np.cos(h), truth[k, 1] + trans * np.sin(h), h + rot2)
    truth[:, 2] = np.angle(np.exp(1j * truth[:, 2]))
    odo = simulate_odometry(truth, alphas, np.random.default_rng(7))
    np.testing.assert_array_equal(odo[0], truth[0])
    e_r1, e_t, e_r2 = (a - b for a, b in zip(_decompose_batch(odo), _decompose_batch(truth), strict=True))
    e_r1, e_r2 = np.angle(np.exp(1j * e_r1)), np.angle(np.exp(1j * e_r2))
    model = motion_stds(rot1, trans, rot2, alphas)
    for err, s in zip((e_r1, e_t, e_r2), model, strict=True):
        assert abs(err.mean()) < 0.05 * s
        assert abs(err.std() / s - 1.0) < 0.1
    # systematic bias: scale error on translation, yaw drift per metre
    odo_b = simulate_odometry(truth[:2001], (0.0, 0.0, 0.0, 0.0), np.random.default_rng(7), 0.02, 0.01)
    _, t_b, r2_b = _decompose_batch(odo_b)
    np.testing.assert_allclose(t_b, trans * 1.02, atol=1e-9)
    np.testing.assert_allclose(r2_b, rot2 + 0.01 * trans, atol=1e-9)


def test_deterministic_for_a_seed() -> None:
    a = simulate(_cfg(steps=300, seed=4))
    b = simulate(_cfg(steps=300, seed=4))
    c = simulate(_cfg(steps=300, seed=5))
    np.testing.assert_array_equal(a.truth.poses, b.truth.poses)
    np.testing.assert_array_equal(a.odometry.poses, b.odometry.poses)
    np.testing.assert_array_equal(
        np.array([f.scan.ranges for f in a.frames]), np.array([f.scan.ranges for f in b.frames])
    )
    assert not np.array_equal(a.truth.poses, c.truth.poses)
    assert not np.array_equal(a.world.occupied, c.world.occupied)


@pytest.mark.parametrize("offset", [0.0, 0.25])
def test_noiseless_ranges_match_truth_grid(offset: float) -> None:
    res = simulate(_cfg(steps=200, range_noise=0.0, laser_offset_x=offset, seed=2))
    w = res.world
    ranges = np.array([f.scan.ranges for f in res.frames])
    t_rl = res.frames[0].scan.T_robot_laser
    np.testing.assert_array_equal(t_rl, [offset, 0.0, 0.0])
    laser = compose(res.truth.poses, t_rl)
    again = cast_rays_batch(w.occupied, w.spec, laser, res.frames[0].scan.angles, 12.0)
    np.testing.assert_array_equal(ranges, np.where(np.isfinite(again), again, 12.0))
    valid = np.array([f.scan.valid() for f in res.frames])
    assert valid.mean() > 0.5
    k, j = np.nonzero(valid)
    a = laser[k, 2] + res.frames[0].scan.angles[j]
    for dr, want in ((1e-6, True), (-1e-3, False)):
        r = ranges[k, j] + dr
        c = w.spec.world_to_cell(np.stack([laser[k, 0] + r * np.cos(a), laser[k, 1] + r * np.sin(a)], -1))
        assert np.all(w.occupied[c[:, 1], c[:, 0]] == want)


def test_range_noise_level() -> None:
    res = simulate(_cfg(steps=100, range_noise=0.02, seed=2))
    clean = simulate(_cfg(steps=100, range_noise=0.0, seed=2))
    r = np.array([f.scan.ranges for f in res.frames])
    r0 = np.array([f.scan.ranges for f in clean.frames])
    m = (r0 < 11.0) & (r0 > 0.1)
    assert abs(np.std(r[m] - r0[m]) / 0.02 - 1.0) < 0.05


def test_write_and_load(tmp_path: Path) -> None:
    res = simulate(_cfg(steps=50, seed=3))
    paths = write_simulation(res, tmp_path / "out")
    assert {p.name for p in paths.values()} == {"log.clf", "truth.tum", "world.npz", "world.png"}
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".")]  # no temp files
    w = load_world(paths["world"])
    assert w.spec == res.world.spec and w.name == "office"
    np.testing.assert_array_equal(w.occupied, res.world.occupied)
    np.testing.assert_array_equal(w.free_space, res.world.free_space)
    np.testing.assert_array_equal(w.start, res.world.start)
    rows = np.loadtxt(paths["truth"], comments="#")
    np.testing.assert_array_equal(rows[:, 0], res.truth.stamps)
    np.testing.assert_array_equal(rows[:, 1:3], res.truth.poses[:, :2])
    np.testing.assert_allclose(2 * np.arctan2(rows[:, 6], rows[:, 7]), res.truth.poses[:, 2], atol=1e-12)
    from PIL import Image

    img = np.asarray(Image.open(paths["image"]))
    assert img.shape == res.world.spec.shape
    np.testing.assert_array_equal(img[::-1] == 0, res.world.occupied)  # +y up
    from slam2d.io.carmen import read_carmen

    log = read_carmen(paths["log"])
    assert len(log) == 50
    np.testing.assert_array_equal(log.frames[7].scan.ranges, res.frames[7].scan.ranges)
    np.testing.assert_array_equal(log.frames[7].odom, res.frames[7].odom)
