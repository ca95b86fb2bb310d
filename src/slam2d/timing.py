"""Cheap per-phase wall-time accumulators (``time.perf_counter``), for report.json's ``phase_s``.

A phase's seconds are added to a plain ``dict[str, float]`` (so an estimator that holds one can
still be saved in its state); timing never changes what is timed.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

__all__ = ["timed", "timed_iter"]

T = TypeVar("T")


@contextlib.contextmanager
def timed(acc: dict[str, float], phase: str) -> Iterator[None]:
    """Add the wall time (s) of the ``with`` block to ``acc[phase]``."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        acc[phase] = acc.get(phase, 0.0) + (time.perf_counter() - t0)


def timed_iter(items: Iterable[T], acc: dict[str, float], phase: str) -> Iterator[T]:
    """Yield ``items``, adding the wall time (s) spent producing each to ``acc[phase]``."""
    it = iter(items)
    while True:
        t0 = time.perf_counter()
        try:
            item = next(it)
        except StopIteration:
            acc[phase] = acc.get(phase, 0.0) + (time.perf_counter() - t0)
            return
        acc[phase] = acc.get(phase, 0.0) + (time.perf_counter() - t0)
        yield item
