"""MAP occupancy grid (seed 003 Fig. 5): exact on a single wall, beats the log-odds grid with a noisy
sensor on the simulated office, support and memory guards, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.analysis.metrics import map_error
from slam2d.config import MapsConfig, build_config
from slam2d.errors import ConfigError
from slam2d.maps.map_estimate import map_occupancy_grid
from slam2d.maps.rebuild import build_map
from slam2d.maps.world_scans import WorldScan
from slam2d.sim.simulate import SimResult
from tests.maps.conftest import truth_scans

RES = 0.05


def wall_scans(wall_x: float = 2.0) -> list[WorldScan]:
    """Noise-free scans of the wall ``x = wall_x`` (|y| < 3) from three positions."""
    out = []
    for oy in (-0.5, 0.0, 0.5):
        a = np.linspace(-0.8, 0.8, 121)
        r = (wall_x - 0.02) / np.cos(a)
        ends = np.stack([0.02 + r * np.cos(a), oy + r * np.sin(a)], axis=1)
        out.append(WorldScan(np.array([0.02, oy]), ends, np.ones(a.shape[0], dtype=bool), 10.0))
    return out


def test_single_wall_is_recovered_exactly() -> None:
    est = map_occupancy_grid(wall_scans(2.015), RES, MapsConfig(map_sigma=0.02))
    assert est.converged
    occ_xy = est.spec.cell_to_world(np.argwhere(est.state == 1)[:, ::-1])
    assert occ_xy.shape[0] > 40
    # every occupied cell is the column holding the wall face (x in [2.0, 2.05)), nothing in front
    np.testing.assert_allclose(occ_xy[:, 0], 2.025, atol=1e-9)
    free_xy = est.spec.cell_to_world(np.argwhere(est.state == 0)[:, ::-1])
    assert free_xy[:, 0].max() < 2.0
    # cells behind the wall are traced (up to 4 sigma past the returns) but no beam decides them
    known_xy = est.spec.cell_to_world(np.argwhere(est.state >= 0)[:, ::-1])
    assert known_xy[:, 0].max() == pytest.approx(2.025)


def test_map_grid_beats_log_odds_with_a_noisy_sensor(noisy_sim: SimResult) -> None:
    scans = truth_scans(noisy_sim)
    cfg = build_config({}, ["maps.map_sigma=0.1"])  # the forward model knows the sensor's noise
    w = noisy_sim.world
    errs = {}
    for method in ("map", "logodds"):
        b = build_map(method, scans, cfg)
        errs[method] = map_error(b.state, b.spec, w.occupied, w.spec, tolerance_cells=1).error_fraction
    assert errs["map"] <= errs["logodds"]
    assert errs["map"] < 0.008


def test_support_threshold_and_determinism(office_sim: SimResult) -> None:
    scans = truth_scans(office_sim)[:20]
    one = map_occupancy_grid(scans, RES, MapsConfig(map_min_support=1))
    two = map_occupancy_grid(scans, RES, MapsConfig(map_min_support=2))
    again = map_occupancy_grid(scans, RES, MapsConfig(map_min_support=2))
    np.testing.assert_array_equal(two.state, again.state)
    known1, known2 = one.state >= 0, two.state >= 0
    assert known2.sum() < known1.sum() and not np.any(known2 & ~known1)
    # where both decide, they agree (the support only hides cells)
    np.testing.assert_array_equal(one.state[known2], two.state[known2])
    w = office_sim.world
    assert map_error(two.state, two.spec, w.occupied, w.spec, tolerance_cells=1).error_fraction < 0.01


def test_too_many_incidences_is_a_config_error(office_sim: SimResult) -> None:
    with pytest.raises(ConfigError, match=r"maps\.map_max_incidences"):
        map_occupancy_grid(truth_scans(office_sim), RES, MapsConfig(map_max_incidences=1000))
