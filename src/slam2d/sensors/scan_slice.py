"""Slices of a log by scan index: ``--scans A:B`` (Python slice syntax, ``:6815``, ``6815:``,
``100:200``), so that one log can be split into sessions."""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Sequence
from typing import TypeVar

from slam2d.errors import ConfigError

T = TypeVar("T")


def parse_scan_slice(text: str) -> slice:
    """The slice of ``text`` (``A:B``, ``A:``, ``:B``; ``A`` and ``B`` integers, negative ones
    counted from the end as in Python). Raises :class:`ConfigError` naming ``--scans`` for
    anything else (a step, a bare number, words)."""
    parts = text.strip().split(":")
    if len(parts) != 2:
        raise ConfigError("--scans", f"'{text}' is not A:B (scan indices, for example 0:6815 or 6815:)")
    bounds: list[int | None] = []
    for p in parts:
        p = p.strip()
        if not p:
            bounds.append(None)
            continue
        try:
            bounds.append(int(p))
        except ValueError:
            raise ConfigError("--scans", f"'{text}': '{p}' is not a scan index") from None
    return slice(bounds[0], bounds[1])


def take_scans(items: Sequence[T], scans: slice, what: str = "log") -> list[T]:
    """``items[scans]`` as a list; an empty result is a :class:`ConfigError` naming ``--scans``
    and the number of scans there are."""
    out = list(items[scans])
    if not out:
        a = "" if scans.start is None else scans.start
        b = "" if scans.stop is None else scans.stop
        raise ConfigError("--scans", f"{a}:{b} selects no scan of the {what}'s {len(items)}")
    return out


def slice_stream(items: Iterable[T], scans: slice, n: int, what: str = "log") -> Iterator[T]:
    """:func:`take_scans` of a stream of ``n`` items, one at a time (``n`` resolves negative
    bounds); an empty slice is the same :class:`ConfigError`, raised before any item is read."""
    picked = range(n)[scans]
    if not picked:
        a = "" if scans.start is None else scans.start
        b = "" if scans.stop is None else scans.stop
        raise ConfigError("--scans", f"{a}:{b} selects no scan of the {what}'s {n}")
    return itertools.islice(items, picked.start, picked.stop)
