"""Multiscan landmark SLAM: landmarks against the true walls, determinism, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slam2d.config import build_config
from slam2d.errors import ConfigError, EstimatorError
from slam2d.filters.fastslam import MultiscanSlam
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.sim.simulate import simulate
from slam2d.sim.sparse_world import rectilinear_floor
from slam2d.types import Frame

SPARSE = ["sim.beams=5", "sim.max_range=5.0"]
EXACT_ODOM = ["sim.odom_alpha1=0", "sim.odom_alpha2=0", "sim.odom_alpha3=0", "sim.odom_alpha4=0"]


def _faces(occ: np.ndarray, origin: float, res: float, axis: int, min_cells: int = 20) -> np.ndarray:
    """Coordinates (m) of cell boundaries where at least ``min_cells`` cells change occupancy."""
    change = occ[1:, :] != occ[:-1, :] if axis == 0 else occ[:, 1:] != occ[:, :-1]
    counts = change.sum(axis=1 - axis)
    idx = np.flatnonzero(counts >= min_cells) + 1
    return origin + idx * res


@pytest.mark.parametrize("reestimate", [False, True])
def test_landmarks_lie_on_true_walls_with_good_odometry(reestimate: bool) -> None:
    """Exact odometry and a filter told it is good (alphas 1e-6, tiny floors): every
    well-determined landmark of the best particle is a true wall face: angle within 1.5 deg of a
    multiple of 90 deg, offset within 6 cm of a face of the truth grid (at the robot's mean
    position). This checks extraction,
    association and the landmark EKFs; with the filter assuming the simulator's noise the
    landmarks inherit each multiscan's keyframe uncertainty (about 4 deg per 2.5 m) instead.
    With ``reestimate`` the landmark updates are redone after the roughening moves."""
    small = [f"motion.alpha{i}=1e-6" for i in range(1, 5)] + [
        "motion.min_std_xy=1e-5",
        "motion.min_std_theta=1e-5",
    ]
    cfg = build_config(
        None,
        [
            *SPARSE,
            *EXACT_ODOM,
            *small,
            "sim.steps=600",
            "multiscan.n_particles=20",
            f"multiscan.reestimate={str(reestimate).lower()}",
        ],
    )
    world = rectilinear_floor(np.random.default_rng(0))
    sim = simulate(cfg.sim, world=world)
    est = MultiscanSlam(cfg)
    run_estimator(est, sim.frames)
    best = int(np.argmax(est.logw))
    n = int(est.maps.count[best])
    mean = est.maps.mean[best, :n]
    sd_a = np.sqrt(est.maps.cov[best, :n, 1, 1])
    good = sd_a < math.radians(1.0)
    assert good.sum() >= 6
    s = world.spec
    ys = _faces(world.occupied, s.origin_y, s.resolution, 0)
    xs = _faces(world.occupied, s.origin_x, s.resolution, 1)
    cx, cy = sim.truth.poses[:, :2].mean(axis=0)
    for r, a in mean[good]:
        k = round(a / (math.pi / 2))
        assert abs(a - k * math.pi / 2) < math.radians(1.5)
        # x cos a + y sin a = r, evaluated at the mean position of the robot
        face = (r - cx * math.cos(a)) / math.sin(a) if k % 2 else (r - cy * math.sin(a)) / math.cos(a)
        ref = ys if k % 2 else xs
        assert np.min(np.abs(ref - face)) < 0.06, (r, a)


def test_same_seed_same_result_and_seed_matters() -> None:
    cfg = build_config(None, [*SPARSE, "sim.steps=300", "multiscan.n_particles=20", "estimator=multiscan"])
    sim = simulate(cfg.sim, world=rectilinear_floor(np.random.default_rng(1)))
    a = run_estimator(make_estimator(cfg), sim.frames).result.trajectory.poses
    b = run_estimator(make_estimator(cfg), sim.frames).result.trajectory.poses
    np.testing.assert_array_equal(a, b)
    other = build_config(None, [*SPARSE, "sim.steps=300", "multiscan.n_particles=20", "multiscan.seed=5"])
    c = run_estimator(MultiscanSlam(other), sim.frames).result.trajectory.poses
    assert not np.array_equal(a, c)


def test_bad_config_and_bad_odometry_are_clear_errors() -> None:
    with pytest.raises(ConfigError, match=r"multiscan\.n_particles"):
        build_config(None, ["multiscan.n_particles=0"])
    with pytest.raises(ConfigError, match=r"multiscan\.proposal"):
        build_config(None, ["multiscan.proposal=magic"])
    cfg = build_config(None, [*SPARSE, "sim.steps=20"])
    sim = simulate(cfg.sim, world=rectilinear_floor(np.random.default_rng(0)))
    est = MultiscanSlam(cfg)
    est.update(sim.frames[0])
    bad = Frame(1, sim.frames[1].scan, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(EstimatorError, match="non-finite odometry"):
        est.update(bad)


def test_first_multiscan_is_the_heading_anchor() -> None:
    """The first multiscan ends after ``first_multiscan`` scans, the later ones every
    ``multiscan`` scans (beliefs are recorded at those scans' stamps; turn splitting off)."""
    fixed = ["multiscan.n_particles=10", "multiscan.multiscan=50", "multiscan.max_turn_deg=0"]
    cfg = build_config(None, [*SPARSE, "sim.steps=215", *fixed])
    sim = simulate(cfg.sim, world=rectilinear_floor(np.random.default_rng(0)))
    stamps = np.array([f.stamp for f in sim.frames])
    est = MultiscanSlam(cfg)
    run_estimator(est, sim.frames)
    np.testing.assert_array_equal(est.beliefs()[0], stamps[[14, 64, 114, 164, 214]])
    plain = MultiscanSlam(build_config(None, [*SPARSE, *fixed, "multiscan.first_multiscan=50"]))
    run_estimator(plain, sim.frames)
    np.testing.assert_array_equal(plain.beliefs()[0], stamps[[49, 99, 149, 199]])


def test_a_turn_ends_the_multiscan() -> None:
    """With ``max_turn_deg`` a multiscan also ends once the odometry has turned that much within
    it (summed absolute yaw steps), and never later than ``multiscan`` scans."""
    cfg = build_config(None, [*SPARSE, "sim.steps=400", "multiscan.n_particles=10"])
    sim = simulate(cfg.sim, world=rectilinear_floor(np.random.default_rng(0)))
    stamps = np.array([f.stamp for f in sim.frames])
    yaw = np.array([f.odom[2] for f in sim.frames])
    steps = np.abs(np.angle(np.exp(1j * np.diff(yaw))))
    est = MultiscanSlam(cfg)
    run_estimator(est, sim.frames)
    ends = np.searchsorted(stamps, est.beliefs()[0])
    expected = []
    start, turned, size = 0, 0.0, cfg.multiscan.first_multiscan
    for k in range(1, 400):
        turned += steps[k - 1]
        if k - start + 1 >= size or turned >= np.radians(cfg.multiscan.max_turn_deg):
            expected.append(k)
            start, turned, size = k + 1, 0.0, cfg.multiscan.multiscan
    np.testing.assert_array_equal(ends, expected)
    assert len(expected) > 400 // cfg.multiscan.multiscan + 1  # the turns did split some
