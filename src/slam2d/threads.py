"""How many threads the compiled kernels use: the idle cores, at most ``NUMBA_NUM_THREADS``.

A few kernels run in parallel (the correlative loop-closure search over headings, the RBPF's
proposal over particles; both give the same result with any number of threads). Threads pay
only on cores nobody else is using: on a busy machine (two test workers on two cores, a
robot's other processes) extra threads contend with them and a run gets slower, not faster.
So :func:`choose_threads` takes the cores the one-minute load average leaves idle, or the
count in ``SLAM2D_THREADS`` when it is set, and never more than numba's ``NUMBA_NUM_THREADS``
(which fixes the pool's size when numba starts).

Importing :mod:`slam2d` also sets ``OMP_WAIT_POLICY=PASSIVE`` unless the environment says
otherwise, so that the OpenMP pool's idle threads sleep instead of spinning on a core.
"""

from __future__ import annotations

import os

from slam2d.errors import ConfigError

ENV_VAR = "SLAM2D_THREADS"


def idle_cores() -> int:
    """Cores the one-minute load average leaves idle (at least 1)."""
    cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # not on every platform
        load = 0.0
    return max(1, min(cores, int(cores - load + 0.5)))


def choose_threads(requested: int | None = None) -> int:
    """Set and return the number of threads the numba kernels use: ``requested``, else
    ``$SLAM2D_THREADS``, else the idle cores; at most ``NUMBA_NUM_THREADS``.

    Raises :class:`ConfigError` naming ``SLAM2D_THREADS`` when it is not a positive integer."""
    import numba

    if requested is None:
        text = os.environ.get(ENV_VAR, "").strip()
        if text:
            try:
                requested = int(text)
            except ValueError:
                requested = 0
            if requested < 1:
                raise ConfigError(ENV_VAR, f"(environment) '{text}' is not a positive number of threads")
    n = idle_cores() if requested is None else requested
    n = max(1, min(n, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    numba.set_num_threads(n)
    return n
