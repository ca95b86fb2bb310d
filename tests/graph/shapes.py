"""Synthetic point clouds shared by the graph tests."""

from __future__ import annotations

import numpy as np


def room(rng: np.random.Generator, noise: float = 0.005) -> np.ndarray:
    """``(1150, 2)`` points (m) on an 8 x 6 m room's walls with a doorway and a cupboard, plus
    Gaussian noise of ``noise`` m: asymmetric, so every alignment of it is unique."""
    walls = [
        np.column_stack([np.linspace(-4, 4, 400), np.full(400, 3.0)]),
        np.column_stack([np.full(300, 4.0), np.linspace(-3, 3, 300)]),
        np.column_stack([np.linspace(-4, 1, 250), np.full(250, -3.0)]),
        np.column_stack([np.full(100, -4.0), np.linspace(0, 3, 100)]),
        np.column_stack([np.linspace(-1, 0, 50), np.full(50, 0.5)]),  # a cupboard
        np.column_stack([np.full(50, -1.0), np.linspace(0, 0.5, 50)]),
    ]
    return np.vstack(walls) + rng.normal(0.0, noise, (1150, 2))
