"""Input perturbations for the robustness checks: a late start and seeded range jitter."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.config import PerturbConfig
from slam2d.errors import ConfigError
from slam2d.sensors.perturb import perturb_frames
from slam2d.types import Frame, LaserScan


def _frames(n: int = 20) -> list[Frame]:
    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    out = []
    for k in range(n):
        ranges = np.full(181, 3.0)
        ranges[::10] = np.inf  # no returns
        ranges[5] = 0.0
        scan = LaserScan(stamp=100.0 + 0.1 * k, ranges=ranges, angles=angles, range_min=0.05, range_max=30.0)
        out.append(Frame(k, scan, np.array([0.1 * k, 0.0, 0.0])))
    return out


def test_no_perturbation_returns_the_frames_unchanged() -> None:
    frames = _frames()
    assert perturb_frames(frames, PerturbConfig(), 0) is frames


def test_late_start_drops_the_first_scans_and_keeps_their_indices() -> None:
    out = perturb_frames(_frames(), PerturbConfig(skip_scans=7), 0)
    assert len(out) == 13
    assert out[0].index == 7 and out[0].stamp == pytest.approx(100.7)


def test_jitter_is_seeded_small_and_leaves_no_returns_alone() -> None:
    frames = _frames()
    a = perturb_frames(frames, PerturbConfig(range_jitter=0.001), 1)
    b = perturb_frames(frames, PerturbConfig(range_jitter=0.001), 1)
    c = perturb_frames(frames, PerturbConfig(range_jitter=0.001), 2)
    d = perturb_frames(frames, PerturbConfig(range_jitter=0.001, seed=2), 1)
    ra = np.stack([f.scan.ranges for f in a])
    assert np.array_equal(ra, np.stack([f.scan.ranges for f in b]))
    assert not np.array_equal(ra, np.stack([f.scan.ranges for f in c]))
    assert np.array_equal(np.stack([f.scan.ranges for f in c]), np.stack([f.scan.ranges for f in d]))
    r0 = np.stack([f.scan.ranges for f in frames])
    valid = np.stack([f.scan.valid() for f in frames])
    assert np.array_equal(ra[~valid], r0[~valid])
    dev = ra[valid] - r0[valid]
    assert 0.0007 < dev.std() < 0.0013 and np.abs(dev).max() < 0.006


def test_skipping_every_scan_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"perturb\.skip_scans"):
        perturb_frames(_frames(5), PerturbConfig(skip_scans=5), 0)
