"""What a reader hands :class:`slam2d.io.logs.LogStream`: raw frames one at a time and the
reader's statistics as they accumulate."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from slam2d.types import CameraFrame, CameraIntrinsics, Frame, Log, OdometryTrack


def _no_track() -> OdometryTrack | None:
    return None


@dataclass
class Source:
    """A reader's output for streaming.

    Attributes:
        frames: the frames in time order, indices from 0, not yet validated (the stream checks
            them one by one, then holds odometry jumps).
        notes: the reader's notes so far (complete once ``frames`` is exhausted).
        unknown: counts of skipped message types (known up front by every reader).
        count: how many frames ``frames`` will give, when the reader knows it up front.
        odometry: the reader's odometry track so far (None where the reader keeps none).
        camera, camera_frames: camera intrinsics and frames (tabular logs and bags read whole).
        close: releases what the reader holds open.
    """

    frames: Iterator[Frame]
    notes: Callable[[], list[str]]
    unknown: dict[str, int] = field(default_factory=dict)
    count: int | None = None
    odometry: Callable[[], OdometryTrack | None] = _no_track
    camera: CameraIntrinsics | None = None
    camera_frames: list[CameraFrame] = field(default_factory=list)
    close: Callable[[], None] = lambda: None
    """Releases what the reader holds open (a bag reader); called when the stream closes."""


def whole(log: Log) -> Source:
    """The :class:`Source` of a log a reader has read whole."""
    return Source(
        frames=iter(log.frames),
        notes=lambda: list(log.notes),
        unknown=log.unknown,
        count=len(log.frames),
        odometry=lambda: log.odometry,
        camera=log.camera,
        camera_frames=log.camera_frames,
    )
