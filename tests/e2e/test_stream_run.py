"""``slam2d run`` on a stream: the frames it feeds the estimator (:class:`RunFrames`) are the
frames the whole-log path chose, with the same digest, stamps and log summary."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np
import pytest

from slam2d.config import PerturbConfig
from slam2d.errors import ConfigError
from slam2d.io.carmen import write_carmen
from slam2d.io.logs import read_log
from slam2d.io.selection import Choice, RunFrames
from slam2d.resume import frames_digest
from slam2d.sensors.beams import subsample_frames
from slam2d.sensors.perturb import perturb_frames
from slam2d.sensors.scan_slice import take_scans
from slam2d.types import Frame

from ..io.conftest import synthetic_frames

READER = {"laser": "front", "scan_topic": None, "odom_topic": None}


def _listed(path: Path, choice: Choice) -> list[Frame]:
    """The frames ``slam2d run`` chose before streaming (``cli._read_frames``)."""
    frames = perturb_frames(read_log(path).frames, choice.perturb, choice.seed)
    if choice.scans is not None:
        frames = take_scans(frames, choice.scans, str(path))
    frames = frames if choice.max_scans is None else frames[: choice.max_scans]
    return frames if choice.beams is None else subsample_frames(frames, choice.beams)


@pytest.fixture
def log(tmp_path: Path) -> Path:
    frames = synthetic_frames(n_frames=60, n_beams=31)
    for f in frames:
        f.odom[:] = [0.02 * f.index, 0.01 * f.index, 0.0]
    write_carmen(tmp_path / "a.clf", frames)
    return tmp_path / "a.clf"


@pytest.mark.parametrize(
    "choice",
    [
        Choice(READER, PerturbConfig(), 0),
        Choice(READER, PerturbConfig(skip_scans=3, range_jitter=0.01), 1, slice(5, -4), 20, 7),
        Choice(READER, PerturbConfig(range_jitter=0.001, seed=4), 0, slice(-10, None)),
        Choice(READER, PerturbConfig(), 0, slice(None, 12), None, 1),
    ],
)
def test_run_frames_are_the_listed_frames(log: Path, choice: Choice) -> None:
    want = _listed(log, choice)
    frames = RunFrames(log, choice)
    assert len(frames) == len(want) and frames.log.n_frames == 60
    assert frames_digest(frames) == frames_digest(want)
    np.testing.assert_array_equal(frames.stamps, [f.stamp for f in want])
    for it in (list(frames), list(frames.iter_from(0))):  # every iteration reads them back
        assert frames_digest(it) == frames_digest(want)
        assert [f.index for f in it] == [f.index for f in want]
    assert frames_digest(list(frames.iter_from(4))) == frames_digest(want[4:])
    whole = read_log(log)
    assert frames.log.notes == whole.notes and frames.log.unknown == whole.unknown
    np.testing.assert_array_equal(frames.log.odometry_trajectory().poses, whole.odometry_trajectory().poses)
    head = frames.head()
    assert head[0].stamp == want[0].stamp and [f.stamp for f in head] == [f.stamp for f in want]


@pytest.mark.parametrize("limit", [0, 2_000])
def test_frames_past_the_frame_files_limit_are_read_from_the_log_again(
    log: Path, limit: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    import slam2d.io.selection as selection

    monkeypatch.setattr(selection, "FRAME_FILE_BYTES", limit)
    choice = Choice(READER, PerturbConfig(skip_scans=2, range_jitter=0.01), 3, slice(1, -1), None, 9)
    want = _listed(log, choice)
    frames = RunFrames(log, choice)
    assert frames._kept.full and len(frames._kept) < len(want)
    for start in (0, 3, len(frames._kept), len(frames._kept) + 2):
        got = list(frames.iter_from(start))
        assert frames_digest(got) == frames_digest(want[start:])
        assert [f.index for f in got] == [f.index for f in want[start:]]


def test_run_frames_refuse_an_empty_choice_before_any_work(log: Path) -> None:
    with pytest.raises(ConfigError, match=r"--scans.*70:80 selects no scan of the .*'s 60"):
        RunFrames(log, Choice(READER, PerturbConfig(), 0, slice(70, 80)))
    with pytest.raises(ConfigError, match=r"perturb\.skip_scans.*60 skips all 60 scans"):
        RunFrames(log, Choice(READER, PerturbConfig(skip_scans=60), 0))


def test_run_frames_of_a_pipe_read_it_once(log: Path, tmp_path: Path) -> None:
    """A FIFO delivers its log once: it is spooled, and every pass reads the copy."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    writer = threading.Thread(target=lambda: fifo.write_bytes(log.read_bytes()))
    writer.start()
    choice = Choice(READER, PerturbConfig(), 0, slice(2, 9))
    frames = RunFrames(fifo, choice)
    writer.join()
    want = _listed(log, choice)
    assert frames_digest(list(frames)) == frames_digest(want) == frames_digest(frames)
    assert frames_digest(list(frames)) == frames.digest  # a second pass over the copy
    assert frames.log.path == str(fifo) and "read from a stream" in frames.log.notes[-1]
