"""Loop-closure pieces: the correlative search finds far-off alignments; verification rejects."""

from __future__ import annotations

import numpy as np

from slam2d import geometry
from slam2d.graph.local_maps import LocalMap
from slam2d.graph.loop_closure import correlative_search, register_maps, verify


def _room(rng: np.random.Generator) -> np.ndarray:
    walls = [
        np.column_stack([np.linspace(-4, 4, 400), np.full(400, 3.0)]),
        np.column_stack([np.full(300, 4.0), np.linspace(-3, 3, 300)]),
        np.column_stack([np.linspace(-4, 1, 250), np.full(250, -3.0)]),
        np.column_stack([np.full(100, -4.0), np.linspace(0, 3, 100)]),
        np.column_stack([np.linspace(-1, 0, 50), np.full(50, 0.5)]),  # a cupboard
        np.column_stack([np.full(50, -1.0), np.linspace(0, 0.5, 50)]),
    ]
    return np.vstack(walls) + rng.normal(0.0, 0.005, (1150, 2))


def test_correlative_search_then_icp_recovers_a_far_offset() -> None:
    rng = np.random.default_rng(0)
    target = _room(rng)
    true = np.array([0.9, -0.7, np.deg2rad(14.0)])  # far outside ICP's basin
    source = geometry.transform_points(geometry.inverse(true), _room(rng))
    match = correlative_search(source, target, np.zeros(3), 1.5, np.deg2rad(20.0))
    assert match.score > 0.8
    assert np.hypot(*(match.pose[:2] - true[:2])) < 0.2
    assert abs(match.pose[2] - true[2]) < np.deg2rad(2.0)
    src_map = LocalMap.from_points(1, source, 0.05, 10.0)
    tgt_map = LocalMap.from_points(0, target, 0.05, 10.0)
    res = register_maps(src_map, tgt_map, match.pose, 0.3, 30)
    assert np.hypot(*(res.pose[:2] - true[:2])) < 0.01
    assert abs(res.pose[2] - true[2]) < np.deg2rad(0.2)
    assert verify(res, np.zeros(3), 0.5, 0.05, 1.5, np.deg2rad(20.0)).ok
    # The same result is inconsistent with a graph that says the offset is below 0.3 m.
    assert verify(res, np.zeros(3), 0.5, 0.05, 0.3, np.deg2rad(20.0)).reason == "inconsistent"


def test_a_corridor_is_ambiguous_along_its_axis() -> None:
    rng = np.random.default_rng(1)
    corridor = np.vstack(
        [np.column_stack([np.linspace(-6, 6, 600), np.full(600, y)]) for y in (-1.0, 1.0)]
    ) + rng.normal(0.0, 0.005, (1200, 2))
    match = correlative_search(corridor, corridor, np.zeros(3), 1.5, np.deg2rad(10.0))
    assert match.ambiguity > 0.95
    room = _room(rng)
    assert correlative_search(room, room, np.zeros(3), 1.5, np.deg2rad(10.0)).ambiguity < 0.9


def test_unrelated_clouds_are_rejected() -> None:
    rng = np.random.default_rng(2)
    room = LocalMap.from_points(0, _room(rng), 0.05, 10.0)
    pts = rng.uniform(-4, 4, (500, 2))
    noise = LocalMap.from_points(1, pts, 0.05, 10.0)
    res = register_maps(noise, room, np.zeros(3), 0.3, 30)
    assert not verify(res, np.zeros(3), 0.5, 0.05, 1.5, np.deg2rad(20.0)).ok
