"""TSDF: the running average, sub-cell zero crossings, surfaces on the simulated office against the
truth walls (default, 360-degree off-centre and noisy lasers), the estimator switch, the image."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from slam2d.analysis.surfaces import surface_agreement
from slam2d.config import MapsConfig, SimConfig, build_config
from slam2d.io.maps import write_tsdf_png
from slam2d.io.run_output import write_run
from slam2d.maps.grid import GridSpec
from slam2d.maps.rebuild import build_tsdf, frames_on_trajectory
from slam2d.maps.tsdf import TsdfGrid
from slam2d.maps.world_scans import world_scans
from slam2d.pipeline import make_estimator, run_estimator
from slam2d.sim.simulate import SimResult, simulate
from tests.maps.conftest import seen_cells, truth_keyframes, truth_scans

RES = 0.05


def wall_scan(wall_x: float, origin: tuple[float, float], n: int = 181) -> tuple[np.ndarray, np.ndarray]:
    """End points ``(n, 2)`` of beams from ``origin`` onto the vertical wall ``x = wall_x`` (exact)."""
    a = np.linspace(-0.9, 0.9, n)
    r = (wall_x - origin[0]) / np.cos(a)
    ends = np.stack([origin[0] + r * np.cos(a), origin[1] + r * np.sin(a)], axis=1)
    return ends, np.ones(n, dtype=bool)


def test_zero_crossings_find_an_off_lattice_wall_to_a_fraction_of_a_cell() -> None:
    t = TsdfGrid(GridSpec(RES, -1.0, -3.0, 100, 120), truncation=0.1)
    for oy in (-0.5, 0.0, 0.5):
        ends, hits = wall_scan(2.013, (0.0, oy))
        t.integrate(np.array([0.0, oy]), ends, hits)
    pts = t.surface_points()
    assert pts.shape[0] > 50
    err = np.abs(pts[:, 0] - 2.013)
    assert np.median(err) < 0.1 * RES  # sub-cell: a tenth of a cell
    assert err.max() < 0.5 * RES
    # values: positive in front, negative behind, clipped to [-1, 1]
    iy = int((0.0 + 3.0) / RES)
    row = t.values[iy]
    xs = -1.0 + (np.arange(100) + 0.5) * RES
    band = t.observed()[iy]
    assert np.all(row[band & (xs < 2.013)] > 0) and np.all(row[band & (xs > 2.013)] < 0)
    np.testing.assert_allclose(row[band], np.clip((2.013 - xs[band]) / 0.1, -1, 1), atol=0.02)


def test_running_average_and_weights() -> None:
    spec = GridSpec(RES, -1.0, -1.0, 80, 40)
    t = TsdfGrid(spec, truncation=0.2)
    o = np.array([0.0, 0.0])
    t.integrate(o, np.array([[2.0, 0.0]]), np.array([True]))
    t.integrate(o, np.array([[2.1, 0.0]]), np.array([True]))
    t.integrate(o, np.array([[2.0, 0.0]]), np.array([False]))  # no return: ignored
    ix, iy = spec.world_to_cell(np.array([[1.975, 0.0]]))[0]
    # cell centre x = 1.975: tsdf 0.025 / 0.2 and 0.125 / 0.2, averaged with weight 1 each
    assert t.weights[iy, ix] == pytest.approx(2.0)
    assert t.values[iy, ix] == pytest.approx((0.125 + 0.625) / 2, abs=1e-5)
    with pytest.raises(ValueError, match="finite"):
        t.integrate(o, np.array([[np.nan, 0.0]]), np.array([True]))


def test_grid_grows_and_keeps_values() -> None:
    t = TsdfGrid.from_config(MapsConfig(), RES)
    t.integrate(np.zeros(2), np.array([[1.0, 0.0]]), np.array([True]))
    before = t.surface_points()
    t.integrate(np.array([10.0, 10.0]), np.array([[14.0, 10.0]]), np.array([True]))
    assert t.spec.width * RES > 14.0
    after = t.surface_points()
    assert any(np.allclose(p, before[0]) for p in after)


def _surface(sim: SimResult) -> tuple[float, float]:
    t = build_tsdf(truth_scans(sim), build_config({}))
    seen = seen_cells(sim, truth_keyframes(sim))
    a = surface_agreement(t.surface_points(), sim.world.occupied, sim.world.spec, seen)
    return a.completeness, a.accuracy


def test_office_surfaces_lie_on_the_true_walls(office_sim: SimResult) -> None:
    completeness, accuracy = _surface(office_sim)
    assert completeness >= 0.95
    assert accuracy >= 0.95


@pytest.mark.parametrize(
    "sim_cfg",
    [
        SimConfig(steps=200, seed=2, beams=360, fov_deg=360.0, laser_offset_x=0.25),
        SimConfig(steps=200, seed=3, range_noise=0.03),
    ],
    ids=["360-beams-off-centre", "3cm-noise"],
)
def test_surfaces_generalise(sim_cfg: SimConfig) -> None:
    completeness, accuracy = _surface(simulate(sim_cfg))
    assert completeness >= 0.95
    assert accuracy >= 0.95


def test_estimator_switch_adds_the_tsdf_and_leaves_the_run_unchanged(tmp_path: object) -> None:
    sets = ["estimator=graph", "sim.steps=150"]
    base = build_config({}, sets)
    sim = simulate(base.sim)
    plain = run_estimator(make_estimator(base), sim.frames).result
    cfg = build_config({}, [*sets, "maps.map_type=tsdf"])
    res = run_estimator(make_estimator(cfg), sim.frames).result
    assert plain.tsdf is None and res.tsdf is not None
    np.testing.assert_array_equal(plain.trajectory.poses, res.trajectory.poses)
    np.testing.assert_array_equal(plain.grid.logodds, res.grid.logodds)
    # the TSDF is the one of the estimated trajectory and it lies on the walls
    frames, poses = frames_on_trajectory(sim.frames, res.trajectory.stamps, res.trajectory.poses)
    again = build_tsdf(world_scans(frames, poses, cfg.laser), cfg)
    np.testing.assert_array_equal(again.values, res.tsdf.values)
    a = surface_agreement(res.tsdf.surface_points(), sim.world.occupied, sim.world.spec, seen_cells(sim))
    assert a.completeness >= 0.95 and a.accuracy >= 0.95
    from pathlib import Path

    d = write_run(Path(str(tmp_path)) / "run", res, cfg, {})
    for name in ("map_tsdf.png", "map_tsdf.pgm", "map_tsdf.yaml", "map.png"):
        assert (d / name).is_file()


def test_tsdf_png_colours_and_surface(tmp_path: object) -> None:
    from pathlib import Path

    spec = GridSpec(RES, 0.0, 0.0, 4, 3)
    v = np.array([[1.0, 0.5, -0.5, -1.0]] * 3, dtype=np.float32)
    obs = np.ones(spec.shape, dtype=bool)
    obs[2, 3] = False
    surf = np.zeros(spec.shape, dtype=bool)
    surf[0, 1] = True
    p = Path(str(tmp_path)) / "t.png"
    write_tsdf_png(p, v, obs, spec, surf)
    img = np.asarray(Image.open(p))
    assert img.shape == (3, 4, 3)
    # image row 0 is the highest y (grid row 2)
    assert tuple(img[0, 3]) == (128, 128, 128)  # unobserved
    assert tuple(img[2, 1]) == (0, 0, 0)  # surface cell at grid (iy 0, ix 1)
    assert img[1, 0, 2] > img[1, 0, 0]  # +1: blue
    assert img[1, 3, 0] > img[1, 3, 2]  # -1: red
