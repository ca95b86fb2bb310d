"""Input perturbations for robustness checks (``perturb.*``): a late start and range jitter.

A whole-log result that swings with where the log starts, or with the last bits of the ranges
(another CPU's float rounding does no more than that), is luck, not accuracy; the robustness
tests and ``benchmarks/robustness.py`` run every estimator under these perturbations and report
the worst case.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator
from dataclasses import replace

import numpy as np

from slam2d.config import PerturbConfig
from slam2d.errors import ConfigError
from slam2d.types import Frame

__all__ = ["ROBUSTNESS_PERTURBATIONS", "perturb_frames", "perturb_stream"]

ROBUSTNESS_PERTURBATIONS: dict[str, list[str]] = {
    "base": ["seed=0"],
    "seed1": ["seed=1", "perturb.range_jitter=0.001"],
    "seed2": ["seed=2", "perturb.range_jitter=0.001"],
    "late": ["perturb.skip_scans=7"],
    "nano": ["seed=13", "perturb.range_jitter=1e-9"],
}
"""The perturbations (``--set`` overrides) a whole-log result is judged over, worst case: seed 0;
seeds 1 and 2 with a seeded 1 mm range jitter; the log started 7 scans late; a 1 nm jitter (no
more than another CPU's float rounding; this draw turned Intel's graph result from 0.018 m into
0.645 m before the tracking's turn search was bounded by the robot's turn rate)."""


def perturb_frames(frames: list[Frame], cfg: PerturbConfig, run_seed: int) -> list[Frame]:
    """``frames`` from scan ``cfg.skip_scans`` on, each valid range plus N(0, ``range_jitter``²)
    (m) drawn from ``numpy.random.default_rng(cfg.seed or run_seed)`` in frame order. Invalid
    beams (no return) stay as they are; a jittered range never drops below 0. Frames keep
    their indices in the log. With every perturbation off, the list is returned unchanged.
    """
    if cfg.skip_scans == 0 and cfg.range_jitter == 0.0:
        return frames
    return list(perturb_stream(frames, cfg, run_seed, len(frames)))


def perturb_stream(frames: Iterable[Frame], cfg: PerturbConfig, run_seed: int, n: int) -> Iterator[Frame]:
    """:func:`perturb_frames` of a stream of ``n`` frames, one frame at a time (the same frames,
    the same random draws); the stream itself when every perturbation is off. A skip of every
    frame is refused at once."""
    if cfg.skip_scans == 0 and cfg.range_jitter == 0.0:
        return iter(frames)
    if cfg.skip_scans >= n:
        raise ConfigError("perturb.skip_scans", f"{cfg.skip_scans} skips all {n} scans")
    return _perturbed(frames, cfg, run_seed)


def _perturbed(frames: Iterable[Frame], cfg: PerturbConfig, run_seed: int) -> Iterator[Frame]:
    rng = np.random.default_rng(run_seed if cfg.seed is None else cfg.seed)
    for f in itertools.islice(frames, cfg.skip_scans, None):
        scan = f.scan
        if cfg.range_jitter > 0.0:
            valid = scan.valid()
            noise = rng.normal(0.0, cfg.range_jitter, size=scan.ranges.shape[0])
            ranges = np.where(valid, np.maximum(scan.ranges + noise, 0.0), scan.ranges)
            scan = replace(scan, ranges=ranges)
        yield Frame(f.index, scan, f.odom)
