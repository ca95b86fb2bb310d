"""The signals that stop a run (SIGINT, SIGTERM, SIGHUP) and how a run meets them.

Outside a run loop a stop signal raises :class:`Stopped` (a :class:`KeyboardInterrupt`), which
the CLI turns into one line and exit code ``128 + signal`` (130, 143, 129). Inside
:func:`deferred` (the run loop and the writing of its outputs) a signal is only recorded: the
loop stops between frames, the outputs are written whole, and a second signal during that
write changes nothing on disk. Handlers are only installed from the main thread; elsewhere
these functions do nothing.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

__all__ = [
    "STOP_SIGNALS",
    "StopFlag",
    "Stopped",
    "deferred",
    "exit_code",
    "ignore",
    "install",
    "restore",
    "signal_name",
]

STOP_SIGNALS: tuple[int, ...] = tuple(
    int(s) for s in (signal.SIGINT, getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s
)


class Stopped(KeyboardInterrupt):
    """A stop signal arrived outside a run loop."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal_name(signum))
        self.signum = signum


@dataclass(eq=False)  # flags are told apart by identity: nested ones may hold the same signal
class StopFlag:
    """The first stop signal received while deferred (None: none yet)."""

    signum: int | None = None

    def __bool__(self) -> bool:
        return self.signum is not None


_flags: list[StopFlag] = []
_ignoring = [False]


def signal_name(signum: int) -> str:
    """``SIGINT`` for 2, and so on."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def exit_code(signum: int) -> int:
    """The shell's exit code of a process stopped by ``signum``: 128 + its number."""
    return 128 + int(signum)


def _handler(signum: int, _frame: Any) -> None:
    if _flags:
        for f in _flags:
            if f.signum is None:
                f.signum = signum
        return
    raise Stopped(signum)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def install() -> None:
    """Make every stop signal raise :class:`Stopped` (or be recorded while :func:`deferred`)."""
    if _main_thread():
        for s in STOP_SIGNALS:
            signal.signal(s, _handler)


def ignore() -> None:
    """Ignore every further stop signal (the outputs are written; the process is exiting). Called
    inside :func:`deferred`, it stays in force when that block ends."""
    if _main_thread():
        _ignoring[0] = True
        for s in STOP_SIGNALS:
            signal.signal(s, signal.SIG_IGN)


def restore(handlers: dict[int, Any]) -> None:
    """Undo :func:`ignore` and put the stop signals' ``handlers`` (as ``signal.getsignal`` gave
    them) back: for a process that goes on after a run's outputs were final (a sweep worker)."""
    _ignoring[0] = False
    if _main_thread():
        for s, h in handlers.items():
            signal.signal(s, h)


@contextmanager
def deferred() -> Iterator[StopFlag]:
    """While active, stop signals are recorded in the yielded flag instead of raised. The
    previous handlers are restored afterwards; a recorded signal is not re-raised (the caller
    reads the flag and decides). Deferrals nest: a signal already recorded by an enclosing one
    is pending in the new flag too, so a command can defer from before its run loop to the end
    of its final write with no gap, and a signal that came before the loop still stops it."""
    pending = next((f.signum for f in _flags if f.signum is not None), None)
    flag = StopFlag(pending)
    if not _main_thread():
        yield flag
        return
    old = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    for s in STOP_SIGNALS:
        signal.signal(s, _handler)
    _flags.append(flag)
    try:
        yield flag
    finally:
        _flags.remove(flag)
        if not _ignoring[0]:
            for s, h in old.items():
                signal.signal(s, h)
