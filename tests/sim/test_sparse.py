"""Sparse-sensor readings (seed-000 beam model): statistics against the spec on known worlds."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from slam2d.config import build_config
from slam2d.maps.grid import GridSpec
from slam2d.sensors.specs import SensorSpec, sensor_spec
from slam2d.sim.lidar import cast_rays_batch
from slam2d.sim.simulate import simulate, simulate_scans
from slam2d.sim.sparse import beam_cells, sparse_scans

RES = 0.1


def _probe(**kw: float) -> SensorSpec:
    """A one-beam sensor along +x (no noise, no misclassification unless given)."""
    base = dataclasses.replace(
        sensor_spec("ir_ring5"),
        name="probe",
        beams=1,
        angles=(0.0,),
        beam_width=0.0,
        angle_noise=0.0,
        range_noise=0.0,
        eps_empty=0.0,
        eps_full=0.0,
        max_range=4.0,
    )
    return dataclasses.replace(base, **kw)


def _wall_world(wall_ix: int) -> tuple[np.ndarray, GridSpec]:
    occ = np.zeros((40, 60), dtype=bool)
    occ[:, wall_ix] = True  # one cell thick, nothing behind within range
    return occ, GridSpec(RES, 0.0, 0.0, 60, 40)


def _poses(k: int) -> np.ndarray:
    # sensor at the centre of cell (ix=5, iy=20), facing +x: the beam crosses the wall in one cell
    return np.tile([5.5 * RES, 20.5 * RES, 0.0], (k, 1))


def test_ideal_narrow_beam_is_the_exact_ray_cast() -> None:
    rng = np.random.default_rng(0)
    occ = rng.random((80, 90)) < 0.05
    spec = GridSpec(0.05, -1.0, 2.0, 90, 80)
    poses = np.column_stack([rng.uniform(-0.8, 3.2, 40), rng.uniform(2.2, 5.8, 40), rng.uniform(-3, 3, 40)])
    sick = dataclasses.replace(sensor_spec("sick_lms200"), beam_width=0.0, eps_full=0.0, eps_empty=0.0)
    sick = dataclasses.replace(sick, range_noise=0.0)
    got = sparse_scans(occ, spec, poses, sick, rng)
    want = cast_rays_batch(occ, spec, poses, sick.beam_angles, sick.max_range)
    assert np.array_equal(np.isfinite(got), np.isfinite(want))
    assert np.allclose(got[np.isfinite(got)], want[np.isfinite(want)], atol=1e-12)


def test_miss_rate_matches_eps_full() -> None:
    occ, spec = _wall_world(30)
    k = 20000
    r = sparse_scans(occ, spec, _poses(k), _probe(eps_full=0.3), np.random.default_rng(1))[:, 0]
    hit = np.isfinite(r)
    assert np.allclose(r[hit], 2.45)  # the wall cell's near face: 30 - 5.5 cells
    miss = 1.0 - hit.mean()
    assert abs(miss - 0.3) < 4.0 * math.sqrt(0.3 * 0.7 / k)


def test_false_detections_match_eps_empty() -> None:
    occ = np.zeros((40, 60), dtype=bool)
    spec = GridSpec(RES, 0.0, 0.0, 60, 40)
    k, eps = 20000, 0.02
    r = sparse_scans(occ, spec, _poses(k), _probe(eps_empty=eps), np.random.default_rng(2))[:, 0]
    # the beam crosses the cells ix = 5 .. 45 (entered at 0, 0.05, 0.15, ... <= 4 m): 41 cells
    n_cells = 41
    p_none = (1.0 - eps) ** n_cells
    none = np.mean(~np.isfinite(r))
    assert abs(none - p_none) < 4.0 * math.sqrt(p_none * (1 - p_none) / k)
    # a false detection is at the entry distance of a cell: geometric in the cell index
    idx = np.round((r[np.isfinite(r)] + 0.05) / RES).astype(int)
    counts = np.bincount(idx, minlength=n_cells)[:n_cells]
    expect = k * eps * (1.0 - eps) ** np.arange(n_cells)
    assert abs(counts[:10].sum() - expect[:10].sum()) < 4.0 * math.sqrt(expect[:10].sum())


def test_range_noise_is_uniform_within_sigma_r() -> None:
    occ, spec = _wall_world(30)
    k, sigma = 20000, 0.05
    r = sparse_scans(occ, spec, _poses(k), _probe(range_noise=sigma), np.random.default_rng(3))[:, 0]
    err = r - 2.45
    assert np.all(np.abs(err) <= sigma + 1e-12)
    assert abs(err.mean()) < 4.0 * sigma / math.sqrt(3 * k)
    assert err.std() == pytest.approx(sigma / math.sqrt(3.0), rel=0.03)


def test_wide_beam_reads_the_nearest_obstacle_in_its_cone() -> None:
    occ = np.zeros((60, 60), dtype=bool)
    occ[40, 30] = True  # one post 1.0 m away, 30 deg to the left of the beam axis
    spec = GridSpec(RES, 0.0, 0.0, 60, 60)
    pose = np.array([[3.05, 3.05, math.radians(60.0)]])  # post due north (90 deg), axis at 60 deg
    rng = np.random.default_rng(4)
    narrow = sparse_scans(occ, spec, pose, _probe(beam_width=math.radians(20)), rng)[0, 0]
    wide = sparse_scans(occ, spec, pose, _probe(beam_width=math.radians(35)), rng)[0, 0]
    assert not np.isfinite(narrow)
    assert 0.9 < wide < 1.0  # entered within the post's cell, about 1 m from the sensor


def test_beam_cells_follow_the_cone_area() -> None:
    for half in (0.1, 0.5, 1.5):
        cells, dist = beam_cells((200, 200), (100.0, 100.0), 0.3, half, 60.0, centre=True)
        assert np.all(np.diff(dist) >= 0.0) and dist[-1] <= 60.0
        assert len(cells) == pytest.approx(half * 60.0**2, rel=0.05)  # sector area in cells


def test_same_generator_state_same_readings() -> None:
    occ, spec = _wall_world(30)
    s = _probe(eps_full=0.2, eps_empty=0.01, range_noise=0.02, angle_noise=0.1)
    a = sparse_scans(occ, spec, _poses(50), s, np.random.default_rng(9))
    b = sparse_scans(occ, spec, _poses(50), s, np.random.default_rng(9))
    assert np.array_equal(a, b)


def test_rates_are_rescaled_to_the_grid_cell() -> None:
    # a 0.1 m thick wall on a 0.05 m grid is two cells: each misses with eps_F^(1/2)
    occ = np.zeros((80, 120), dtype=bool)
    occ[:, 60:62] = True
    spec = GridSpec(0.05, 0.0, 0.0, 120, 80)
    k = 20000
    pose = np.tile([10.5 * 0.05, 40.5 * 0.05, 0.0], (k, 1))
    r = sparse_scans(occ, spec, pose, _probe(eps_full=0.3), np.random.default_rng(5))[:, 0]
    miss = np.mean(~np.isfinite(r))
    assert abs(miss - 0.3) < 4.0 * math.sqrt(0.3 * 0.7 / k)
    raw = sparse_scans(occ, spec, pose, _probe(eps_full=0.3), np.random.default_rng(5), rate_cell=None)
    assert abs(np.mean(~np.isfinite(raw)) - 0.09) < 4.0 * math.sqrt(0.09 * 0.91 / k)


def test_simulator_runs_a_catalogue_sensor() -> None:
    cfg = build_config(overrides=["sim.sensor=ir_ring5", "sim.steps=50"]).sim
    res = simulate(cfg)
    ring = sensor_spec("ir_ring5")
    scan = res.frames[0].scan
    assert np.allclose(scan.angles, ring.beam_angles) and scan.range_max == ring.max_range
    assert scan.range_min == ring.min_range
    # poses near walls (the planner keeps the robot farther than the IR range from walls)
    world = res.world
    clear = world.clearance()
    iy, ix = np.nonzero(world.free_space & (clear > 0.2) & (clear < 0.5))
    rng = np.random.default_rng(6)
    pick = rng.choice(iy.size, 3000, replace=False)
    xy = np.column_stack(
        [world.spec.origin_x + (ix[pick] + 0.5) * 0.05, world.spec.origin_y + (iy[pick] + 0.5) * 0.05]
    )
    poses = np.column_stack([xy, rng.uniform(-math.pi, math.pi, xy.shape[0])])
    ranges, _, _ = simulate_scans(world, poses, cfg, rng)
    truth = cast_rays_batch(world.occupied, world.spec, poses, ring.beam_angles, ring.max_range)
    near = np.isfinite(truth) & (truth < 0.7)
    assert near.sum() > 1000
    got = ranges[near]
    seen = got < ring.max_range
    # a wall on the axis within range is seen unless every cell of it misses
    assert seen.mean() > 1.0 - ring.eps_full - 0.01
    # the cone sees the nearest wall within +-2.5 deg: a reading lies beyond the axis hit by more
    # than sigma_r only where wall cells were missed (each 0.05 m cell with eps_F^(1/2)), and
    # behind the wall (more than 0.15 m) only where the wall was missed as a whole
    excess = got[seen] - truth[near][seen] - ring.range_noise
    assert np.mean(excess > 1e-9) < math.sqrt(ring.eps_full) + 0.01
    assert np.mean(excess > 0.15) < ring.eps_full + 0.01
    assert np.median(np.abs(got[seen] - truth[near][seen])) < 0.02
    # beams with nothing within range: false returns at about 1 - (1 - eps_E)^(cells in the cone)
    far = ~np.isfinite(cast_rays_batch(world.occupied, world.spec, poses, ring.beam_angles, 1.0))
    assert 0.0 < np.mean(ranges[far] < ring.max_range) < 0.1
