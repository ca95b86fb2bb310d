"""Subsample a scan to a sparse ring: ``N`` evenly spread beams of the original scan.

``slam2d run LOG --estimator multiscan --beams 5`` turns a 180-beam laser into a 5-beam array at
-90, -45, 0, 45 and 90 degrees (Beevers and Huang's sparse-sensing experiments).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import replace

import numpy as np

from slam2d.errors import ConfigError
from slam2d.types import Frame, LaserScan

__all__ = ["beam_indices", "subsample_frames", "subsample_scan", "subsample_stream"]


def beam_indices(n_beams: int, n: int) -> np.ndarray:
    """``(n,)`` int64 indices of ``n`` beams evenly spread over ``n_beams`` (first and last kept)."""
    if n < 1:
        raise ConfigError("beams", f"must be at least 1, got {n}")
    if n >= n_beams:
        return np.arange(n_beams, dtype=np.int64)
    if n == 1:
        return np.array([n_beams // 2], dtype=np.int64)
    return np.round(np.linspace(0, n_beams - 1, n)).astype(np.int64)


def subsample_scan(scan: LaserScan, n: int) -> LaserScan:
    """The scan restricted to ``n`` evenly spread beams (per-beam arrays follow)."""
    idx = beam_indices(len(scan), n)
    return replace(
        scan,
        ranges=scan.ranges[idx],
        angles=scan.angles[idx],
        time_offsets=None if scan.time_offsets is None else scan.time_offsets[idx],
        intensities=None if scan.intensities is None else scan.intensities[idx],
    )


def subsample_frames(frames: list[Frame], n: int) -> list[Frame]:
    """Every frame's scan subsampled to ``n`` beams."""
    return list(subsample_stream(frames, n))


def subsample_stream(frames: Iterable[Frame], n: int) -> Iterator[Frame]:
    """Every frame's scan subsampled to ``n`` beams, one frame at a time."""
    return (Frame(f.index, subsample_scan(f.scan, n), f.odom) for f in frames)
