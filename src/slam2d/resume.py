"""Saving a run's estimator state and resuming the run from it (``slam2d run --resume``).

A run folder holds ``state.npz`` (:mod:`slam2d.io.state`) next to its other outputs, written
with every checkpoint and at the end. Its run fields (``meta``) say which frames the estimator
has consumed and how those frames were chosen (the log, the reader options, ``--scans``,
``--max-scans``, ``--beams``) and hold the configuration, so that a resumed run reads the same
frames, skips the consumed ones and continues with the estimator exactly where it stopped: a
deterministic estimator (the graph) then ends with the same trajectory as a run that was never
stopped, a filter with the same one (its random generator's state is saved too).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from slam2d.config import SlamConfig, build_config, dump_config
from slam2d.errors import ConfigError
from slam2d.io.selection import FrameDigest, RunFrames
from slam2d.io.state import STATE_FILE, SavedState, StateError, read_state, write_state
from slam2d.types import Frame

__all__ = ["STATE_FILE", "Selection", "check_frames", "load_resume", "save_state"]

Selection = dict[str, Any]
"""How a run chose its frames: ``reader`` (laser, scan_topic, odom_topic), ``scans`` (``A:B`` or
None), ``max_scans`` and ``beams`` (None or an int)."""


def state_meta(
    cfg: SlamConfig,
    log_path: str | os.PathLike[str],
    frames: Sequence[Frame] | RunFrames,
    consumed: int,
    selection: Selection,
    status: str,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The run fields of a state file after ``consumed`` of ``frames`` (plus ``extra``)."""
    p = Path(log_path)
    size = p.stat().st_size if p.is_file() else None
    return {
        "frames_digest": frames_digest(frames),
        "estimator": cfg.estimator,
        "status": status,
        "frames_consumed": int(consumed),
        "frames_selected": len(frames),
        "last_stamp": _stamp_of(frames, consumed - 1) if consumed else None,
        "log": {"name": p.name, "path": str(p.resolve()), "bytes": size},
        "selection": dict(selection),
        "config": dump_config(cfg),
        **(extra or {}),
    }


def frames_digest(frames: Sequence[Frame] | RunFrames) -> str:
    """SHA-256 of the frames' stamps, odometry and ranges: which frames a run saw (of a
    :class:`~slam2d.io.selection.RunFrames`: its digest, taken frame by frame as it was read)."""
    if isinstance(frames, RunFrames):
        return frames.digest
    h = FrameDigest()
    for f in frames:
        h.update(f)
    return h.hexdigest()


def _stamp_of(frames: Sequence[Frame] | RunFrames, i: int) -> float:
    return float(frames.stamps[i]) if isinstance(frames, RunFrames) else float(frames[i].stamp)


def save_state(
    out_dir: str | os.PathLike[str],
    estimator: Any,
    cfg: SlamConfig,
    log_path: str | os.PathLike[str],
    frames: Sequence[Frame] | RunFrames,
    consumed: int,
    selection: Selection,
    status: str,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write ``out_dir/state.npz`` atomically; returns its path."""
    path = Path(out_dir) / STATE_FILE
    write_state(path, estimator, state_meta(cfg, log_path, frames, consumed, selection, status, extra))
    return path


def load_resume(out_dir: str | os.PathLike[str]) -> tuple[SavedState, SlamConfig]:
    """The saved state of the run folder ``out_dir`` and its configuration; :class:`StateError`
    naming the file when there is none or it cannot be read."""
    path = Path(out_dir) / STATE_FILE
    saved = read_state(path)
    try:
        cfg = build_config(yaml.safe_load(str(saved.meta["config"])))
    except (KeyError, yaml.YAMLError, ConfigError) as exc:
        raise StateError(path, f"its configuration cannot be read: {exc}") from None
    return saved, cfg


def check_frames(saved: SavedState, frames: Sequence[Frame] | RunFrames, path: str | os.PathLike[str]) -> int:
    """The number of frames to skip to resume ``saved`` on ``frames`` (the frames chosen again
    the saved way); :class:`StateError` naming ``path`` when they are not the frames it saw."""
    meta = saved.meta
    n = int(meta.get("frames_consumed", -1))
    if meta.get("frames_selected") != len(frames) or not 0 <= n <= len(frames):
        raise StateError(
            path,
            f"was made from {meta.get('frames_selected')} scans of {meta.get('log', {}).get('name')}, "
            f"this log gives {len(frames)}: not this run's log?",
        )
    if meta.get("frames_digest") != frames_digest(frames):
        raise StateError(path, "this log's scans differ from the saved run's: not this run's log?")
    return n
