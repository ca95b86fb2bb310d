"""Run a configured estimator over a stream of frames, reporting progress through callbacks.

The pipeline owns no files and prints nothing: the CLI (or any other caller) passes callbacks
for progress and checkpoints and writes the outputs. A stop signal (SIGINT, SIGTERM, SIGHUP:
:mod:`slam2d.signals`) stops the run between frames and returns what was done, flagged
``interrupted``; with ``keep_on_error`` an estimator error midway also returns what was done,
with the error.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from slam2d import signals
from slam2d.errors import Slam2dError
from slam2d.estimator import Estimate, Estimator, SlamResult
from slam2d.estimators import make_estimator
from slam2d.threads import choose_threads
from slam2d.timing import timed, timed_iter
from slam2d.types import Frame

__all__ = ["RunOutcome", "make_estimator", "run_estimator"]

ProgressFn = Callable[[int, Estimate], None]
CheckpointFn = Callable[[SlamResult, int], None]
FrameFn = Callable[[int, Frame, Estimate], None]


@dataclass
class RunOutcome:
    """What a run produced: the estimator's result (None when an error came before any scan
    could be kept), the frames processed, the wall time (s), whether and by which signal it was
    stopped, and the error that ended it (None: it ran to the end or was stopped)."""

    result: SlamResult | None
    processed: int
    wall_s: float
    interrupted: bool
    signum: int | None = None
    error: Slam2dError | None = None
    threads: int = 1
    phase_s: dict[str, float] | None = None

    @property
    def scans_per_s(self) -> float:
        return self.processed / self.wall_s if self.wall_s > 0 else float("nan")

    @property
    def status(self) -> str:
        """``complete``, ``interrupted`` or ``failed``."""
        return "failed" if self.error is not None else "interrupted" if self.interrupted else "complete"


def run_estimator(
    estimator: Estimator,
    frames: Iterable[Frame],
    on_progress: ProgressFn | None = None,
    on_checkpoint: CheckpointFn | None = None,
    checkpoint_s: float = 0.0,
    max_frames: int | None = None,
    first_checkpoint_s: float | None = None,
    keep_on_error: bool = False,
    checkpoint_share: float = 0.0,
    on_frame: FrameFn | None = None,
) -> RunOutcome:
    """Feed ``frames`` to ``estimator`` in order.

    ``on_progress(i, estimate)`` is called after every frame; ``on_checkpoint(result, i)`` after
    ``first_checkpoint_s`` seconds of wall time (default ``checkpoint_s``) and then every
    ``checkpoint_s`` seconds (if > 0), so that a run that dies still leaves outputs; the result
    comes from the estimator's ``snapshot()`` (a cheaper result that must not change the run).
    ``checkpoint_share`` > 0 bounds the share of the wall time spent on checkpoints: after one
    that took ``c`` seconds the next comes no sooner than ``c / checkpoint_share`` seconds later
    (a checkpoint's cost grows with the map, so fixed spacing would make a long run's cost grow
    with the square of its length).
    A stop signal (or a KeyboardInterrupt raised by a callback) ends the loop cleanly after the
    current frame and the outcome is marked interrupted. The compiled kernels use the idle cores'
    worth of threads (:func:`slam2d.threads.choose_threads`). With ``keep_on_error`` a
    :class:`Slam2dError` from the estimator ends the loop too and is returned in the outcome.
    ``on_frame(i, frame, estimate)`` (a live view, a recorder) is called after every frame too.
    The outcome's ``phase_s`` holds the wall time (s) spent reading frames, in the estimator's
    updates, in checkpoints, in ``on_frame`` and in the final result.
    """
    threads = choose_threads()
    t0 = time.perf_counter()
    next_ckpt = t0 + (checkpoint_s if first_checkpoint_s is None else first_checkpoint_s)
    n = 0
    interrupted = False
    error: Slam2dError | None = None
    phases: dict[str, float] = {"reading": 0.0, "updates": 0.0}
    with signals.deferred() as stop:
        try:
            for frame in timed_iter(frames, phases, "reading"):
                if stop or (max_frames is not None and n >= max_frames):
                    break
                try:
                    with timed(phases, "updates"):
                        est = estimator.update(frame)
                except Slam2dError as exc:
                    if not keep_on_error:
                        raise
                    error = exc
                    break
                n += 1
                if on_progress is not None:
                    on_progress(n, est)
                if on_frame is not None:
                    with timed(phases, "view_and_record"):
                        on_frame(n, frame, est)
                if on_checkpoint is not None and checkpoint_s > 0 and time.perf_counter() >= next_ckpt:
                    started = time.perf_counter()
                    on_checkpoint(estimator.snapshot(), n)
                    done = time.perf_counter()
                    phases["checkpoints"] = phases.get("checkpoints", 0.0) + (done - started)
                    spent = (done - started) / checkpoint_share if checkpoint_share > 0 else 0.0
                    next_ckpt = done + max(checkpoint_s, spent)
        except KeyboardInterrupt:
            interrupted = True
        interrupted = interrupted or bool(stop)
        wall = time.perf_counter() - t0
        with timed(phases, "final_result"):
            result = _final_result(estimator, n, error)
    return RunOutcome(result, n, wall, interrupted, stop.signum, error, threads, phases)


def _final_result(estimator: Estimator, processed: int, error: Slam2dError | None) -> SlamResult | None:
    """The estimator's result; after an error, the result of what was done (None if nothing)."""
    if error is None:
        return estimator.result()
    if processed == 0:
        return None
    try:
        return estimator.result()
    except Slam2dError:
        return None
