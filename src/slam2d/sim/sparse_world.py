"""A small uncluttered rectilinear floor for sparse-sensing simulations (Beevers and Huang).

The office world's door jambs, pillars and furniture put many short parallel surfaces 0.15-0.3 m
apart, which a 5-beam ring cannot tell apart; this floor keeps the rooms-and-corridor layout but
only long walls, so line landmarks are well defined. Simulate in it with
``simulate(cfg, world=rectilinear_floor(rng))`` (:func:`slam2d.sim.simulate.simulate`).
"""

from __future__ import annotations

import numpy as np

from slam2d.sim.worlds import Canvas, World

__all__ = ["rectilinear_floor"]


def rectilinear_floor(rng: np.random.Generator, resolution: float = 0.05) -> World:
    """A 16 m x 10 m floor: an east-west corridor ``y in [4, 6]`` m with three rooms on each side.

    Walls are 0.1 m thick; each room has a 1.0 m door onto the corridor at a jittered position.
    Start: ``(1.5, 5.0, 0.0)``.
    """
    c = Canvas(-0.5, 16.5, -0.5, 10.5, resolution)
    t = 0.1
    c.box(0.0, 0.0, 16.0, t)
    c.box(0.0, 10.0 - t, 16.0, 10.0)
    c.box(0.0, 0.0, t, 10.0)
    c.box(16.0 - t, 0.0, 16.0, 10.0)
    c.box(t, 4.0 - t, 16.0 - t, 4.0)  # corridor south wall
    c.box(t, 6.0, 16.0 - t, 6.0 + t)  # corridor north wall
    parts = np.array([5.3, 10.7]) + rng.uniform(-0.5, 0.5, 2)
    for px in parts:
        c.box(px - t / 2, t, px + t / 2, 4.0 - t)
        c.box(px - t / 2, 6.0 + t, px + t / 2, 10.0 - t)
    edges = np.concatenate([[t], parts, [16.0 - t]])
    for i in range(3):
        for y0, y1 in ((4.0 - t, 4.0), (6.0, 6.0 + t)):
            dx = rng.uniform(edges[i] + 0.8, edges[i + 1] - 1.8)
            c.box(dx, y0, dx + 1.0, y1, value=False)
    return c.world((1.5, 5.0, 0.0), "rectilinear")
