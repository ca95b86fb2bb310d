"""The RBPF with per-particle TSDF maps (``maps.map_type: tsdf``): tiled TSDF integration against the
dense kernel, copy-on-write sharing, normal projection and free-space carving against exact
geometry, and on the simulated office world the ATE against the log-odds RBPF and odometry,
determinism, and the final map's surface against the true walls."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from slam2d.analysis.metrics import ate
from slam2d.analysis.surfaces import surface_agreement
from slam2d.config import GridConfig, MapsConfig, build_config
from slam2d.estimator import Estimate, SlamResult
from slam2d.io.run_output import write_run
from slam2d.maps.tiled_tsdf import MIN_COS, TiledTsdf, incidence_cosines
from slam2d.maps.tsdf import TsdfGrid
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.sim.simulate import SimResult, simulate
from tests.maps.conftest import seen_cells

SETS = ["estimator=rbpf", "sim.odom_alpha1=0.1", "sim.odom_alpha3=0.1", "sim.steps=1000"]


@dataclass
class Run:
    sim: SimResult
    result: SlamResult
    processed: list[int]  # indices of the frames the filter matched and integrated


def _run(sets: list[str]) -> Run:
    cfg = build_config(None, sets)
    sim = simulate(cfg.sim)
    processed: list[int] = []

    def on_progress(i: int, e: Estimate) -> None:
        if e.matched:
            processed.append(i - 1)

    out = run_estimator(make_estimator(cfg), sim.frames, on_progress=on_progress)
    return Run(sim, out.result, processed)


@pytest.fixture(scope="module")
def tsdf_run() -> Run:
    return _run([*SETS, "maps.map_type=tsdf"])


def _ate(run: Run) -> float:
    return float(ate(run.result.trajectory, run.sim.truth, align=False)["trans_rmse_m"])


def test_tiled_tsdf_matches_the_dense_tsdf_and_shares_tiles() -> None:
    """Scans integrated into a particle's tiles give the dense TSDF's values and weights exactly;
    after resampling, a write by one particle leaves its sibling's (shared) map unchanged."""
    rng = np.random.default_rng(0)
    mc = MapsConfig()
    tm = TiledTsdf(GridConfig(), mc, 2, center=(0.0, 0.0), tiles=2)
    dense = TsdfGrid.from_config(mc, 0.05)
    for _ in range(5):
        o = rng.uniform(-1, 1, 2)
        a = np.linspace(-np.pi, np.pi, 90, endpoint=False)
        r = rng.uniform(2.0, 6.0) + 0.3 * np.cos(3 * a)  # reaches past the initial 2 x 2 tiles
        ends = o + r[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
        hits = rng.random(90) > 0.1
        tm.integrate(0, o, ends, hits)
        dense.integrate(o, ends, hits)
    t0 = tm.tsdf(0)
    dx, dy = dense.spec.offset_in(t0.spec)
    h, w = dense.spec.shape
    np.testing.assert_array_equal(t0.weights[dy : dy + h, dx : dx + w], dense.weights)
    np.testing.assert_array_equal(t0.values[dy : dy + h, dx : dx + w], dense.values)
    assert t0.weights.sum() == dense.weights.sum() > 0  # nothing written outside
    tm.resample(np.array([0, 0]))
    tm.integrate(1, np.zeros(2), np.array([[3.0, 0.5]]), np.array([True]))
    np.testing.assert_array_equal(tm.tsdf(0).weights, t0.weights)
    assert tm.tsdf(1).weights.sum() > t0.weights.sum()


def _oblique_wall(n: int = 61) -> tuple[np.ndarray, np.ndarray]:
    """Sensor at the origin, returns on the wall ``y = x - 2`` (45 deg to the beams' mean)."""
    a = np.linspace(-0.3, 0.3, n)
    d = np.stack([np.cos(a), np.sin(a)], axis=1)
    r = 2.0 / (d[:, 0] - d[:, 1])  # ray x = r cos a, y = r sin a meets y = x - 2
    return r[:, None] * d, np.ones(n, dtype=bool)


def test_normal_projection_stores_perpendicular_distances() -> None:
    ends, hits = _oblique_wall()
    c = incidence_cosines(ends, hits)
    d = ends / np.linalg.norm(ends, axis=1, keepdims=True)
    true_cos = np.abs(d @ np.array([1.0, -1.0]) / np.sqrt(2.0))
    np.testing.assert_allclose(c[3:-3], np.clip(true_cos[3:-3], MIN_COS, 1.0), atol=1e-6)
    mc = MapsConfig()
    slopes = []
    for cos in (c, None):
        tm = TiledTsdf(GridConfig(), mc, 1, center=(2.0, 0.0), tiles=2)
        tm.integrate(0, np.zeros(2), ends, hits, cos)
        t = tm.tsdf(0)
        iy, ix = np.nonzero(t.observed())
        cx = t.spec.origin_x + (ix + 0.5) * t.spec.resolution
        cy = t.spec.origin_y + (iy + 0.5) * t.spec.resolution
        perp = (cy - cx + 2.0) / np.sqrt(2.0)  # distance to the wall, > 0 on the sensor's side
        inside = (np.abs(perp) < 0.06) & (np.abs(cy) < 0.4)
        assert inside.sum() > 30
        v = t.values[iy, ix][inside].astype(np.float64)
        slopes.append(float(np.polyfit(perp[inside], v, 1)[0]) * mc.tsdf_truncation)
    # the value grows as the perpendicular distance / t with the projection, as the distance along
    # the beam (sqrt(2) x more at 45 deg) without
    assert slopes[0] == pytest.approx(1.0, abs=0.1), slopes
    assert slopes[1] == pytest.approx(np.sqrt(2.0), abs=0.15), slopes


def test_free_space_update_erases_a_surface_that_beams_later_cross() -> None:
    mc = MapsConfig()
    for free in (False, True):
        tm = TiledTsdf(GridConfig(), mc, 1, center=(0.0, 0.0), tiles=2, free_space=free)
        o = np.zeros(2)
        tm.integrate(0, o, np.array([[1.0, 0.0]]), np.array([True]))  # a spurious return at 1 m
        for _ in range(4):  # later beams pass through it and end at the wall at 3 m
            tm.integrate(0, o, np.array([[3.0, 0.0]]), np.array([True]))
        pts = tm.tsdf(0).surface_points()
        near_ghost = np.abs(pts[:, 0] - 1.0) < 0.1
        near_wall = np.abs(pts[:, 0] - 3.0) < 0.05
        assert near_wall.any()
        assert near_ghost.any() != free, (free, pts)


def test_tsdf_rbpf_ate_close_to_log_odds_and_far_below_odometry(tsdf_run: Run) -> None:
    occ = _run(SETS)
    odo = np.array([f.odom for f in tsdf_run.sim.frames])
    odo_err = float(
        ate(type(tsdf_run.sim.truth)(tsdf_run.sim.truth.stamps, odo), tsdf_run.sim.truth, align=False)[
            "trans_rmse_m"
        ]
    )
    err, err_occ = _ate(tsdf_run), _ate(occ)
    # measured: TSDF 0.046 m, log-odds 0.039 m, odometry 1.91 m
    assert err <= 1.5 * err_occ, (err, err_occ)
    assert err <= 0.1 * odo_err, (err, odo_err)
    assert tsdf_run.result.tsdf is not None and occ.result.tsdf is None
    assert tsdf_run.result.stats["processed"] == len(tsdf_run.processed) - 1  # the first is not counted


def test_tsdf_rbpf_map_surface_lies_on_the_true_walls(tsdf_run: Run) -> None:
    """>= 95 % of the wall cells the processed scans saw have a zero crossing of the best
    particle's TSDF within one cell (and >= 90 % of the crossings lie within one cell of a wall);
    the output grid is that TSDF's three-state reading."""
    sim, t = tsdf_run.sim, tsdf_run.result.tsdf
    assert t is not None
    seen = seen_cells(sim, np.array(tsdf_run.processed))
    a = surface_agreement(t.surface_points(), sim.world.occupied, sim.world.spec, seen)
    assert a.n_walls > 1000
    assert a.completeness >= 0.95, a  # measured 95.5 %
    assert a.accuracy >= 0.9, a  # measured 96.7 %
    grid = tsdf_run.result.grid
    assert grid.spec == t.spec
    np.testing.assert_array_equal(grid.three_state(), t.three_state())


def test_tsdf_rbpf_same_seed_same_trajectory_and_writes_its_maps(tmp_path: Path) -> None:
    sets = ["estimator=rbpf", "sim.steps=300", "seed=3", "rbpf.n_particles=8", "maps.map_type=tsdf"]
    ra = _run(sets).result
    b = _run(sets).result.trajectory.poses
    np.testing.assert_array_equal(ra.trajectory.poses, b)
    d = write_run(tmp_path / "run", ra, build_config(None, sets), {})
    for name in ("map.png", "map.pgm", "map.yaml", "map_tsdf.png", "map_tsdf.pgm", "map_tsdf.yaml"):
        assert (d / name).is_file(), name
