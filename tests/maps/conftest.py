"""Simulated office runs with known poses, shared by the map-representation tests."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d import geometry
from slam2d.config import LaserConfig, SimConfig
from slam2d.maps.world_scans import WorldScan, keyframes, world_scans
from slam2d.sim.lidar import mark_visible
from slam2d.sim.simulate import SimResult, simulate


def truth_keyframes(sim: SimResult, distance: float = 0.1, angle_deg: float = 5.0) -> np.ndarray:
    """Indices of the keyframes of a simulation (the default remap selection)."""
    return keyframes(sim.truth.poses, distance, np.deg2rad(angle_deg))


def truth_scans(sim: SimResult) -> list[WorldScan]:
    """The keyframes of a simulation placed at their true poses."""
    kf = truth_keyframes(sim)
    return world_scans([sim.frames[i] for i in kf], sim.truth.poses[kf], LaserConfig())


def seen_cells(sim: SimResult, idx: np.ndarray | None = None) -> np.ndarray:
    """Truth cells some beam of the frames ``idx`` (default: all) reached, walls included."""
    poses = sim.truth.poses if idx is None else sim.truth.poses[idx]
    lp = geometry.compose(poses, sim.frames[0].scan.T_robot_laser)
    return mark_visible(
        sim.world.occupied, sim.world.spec, lp, sim.frames[0].scan.angles, sim.config.max_range
    )


@pytest.fixture(scope="package")
def office_sim() -> SimResult:
    """300 scans in the office world, the default 181-beam 180 deg laser with 1 cm noise."""
    return simulate(SimConfig(steps=300, seed=1))


@pytest.fixture(scope="package")
def noisy_sim() -> SimResult:
    """The same trajectory with a noisy sensor: 10 cm range noise (two cells)."""
    return simulate(SimConfig(steps=300, seed=1, range_noise=0.1))
