"""Local maps: the cell hash table fuses repeated hits; the store finds maps by distance."""

from __future__ import annotations

import numpy as np

from slam2d import geometry
from slam2d.matching.local_maps import CellHash, LocalMap, LocalMapStore, fuse_cells


def test_cell_hash_fuses_repeated_hits() -> None:
    rng = np.random.default_rng(0)
    wall = np.column_stack([np.linspace(0.0, 2.0, 200), np.full(200, 1.01)])
    table = CellHash(0.05)
    scans = [wall + rng.normal(0.0, 0.002, wall.shape) for _ in range(5)]  # five scans of one wall
    for scan in scans:
        table.add(scan)
    pts, counts = table.points()
    assert len(table) == pts.shape[0] <= 45  # 2 m of wall in 5 cm cells (+ boundary cells)
    assert counts.sum() == 1000
    assert np.all(np.abs(pts[:, 1] - 1.01) < 0.01)  # fused points are the means of their hits
    ref, ref_counts = fuse_cells(np.vstack(scans), 0.05)  # all at once = one at a time
    np.testing.assert_allclose(ref, pts)
    np.testing.assert_array_equal(ref_counts, counts)


def test_cell_hash_handles_negative_coordinates() -> None:
    table = CellHash(0.1)
    table.add(np.array([[-0.05, -0.05], [0.05, 0.05], [-0.04, -0.06]]))
    _, counts = table.points()
    assert sorted(counts.tolist()) == [1, 2]


def test_local_map_keeps_cells_within_radius() -> None:
    table = CellHash(0.05)
    table.add(np.array([[1.0, 0.0], [5.0, 0.0], [9.0, 0.0], [0.0, 2.0]]))
    m = LocalMap.from_cells(0, 0, table, radius=6.0)
    assert len(m) == 3
    assert m.normals.shape == (3, 2)
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0)


def test_store_near_and_cloud_frames() -> None:
    store = LocalMapStore()
    square = (
        np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]] * 3)
        * np.repeat([1.0, 1.1, 1.2], 4)[:, None]
    )
    for k, pose in enumerate([(0.0, 0.0, 0.0), (1.0, 0.0, 0.5), (5.0, 0.0, 0.0)]):
        m = LocalMap.from_points(k, square, 0.01, 10.0)
        store.add(m, pose)
    np.testing.assert_array_equal(store.near(np.array([0.9, 0.0]), 2.0), [1, 0])
    np.testing.assert_array_equal(store.near(np.array([0.9, 0.0]), 2.0, exclude_after=0), [0])
    world, _ = store.cloud([1])
    np.testing.assert_allclose(world, geometry.transform_points(store.poses[1], store.maps[1].points))
    sub = store.submap(1, [0, 1])
    # Map 0's points expressed in map 1's frame land where the world says they are.
    back = geometry.transform_points(store.poses[1], sub.points[: len(store.maps[0])])
    np.testing.assert_allclose(
        back, geometry.transform_points(store.poses[0], store.maps[0].points), atol=1e-12
    )
