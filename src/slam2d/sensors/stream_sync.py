"""Odometry synchronisation over a small window, for readers that stream their log.

The whole-log helpers of :mod:`slam2d.sensors.sync` (``drop_held_samples``, ``make_track``,
``poses_at``) need every sample at once; the classes here give the same results bit for bit one
sample at a time, provided the samples come in time order (the streaming readers check that
with a cheap first pass and fall back to the whole-log path when they do not):

* :class:`HeldPoses` re-times odometry embedded in laser messages (``drop_held_samples``);
* :class:`TrackFilter` drops repeated stamps and spikes (``make_track``, with the 5-sample
  lookahead of :func:`~slam2d.sensors.sync.spike_mask`);
* :class:`OdometryWindow` interpolates the odometry at scan stamps (``poses_at``): a scan is
  held until an odometry sample later than its stamp arrives, or the log ends.

Stamps in seconds, poses ``T_odom_robot`` ``(x, y, theta)`` in metres/radians.
"""

from __future__ import annotations

from array import array
from collections import deque
from collections.abc import Iterable
from typing import Generic, TypeVar

import numpy as np

from slam2d import geometry
from slam2d.sensors import sync
from slam2d.types import FloatArray, OdometryTrack

T = TypeVar("T")
Sample = tuple[float, FloatArray]
"""One odometry sample: ``(stamp s, pose (3,))``."""


class HeldPoses:
    """:func:`~slam2d.sensors.sync.drop_held_samples` one sample at a time: a pose equal to the
    previous one is held back (kept only when it is the log's last)."""

    def __init__(self) -> None:
        self.held = 0
        self._prev: FloatArray | None = None
        self._pending: Sample | None = None  # the last held sample

    def push(self, stamp: float, pose: FloatArray) -> list[Sample]:
        """The samples kept so far by this one (none or one)."""
        prev, self._prev = self._prev, pose
        if prev is not None and not np.any(pose != prev):
            if self._pending is not None:
                self.held += 1
            self._pending = (stamp, pose)
            return []
        if self._pending is not None:
            self.held += 1
            self._pending = None
        return [(stamp, pose)]

    def finish(self) -> list[Sample]:
        """The last sample when it was held (the last is always kept)."""
        out, self._pending = ([self._pending] if self._pending is not None else []), None
        return out

    def notes(self) -> list[str]:
        return [sync.held_note(self.held)] if self.held else []


class TrackFilter:
    """:func:`~slam2d.sensors.sync.make_track` for samples in time order, one at a time: a
    sample repeating the previous stamp is dropped, spikes are dropped after a lookahead of
    ``lookahead`` samples. With ``keep`` the kept samples are stored (32 bytes each) for
    :meth:`track`."""

    def __init__(self, keep: bool = False, lookahead: int = 5) -> None:
        self.dropped = 0
        self.spikes = 0
        self._lookahead = lookahead
        self._last_stamp: float | None = None
        self._good: FloatArray | None = None  # the last good pose
        self._buf: deque[Sample] = deque()
        self._keep = keep
        self._stamps = array("d")
        self._poses = array("d")

    def push(self, stamp: float, pose: FloatArray) -> list[Sample]:
        """The samples that are now known to be good, in time order."""
        if self._last_stamp is not None and not stamp > self._last_stamp:
            self.dropped += 1
            return []
        self._last_stamp = stamp
        self._buf.append((stamp, pose))
        return self._drain(final=False)

    def finish(self) -> list[Sample]:
        """The good samples still in the lookahead at the end of the log."""
        return self._drain(final=True)

    def _close(self, pose: FloatArray) -> bool:
        assert self._good is not None
        d = geometry.between(self._good, pose)
        return bool(np.hypot(d[0], d[1]) <= 0.3 and abs(d[2]) <= 0.35)

    def _drain(self, final: bool) -> list[Sample]:
        out: list[Sample] = []
        buf = self._buf
        while buf:
            if self._good is None or self._close(buf[0][1]):
                out.append(self._accept(buf.popleft()))
                continue
            back = next(
                (j for j in range(1, min(len(buf), 1 + self._lookahead)) if self._close(buf[j][1])), None
            )
            if back is not None:
                for _ in range(back):
                    buf.popleft()
                self.spikes += back
                out.append(self._accept(buf.popleft()))
            elif final or len(buf) > self._lookahead:
                out.append(self._accept(buf.popleft()))
            else:
                break
        return out

    def _accept(self, sample: Sample) -> Sample:
        self._good = sample[1]
        if self._keep:
            self._stamps.append(sample[0])
            self._poses.extend(sample[1].tolist())
        return sample

    def notes(self) -> list[str]:
        """The notes :func:`~slam2d.sensors.sync.make_track` gives for the samples so far."""
        out = [sync.repeated_note(self.dropped)] if self.dropped else []
        return out + ([sync.spike_note(self.spikes)] if self.spikes else [])

    def track(self) -> OdometryTrack:
        """The kept samples (with ``keep``) as a track."""
        stamps = np.frombuffer(self._stamps, dtype=np.float64).copy()
        return OdometryTrack(stamps, np.frombuffer(self._poses, dtype=np.float64).reshape(-1, 3).copy())


