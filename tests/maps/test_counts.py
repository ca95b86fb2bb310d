"""Hit/miss counting map (seed 003 §4.3.1): exact counts along beams, growth, the office walls."""

from __future__ import annotations

import numpy as np

from slam2d.analysis.metrics import map_error
from slam2d.analysis.surfaces import wall_cells
from slam2d.maps.counts import CountingGrid
from slam2d.maps.grid import GridSpec
from slam2d.sim.simulate import SimResult
from tests.maps.conftest import truth_scans

RES = 0.05


def test_a_beam_misses_every_cell_before_its_end_and_hits_the_end() -> None:
    spec = GridSpec(RES, -0.5, -0.5, 60, 20)
    g = CountingGrid(spec)
    o = np.array([0.025, 0.025])
    g.integrate(o, np.array([[1.025, 0.025]]), np.array([True]))
    assert g.spec == spec  # no growth needed
    iy, ix = 10, 10  # the cell of o
    np.testing.assert_array_equal(g.misses[iy, ix : ix + 20], np.ones(20))
    assert g.hits[iy, ix + 20] == 1 and g.misses[iy, ix + 20] == 0
    assert g.hits.sum() == 1 and g.misses.sum() == 20
    # a no-return beam: misses only, its end cell included
    g.integrate(o, np.array([[1.025, 0.025]]), np.array([False]))
    np.testing.assert_array_equal(g.misses[iy, ix : ix + 21], [2] * 20 + [1])
    assert g.hits.sum() == 1
    p = g.probability_with_unknown()
    assert p[iy, ix + 20] == 0.5 and p[iy, ix] == 0.0 and np.isnan(p[0, 0])
    s5, s6 = g.three_state(0.5), g.three_state(0.6)
    assert s5[iy, ix + 20] == 1 and s6[iy, ix + 20] == 0 and s5[0, 0] == -1


def test_growth_keeps_the_counts() -> None:
    g = CountingGrid.empty(RES)
    g.integrate(np.zeros(2), np.array([[1.0, 0.0]]), np.array([True]))
    g.integrate(np.zeros(2), np.array([[-9.0, 7.0]]), np.array([True]))
    assert g.hits.sum() == 2
    c = g.spec.world_to_cell(np.array([[1.0, 0.0]]))[0]
    assert g.hits[c[1], c[0]] == 1


def test_office_hit_fractions_mark_the_walls(office_sim: SimResult) -> None:
    scans = truth_scans(office_sim)
    g = CountingGrid.empty(RES)
    for s in scans:
        g.integrate(s.origin, s.ends, s.hits)
    n_returns = sum(int(s.hits.sum()) for s in scans)
    assert g.hits.sum() == n_returns  # every return counted once, inside the grown grid
    w = office_sim.world
    err = map_error(g.three_state(0.3), g.spec, w.occupied, w.spec, tolerance_cells=1)
    assert err.error_fraction < 0.01
    # the hit fraction is high on wall faces and ~0 in the free space the robot drove through
    p = g.probability_with_unknown()
    centres = g.spec.cell_to_world(np.argwhere(np.isfinite(p))[:, ::-1])
    tc = w.spec.world_to_cell(centres)
    inside = w.spec.contains(tc)
    vals = p[np.isfinite(p)][inside]
    tc = tc[inside]
    on_wall = wall_cells(w.occupied)[tc[:, 1], tc[:, 0]]
    in_free = w.free_space[tc[:, 1], tc[:, 0]]
    assert np.median(vals[on_wall]) > 0.5
    assert np.mean(vals[in_free]) < 0.01
