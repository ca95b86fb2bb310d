"""PointGrid: exact nearest neighbours, the same answers as scipy's cKDTree."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from slam2d.matching.nearest import PointGrid


@pytest.mark.parametrize("bucket", [0.02, 0.1, 0.5])
@pytest.mark.parametrize("bound", [0.05, 0.3, 1.5, np.inf])
def test_same_neighbours_and_distances_as_kdtree(bucket: float, bound: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        pts = rng.uniform(-3.0, 3.0, (int(rng.integers(1, 400)), 2)) * rng.uniform(0.1, 2.0)
        q = rng.uniform(-4.0, 4.0, (int(rng.integers(1, 100)), 2))
        d_grid, i_grid = PointGrid(pts, bucket).query(q, bound)
        d_tree, i_tree = cKDTree(pts).query(q, k=1, distance_upper_bound=bound)
        np.testing.assert_array_equal(d_grid, d_tree)
        np.testing.assert_array_equal(i_grid, i_tree)


def test_walls_far_queries_and_empty_grid() -> None:
    x = np.linspace(0.0, 10.0, 201)
    walls = np.vstack([np.column_stack([x, np.zeros_like(x)]), np.column_stack([x, np.full_like(x, 2.0)])])
    grid = PointGrid(walls)
    d, i = grid.query(np.array([[5.01, 0.2], [5.0, 1.9], [50.0, 50.0]]), 0.3)
    assert i[0] == 100 and d[0] == pytest.approx(np.hypot(0.01, 0.2))
    assert i[1] == 201 + 100 and d[1] == pytest.approx(0.1)
    assert np.isinf(d[2]) and i[2] == walls.shape[0]
    d, i = PointGrid(np.zeros((0, 2))).query(np.ones((3, 2)), 1.0)
    assert np.all(np.isinf(d)) and np.all(i == 0)
    with pytest.raises(ValueError, match="bucket"):
        PointGrid(walls, 0.0)
