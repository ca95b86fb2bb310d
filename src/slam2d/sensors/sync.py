"""Time synchronisation helpers: odometry interpolation, nearest-stamp matching, time ordering.

All stamps are seconds (float64); poses are ``T_odom_robot`` ``(x, y, theta)`` in metres/radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d import geometry
from slam2d.errors import InputError
from slam2d.types import FloatArray, OdometryTrack

IntArray = NDArray[np.intp]


def interpolate_poses(track: OdometryTrack, stamps: ArrayLike) -> tuple[FloatArray, int]:
    """Odometry poses ``(K, 3)`` at ``stamps`` ``(K,)`` s by SE(2) geodesic interpolation.

    Each stamp is interpolated between its two bracketing odometry samples. Stamps before the
    first or after the last sample are clamped to that end pose (never extrapolated); the number
    of clamped stamps is returned as the second value. A stamp equal to a sample stamp returns
    that sample's pose bit-for-bit.
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    ts = track.stamps
    ps = track.poses
    if len(track) == 0:
        raise ValueError("cannot interpolate an empty odometry track")
    clamped = int(np.count_nonzero((t < ts[0]) | (t > ts[-1])))
    if len(track) == 1:
        return np.repeat(ps[:1], t.shape[0], axis=0), clamped
    i1 = np.clip(np.searchsorted(ts, t, side="right"), 1, len(track) - 1)
    i0 = i1 - 1
    return interpolate_between(ts[i0], ps[i0], ts[i1], ps[i1], t), clamped


def interpolate_between(
    t0: FloatArray, p0: FloatArray, t1: FloatArray, p1: FloatArray, t: FloatArray
) -> FloatArray:
    """Poses ``(K, 3)`` at stamps ``t`` ``(K,)`` s, each between its samples ``(t0, p0)`` and
    ``(t1, p1)`` (``(K,)`` and ``(K, 3)``) by SE(2) geodesic interpolation, clamped to them
    (the arithmetic of :func:`interpolate_poses`)."""
    dt = t1 - t0
    with np.errstate(invalid="ignore", divide="ignore"):
        alpha = np.where(dt > 0, (t - t0) / np.where(dt > 0, dt, 1.0), 0.0)
    alpha = np.clip(alpha, 0.0, 1.0)
    out = geometry.interpolate(p0, p1, alpha)
    out = np.where((alpha == 0.0)[:, None], p0, out)
    return np.where((alpha == 1.0)[:, None], p1, out)


def nearest_indices(src_stamps: ArrayLike, query_stamps: ArrayLike) -> IntArray:
    """Index into sorted ``src_stamps`` (s) of the nearest stamp to each query stamp (ties: earlier)."""
    src = np.asarray(src_stamps, dtype=np.float64).reshape(-1)
    q = np.asarray(query_stamps, dtype=np.float64).reshape(-1)
    if src.shape[0] == 0:
        raise ValueError("no source stamps to match against")
    right = np.clip(np.searchsorted(src, q, side="left"), 0, src.shape[0] - 1)
    left = np.clip(right - 1, 0, src.shape[0] - 1)
    pick = np.where(np.abs(q - src[left]) <= np.abs(src[right] - q), left, right)
    return pick.astype(np.intp)


def check_monotonic(stamps: ArrayLike, path: object, what: str = "records") -> tuple[IntArray, str | None]:
    """Return a stable order that sorts ``stamps`` (s) and a note if any were out of time order.

    Policy: records whose stamp is earlier than one before them are re-sorted (a documented
    recovery, reported as ``"N <what> out of time order were re-sorted"``); equal stamps are
    allowed and keep their file order. Non-finite stamps raise :class:`InputError`.
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    bad = ~np.isfinite(t)
    if np.any(bad):
        raise InputError(path, f"non-finite timestamp in {what} #{int(np.argmax(bad))}")
    order = np.argsort(t, kind="stable").astype(np.intp)
    if t.shape[0] < 2:
        return order, None
    late = int(np.count_nonzero(t[1:] < np.maximum.accumulate(t)[:-1]))
    if late == 0:
        return order, None
    return order, f"{late} {what} out of time order were re-sorted"


NOMINAL_PERIOD = 0.1
"""Spacing (s) of stamps synthesised for logs whose timestamps carry no time (10 Hz, a typical laser)."""


def stamps_in_message_order(
    stamps: ArrayLike, stamped: ArrayLike, path: object, what: str, lines: ArrayLike
) -> tuple[FloatArray, str | None]:
    """Stamps (s) for records whose timestamps may be missing or useless; the records are in
    message (file) order.

    Policy: when no record has a timestamp, or when all of two or more records have the same one
    (zero, say: some published corrected logs are like that), time order is message order: the
    stamps are synthesised ``NOMINAL_PERIOD`` s apart from the common stamp (0 when missing) and a
    note says so. Records without a timestamp among timestamped ones cannot be placed in time:
    :class:`InputError` naming the first one's line (``lines`` holds each record's line number).
    Otherwise the stamps are returned unchanged with no note.
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    has = np.asarray(stamped, dtype=bool).reshape(-1)
    ln = np.asarray(lines).reshape(-1)
    n = t.shape[0]
    if n == 0:
        return t, None
    if not np.any(has):
        synth = np.arange(n, dtype=np.float64) * NOMINAL_PERIOD
        return synth, message_order_note(n, what, None)
    if not np.all(has):
        first = int(ln[int(np.argmin(has))])
        raise InputError(
            path, f"no timestamp, while other {what} have one: cannot place it in time", line=first
        )
    if n >= 2 and np.all(t == t[0]):
        synth = float(t[0]) + np.arange(n, dtype=np.float64) * NOMINAL_PERIOD
        return synth, message_order_note(n, what, float(t[0]))
    return t, None


