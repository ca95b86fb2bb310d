"""Run a configured estimator over a stream of frames, reporting progress through callbacks.

The pipeline owns no files and prints nothing: the CLI (or any other caller) passes callbacks
for progress and checkpoints and writes the outputs. Ctrl-C stops the run between frames and
returns what was done, flagged ``interrupted``.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from slam2d.estimator import Estimate, Estimator, SlamResult
from slam2d.estimators import make_estimator
from slam2d.types import Frame

__all__ = ["RunOutcome", "make_estimator", "run_estimator"]

ProgressFn = Callable[[int, Estimate], None]
CheckpointFn = Callable[[SlamResult, int], None]


@dataclass
class RunOutcome:
    """What a run produced: the estimator's result, the frames processed and the wall time (s)."""

    result: SlamResult
    processed: int
    wall_s: float
    interrupted: bool

    @property
    def scans_per_s(self) -> float:
        return self.processed / self.wall_s if self.wall_s > 0 else float("nan")


@contextmanager
def _stop_on_sigint() -> Iterator[list[bool]]:
    """While active, Ctrl-C (SIGINT) only sets a flag that the run loop checks between frames, so
    the interrupt never lands inside a numba kernel. Outside the main thread it does nothing."""
    flag = [False]
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(_sig: int, _frame: Any) -> None:
        flag[0] = True

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, old)


def run_estimator(
    estimator: Estimator,
    frames: Iterable[Frame],
    on_progress: ProgressFn | None = None,
    on_checkpoint: CheckpointFn | None = None,
    checkpoint_s: float = 0.0,
    max_frames: int | None = None,
) -> RunOutcome:
    """Feed ``frames`` to ``estimator`` in order.

    ``on_progress(i, estimate)`` is called after every frame; ``on_checkpoint(result, i)`` every
    ``checkpoint_s`` seconds of wall time (if > 0) so that a long run that dies still leaves
    outputs; the result comes from the estimator's ``snapshot()`` (a cheaper result that must not
    change the run). Ctrl-C (or a KeyboardInterrupt
    raised by a callback) ends the loop cleanly after the current frame and the outcome is
    marked interrupted.
    """
    t0 = time.perf_counter()
    last_ckpt = t0
    n = 0
    interrupted = False
    try:
        with _stop_on_sigint() as stop:
            for frame in frames:
                if stop[0]:
                    interrupted = True
                    break
                if max_frames is not None and n >= max_frames:
                    break
                est = estimator.update(frame)
                n += 1
                if on_progress is not None:
                    on_progress(n, est)
                if on_checkpoint is not None and checkpoint_s > 0:
                    now = time.perf_counter()
                    if now - last_ckpt >= checkpoint_s:
                        on_checkpoint(estimator.snapshot(), n)
                        last_ckpt = now
    except KeyboardInterrupt:
        interrupted = True
    wall = time.perf_counter() - t0
    return RunOutcome(estimator.result(), n, wall, interrupted)