class OdometryWindow(Generic[T]):
    """Odometry poses at scan stamps, as :func:`~slam2d.sensors.sync.poses_at` gives them over the
    whole track, from samples and scans that each arrive in time order.

    A scan (any item with a stamp) is held until the first sample later than its stamp has
    arrived, then interpolated between it and the sample before; scans before the first sample
    get the first pose, scans after the last one (at :meth:`finish`) the last pose (counted in
    ``clamped``). Only the samples a later scan can still need are kept. Resolved scans are
    interpolated ``batch`` at a time (one vectorised call), so a scan comes out at most
    ``batch`` scans after its odometry is known.
    """

    def __init__(self, batch: int = 32) -> None:
        self.clamped = 0
        self._batch = batch
        self._samples: deque[Sample] = deque()
        self._scans: deque[tuple[T, float]] = deque()
        self._resolved: list[tuple[T, float, Sample, Sample]] = []

    def add_scan(self, item: T, stamp: float) -> list[tuple[T, FloatArray]]:
        """Scans resolved now: ``item`` itself when the samples already bracket its stamp."""
        if self._scans or not self._samples or not self._samples[-1][0] > stamp:
            self._scans.append((item, stamp))
            return []
        i1 = next(i for i, s in enumerate(self._samples) if s[0] > stamp)
        self._resolve(item, stamp, i1)
        return self._flush(False)

    def add_samples(self, samples: Iterable[Sample]) -> list[tuple[T, FloatArray]]:
        """Scans resolved by these new samples, in order."""
        for sample in samples:
            self._samples.append(sample)
            while self._scans and sample[0] > self._scans[0][1]:
                item, stamp = self._scans.popleft()
                self._resolve(item, stamp, len(self._samples) - 1)
        return self._flush(False)

    def finish(self) -> list[tuple[T, FloatArray]]:
        """Every scan still held; those at or after the last sample get its pose.
        ``ValueError`` without any sample."""
        if self._scans and not self._samples:
            raise ValueError("cannot interpolate an empty odometry track")
        while self._scans:
            item, stamp = self._scans.popleft()
            last = self._samples[-1]
            self.clamped += int(stamp > last[0])
            self._resolved.append((item, stamp, last, last))
        return self._flush(True)

    def _resolve(self, item: T, stamp: float, i1: int) -> None:
        """Queue ``item`` between samples ``i1 - 1`` and ``i1`` (at the first one when ``i1`` is
        0: a scan before every sample, since the window is only trimmed up to past scans)."""
        if i1 == 0:
            self.clamped += 1
            first = self._samples[0]
            self._resolved.append((item, stamp, first, first))
        else:
            self._resolved.append((item, stamp, self._samples[i1 - 1], self._samples[i1]))
        while len(self._samples) >= 2 and self._samples[1][0] <= stamp:
            self._samples.popleft()

    def _flush(self, force: bool) -> list[tuple[T, FloatArray]]:
        """The queued scans with their poses, once ``batch`` are queued (or with ``force``)."""
        if not self._resolved or (len(self._resolved) < self._batch and not force):
            return []
        res, self._resolved = self._resolved, []
        t = np.array([r[1] for r in res])
        t0 = np.array([r[2][0] for r in res])
        t1 = np.array([r[3][0] for r in res])
        p0 = np.array([r[2][1] for r in res])
        p1 = np.array([r[3][1] for r in res])
        same = t0 == t1  # a clamped scan: the sample's pose itself
        poses = sync.interpolate_between(t0, p0, np.where(same, t0 + 1.0, t1), p1, t)
        poses[same] = p0[same]
        return [(r[0], poses[k]) for k, r in enumerate(res)]

    def notes(self) -> list[str]:
        return [sync.clamped_note(self.clamped)] if self.clamped else []
