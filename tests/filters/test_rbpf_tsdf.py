"""The RBPF with per-particle TSDF maps (``maps.map_type: tsdf``) on the simulated office world:
tiled TSDF integration against the dense kernel, copy-on-write sharing, ATE against the log-odds
RBPF and odometry, determinism, and the final map's surface against the true walls."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from slam2d.analysis.metrics import ate
from slam2d.analysis.surfaces import surface_agreement
from slam2d.config import GridConfig, MapsConfig, build_config
from slam2d.estimator import Estimate, SlamResult
from slam2d.maps.tiled_tsdf import TiledTsdf
from slam2d.maps.tsdf import TsdfGrid
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.sim.simulate import SimResult, simulate
from tests.maps.conftest import seen_cells

SETS = ["estimator=rbpf", "sim.odom_alpha1=0.1", "sim.odom_alpha3=0.1", "sim.steps=800"]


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


def test_tsdf_rbpf_ate_close_to_log_odds_and_far_below_odometry(tsdf_run: Run) -> None:
    occ = _run(SETS)
    odo = np.array([f.odom for f in tsdf_run.sim.frames])
    odo_err = float(
        ate(type(tsdf_run.sim.truth)(tsdf_run.sim.truth.stamps, odo), tsdf_run.sim.truth, align=False)[
            "trans_rmse_m"
        ]
    )
    err, err_occ = _ate(tsdf_run), _ate(occ)
    # measured: TSDF 0.031 m, log-odds 0.053 m, odometry 0.84 m
    assert err <= 1.5 * err_occ, (err, err_occ)
    assert err <= 0.1 * odo_err, (err, odo_err)
    assert tsdf_run.result.tsdf is not None and occ.result.tsdf is None
    assert tsdf_run.result.stats["processed"] == len(tsdf_run.processed) - 1  # the first is not counted


def test_tsdf_rbpf_map_surface_lies_on_the_true_walls(tsdf_run: Run) -> None:
    """>= 95 % of the wall cells the processed scans saw have a zero crossing of the best
    particle's TSDF within one cell (and >= 95 % of the crossings lie within one cell of a wall);
    the output grid is that TSDF's three-state reading."""
    sim, t = tsdf_run.sim, tsdf_run.result.tsdf
    assert t is not None
    seen = seen_cells(sim, np.array(tsdf_run.processed))
    a = surface_agreement(t.surface_points(), sim.world.occupied, sim.world.spec, seen)
    assert a.n_walls > 1000
    assert a.completeness >= 0.95, a  # measured 95.6 %
    assert a.accuracy >= 0.95, a  # measured 96.8 %
    grid = tsdf_run.result.grid
    assert grid.spec == t.spec
    np.testing.assert_array_equal(grid.three_state(), t.three_state())


def test_tsdf_rbpf_same_seed_same_trajectory() -> None:
    sets = ["estimator=rbpf", "sim.steps=300", "seed=3", "rbpf.n_particles=8", "maps.map_type=tsdf"]
    a = _run(sets).result.trajectory.poses
    b = _run(sets).result.trajectory.poses
    np.testing.assert_array_equal(a, b)