def message_order_note(n: int, what: str, common: float | None) -> str:
    """The note on ``n`` records taken in message order: none had a timestamp (``common``
    None) or all had the same one, ``common`` (s)."""
    if common is None:
        return (
            f"none of the {n} {what} has a timestamp: processed in message order with stamps "
            f"synthesised {NOMINAL_PERIOD:g} s apart from 0"
        )
    return (
        f"all {n} {what} have the same timestamp {common!r}: processed in message order "
        f"with stamps synthesised {NOMINAL_PERIOD:g} s apart from it"
    )


def make_track(stamps: ArrayLike, poses: ArrayLike, path: object, notes: list[str]) -> OdometryTrack:
    """Build an :class:`OdometryTrack` (strictly increasing stamps) from raw samples.

    Samples are sorted by time (note appended when re-sorting was needed); of several samples
    with the same stamp only the first is kept (note appended).
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    order, note = check_monotonic(t, path, "odometry samples")
    if note:
        notes.append(note)
    t, p = t[order], p[order]
    keep = np.ones(t.shape[0], dtype=bool)
    keep[1:] = t[1:] > t[:-1]
    dropped = int(np.count_nonzero(~keep))
    if dropped:
        notes.append(repeated_note(dropped))
    t, p = t[keep], p[keep]
    good = spike_mask(p)
    spikes = int(np.count_nonzero(~good))
    if spikes:
        notes.append(spike_note(spikes))
    return OdometryTrack(stamps=t[good], poses=p[good])


def repeated_note(dropped: int) -> str:
    """The note on ``dropped`` odometry samples whose stamp repeated the one before."""
    return f"{dropped} odometry samples with a repeated timestamp were dropped"


def spike_note(spikes: int) -> str:
    """The note on ``spikes`` odometry samples dropped by :func:`spike_mask`."""
    return (
        f"{spikes} odometry samples that jumped away from their neighbours and back "
        "(stale messages with new stamps) were dropped"
    )


def clamped_note(clamped: int) -> str:
    """The note on ``clamped`` scans outside the odometry's time span."""
    return f"{clamped} scans outside the odometry time span were given the nearest end pose"


def held_note(held: int) -> str:
    """The note on ``held`` scans that repeated the previous embedded odometry pose."""
    return (
        f"{held} scans repeated the previous odometry pose (odometry slower than the laser); "
        "odometry was re-timed to the first report of each pose and interpolated"
    )


def spike_mask(
    poses: ArrayLike, jump_m: float = 0.3, jump_rad: float = 0.35, lookahead: int = 5
) -> NDArray[np.bool_]:
    """``(K,)`` mask that is False on odometry spikes.

    A sample is a spike when it lies more than ``jump_m`` metres or ``jump_rad`` radians from the
    last good sample while one of the next ``lookahead`` samples is back within those bounds of
    it: odometry cannot leave and return that fast, so such samples are stale or corrupt
    messages. A jump that persists (a real fast motion, or odometry slower than the robot) is
    kept.
    """
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    n = p.shape[0]
    keep = np.ones(n, dtype=bool)

    def close(a: int, b: int) -> bool:
        d = geometry.between(p[a], p[b])
        return bool(np.hypot(d[0], d[1]) <= jump_m and abs(d[2]) <= jump_rad)

    last = 0
    i = 1
    while i < n:
        if close(last, i):
            last = i
            i += 1
            continue
        back = next((j for j in range(i + 1, min(n, i + 1 + lookahead)) if close(last, j)), None)
        if back is None:
            last = i
            i += 1
        else:
            keep[i:back] = False
            last = back
            i = back + 1
    return keep


def poses_at(track: OdometryTrack, stamps: ArrayLike, notes: list[str]) -> FloatArray:
    """:func:`interpolate_poses` that appends a note when scan stamps had to be clamped."""
    poses, clamped = interpolate_poses(track, stamps)
    if clamped:
        notes.append(clamped_note(clamped))
    return poses


def drop_held_samples(
    stamps: ArrayLike, poses: ArrayLike, path: object, notes: list[str]
) -> tuple[FloatArray, FloatArray]:
    """Re-time odometry embedded in laser messages when it updates slower than the laser.

    A laser line carries the *latest* odometry pose, so with slow odometry the same pose is
    repeated over several scans and then jumps. Each pose is kept only at the stamp it was first
    reported (the last sample is always kept), so interpolation spreads the jump over the scans
    it belongs to instead of applying it in one step. A note says how many samples were held.
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    keep = np.ones(t.shape[0], dtype=bool)
    if t.shape[0] > 1:
        keep[1:] = np.any(p[1:] != p[:-1], axis=1)
        keep[-1] = True
    held = int(np.count_nonzero(~keep))
    if held:
        notes.append(held_note(held))
    return t[keep], p[keep]
