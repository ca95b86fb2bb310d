"""Streaming readers (:func:`slam2d.io.logs.open_log`): the same frames and notes as the
whole-file readers, bounded memory, errors in the middle of a stream."""

from __future__ import annotations

import gzip
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from slam2d.errors import InputError
from slam2d.io.carmen import read_carmen, write_carmen
from slam2d.io.logs import open_log, read_log, validate_log
from slam2d.io.rosbag import read_rosbag, write_rosbag
from slam2d.io.rover import read_rover
from slam2d.sensors import sync
from slam2d.sensors.odometry_jumps import hold_jumps
from slam2d.types import Frame, Log

from .conftest import T0, flaser_line, synthetic_frames, write_bag, write_text


def _whole(path: Path, reader: Callable[[Path], Log]) -> Log:
    """What ``read_log`` gave before streaming: the whole-file reader, validated, jumps held."""
    log = reader(path)
    validate_log(log)
    log.frames, jumps = hold_jumps(log.frames)
    for k, length in jumps:
        log.notes.append(
            f"odometry jumps {length:.3g} m at scan {k} (t={log.frames[k].stamp:.3f}), further than the "
            "robot could drive: held there, the scans carry the motion"
        )
    return log


def _same_frames(a: list[Frame], b: list[Frame]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.index == y.index and x.stamp == y.stamp
        np.testing.assert_array_equal(x.odom, y.odom)
        np.testing.assert_array_equal(x.scan.ranges, y.scan.ranges)
        np.testing.assert_array_equal(x.scan.angles, y.scan.angles)
        np.testing.assert_array_equal(x.scan.T_robot_laser, y.scan.T_robot_laser)
        assert (x.scan.range_min, x.scan.range_max) == (y.scan.range_min, y.scan.range_max)
        for u, v in ((x.scan.intensities, y.scan.intensities), (x.scan.time_offsets, y.scan.time_offsets)):
            assert (u is None) == (v is None)
            if u is not None:
                np.testing.assert_array_equal(u, v)


def _check_stream(path: Path, reader: Callable[[Path], Log], **kw: str) -> list[Frame]:
    """The stream of ``path`` gives the whole-file reader's frames, notes, odometry; so does
    ``read_log``. Returns the frames."""
    ref = _whole(path, reader)
    with open_log(path, **kw) as stream:
        assert stream.count == len(ref.frames)
        frames = list(stream)
        assert stream.exhausted and stream.notes == ref.notes and stream.unknown == ref.unknown
        traj = stream.odometry_trajectory()
    _same_frames(frames, ref.frames)
    np.testing.assert_array_equal(traj.poses, ref.odometry_trajectory().poses)
    np.testing.assert_array_equal(traj.stamps, ref.odometry_trajectory().stamps)
    log = read_log(path, **kw)
    _same_frames(log.frames, ref.frames)
    assert log.notes == ref.notes and log.odometry is not None and ref.odometry is not None
    np.testing.assert_array_equal(log.odometry.stamps, ref.odometry.stamps)
    np.testing.assert_array_equal(log.odometry.poses, ref.odometry.poses)
    return frames


def _flaser_odom_log(path: Path, n: int, beams: int = 181, seed: int = 0, jump_at: int | None = None) -> Path:
    """``n`` FLASER lines at 10 Hz, each followed by an ODOM line 0.05 s later (a robot driving
    a wobbly circle; with ``jump_at`` the odometry leaps 50 m there), plus PARAM, comments and
    an unknown message; gzip when ``path`` ends in ``.gz``."""
    rng = np.random.default_rng(seed)
    lines = ["# synthetic", "PARAM robot_frontlaser_offset 0.1 0.0 host 0.0", "NAVIGATOR 1 2 3"]
    for i in range(n):
        t = T0 + 0.1 * i + rng.uniform(0.0, 0.01)
        shift = 50.0 if jump_at is not None and i >= jump_at else 0.0
        x, y, th = 2.0 * np.cos(0.01 * i) + shift, 2.0 * np.sin(0.01 * i), 0.01 * i + np.pi / 2
        ranges = [f"{r:.3f}" for r in rng.uniform(0.1, 20.0, beams)]
        lines.append(flaser_line(ranges, t, (x, y, th)))
        lines.append(f"ODOM {x + 0.001:.6f} {y:.6f} {th:.6f} 0.3 0.01 0 {t + 0.05!r} host {t + 0.05!r}")
    text = "\n".join(lines) + "\n"
    if path.suffix == ".gz":
        path.write_bytes(gzip.compress(text.encode(), mtime=0))
    else:
        path.write_text(text)
    return path


def test_carmen_stream_equals_whole_reader(tmp_path: Path) -> None:
    _check_stream(_flaser_odom_log(tmp_path / "a.clf", 300), read_carmen)
    _check_stream(_flaser_odom_log(tmp_path / "a.clf.gz", 120, seed=1), read_carmen)
    write_carmen(tmp_path / "robot.clf", synthetic_frames(n_frames=40, n_beams=21))  # ROBOTLASER1, embedded
    _check_stream(tmp_path / "robot.clf", read_carmen)


def test_carmen_odometry_interpolated_at_scan_stamps_like_the_whole_track(tmp_path: Path) -> None:
    """The window's poses equal interpolation over the whole ODOM track to 1e-12 (bit for bit)."""
    path = _flaser_odom_log(tmp_path / "a.clf", 200, seed=3)
    frames = list(open_log(path))
    lines = [ln.split() for ln in path.read_text().splitlines() if ln.startswith("ODOM")]
    track = sync.make_track(
        [float(t[7]) for t in lines], [[float(v) for v in t[1:4]] for t in lines], path, []
    )
    want = sync.poses_at(track, [f.stamp for f in frames], [])
    got = np.array([f.odom for f in frames])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "lines",
    [
        # no timestamps: message order, ODOM ignored
        [flaser_line([1.0, 2.0, 3.0], 0.0).rsplit(" ", 3)[0] for _ in range(4)]
        + ["ODOM 0 0 0 0 0 0 1.0 h 1.0"],
        # all timestamps equal: message order from the common stamp
        [flaser_line([1.0, 2.0], 5.0, (0.1 * i, 0.0, 0.0)) for i in range(5)],
        # laser lines out of time order: re-sorted (the whole-file path)
        [flaser_line([1.0, 2.0], t, (t, 0.0, 0.0)) for t in (1.0, 3.0, 2.0, 4.0)],
        # rear laser preferred over front lines; held embedded odometry
        [
            flaser_line([1.0], 1.0),
            "RLASER 2 1.0 2.0 1 2 0.5 1 2 0.5 1.5 h 1.5",
            "RLASER 2 1.0 2.0 1 2 0.5 1 2 0.5 2.5 h 2.5",
        ],
        # ODOM lines out of time order: the whole-file path
        [
            flaser_line([1.0], 1.0),
            "ODOM 0 0 0 0 0 0 2.0 h 2.0",
            "ODOM 1 0 0 0 0 0 0.5 h 0.5",
            flaser_line([1.0], 3.0),
        ],
        # odometry spikes and repeated stamps dropped, scans before and after the odometry clamped
        [flaser_line([1.0], 0.5)]
        + [
            f"ODOM {x} 0 0 0 0 0 {t} h {t}"
            for x, t in ((0, 1), (0.01, 2), (9, 3), (0.02, 4), (0.02, 4), (0.03, 5))
        ]
        + [flaser_line([1.0], t) for t in (1.5, 2.5, 3.5, 4.5, 6.0)],
    ],
)
def test_unusual_carmen_logs_stream_like_the_whole_reader(tmp_path: Path, lines: list[str]) -> None:
    laser = "rear" if any(ln.startswith("RLASER") for ln in lines) else "front"
    path = write_text(tmp_path / "u.clf", lines)
    _check_stream(path, lambda p: read_carmen(p, laser=laser), laser=laser)


def test_odometry_jumps_held_in_the_stream_as_in_the_whole_log(tmp_path: Path) -> None:
    frames = _check_stream(_flaser_odom_log(tmp_path / "j.clf", 80, jump_at=50), read_carmen)
    assert np.hypot(*(frames[50].odom[:2] - frames[49].odom[:2])) < 1.0


def test_bags_stream_like_the_whole_reader(tmp_path: Path, data_dir: Path) -> None:
    frames = synthetic_frames(n_frames=30, n_beams=21, mount=(0.2, 0.1, 0.3))
    for f in frames:
        f.odom[:] = [0.01 * f.index, 0.0, 0.0]
    write_rosbag(tmp_path / "s.bag", frames)
    _check_stream(tmp_path / "s.bag", read_rosbag)
    write_rosbag(tmp_path / "s2", frames)
    _check_stream(tmp_path / "s2", read_rosbag)
    scans = np.ones((4, 5))
    ns = [10**18 + k * 10**8 for k in range(4)]
    odom_ns = [10**18 + k * 2 * 10**8 + 10**7 for k in range(2)]
    for ros1 in (True, False):
        bag = write_bag(
            tmp_path / ("b.bag" if ros1 else "b2"),
            scans,
            ns,
            np.zeros((2, 3)),
            odom_ns,
            (0.1, 0.0, 0.0),
            ros1=ros1,
        )
        _check_stream(bag, read_rosbag)
    _check_stream(data_dir / "intel.bag", read_rosbag)


def test_real_logs_stream_like_the_whole_readers(tmp_path: Path, data_dir: Path) -> None:
    head = (data_dir / "mit-csail.clf").read_text().splitlines()[:3000]
    _check_stream(write_text(tmp_path / "mit.clf", head), read_carmen)
    radish = gzip.decompress((data_dir / "radish" / "fhw.log.gz").read_bytes()).decode().splitlines()
    (tmp_path / "fhw.log.gz").write_bytes(gzip.compress("\n".join(radish[:2000]).encode()))
    _check_stream(tmp_path / "fhw.log.gz", read_carmen)
    rover = (data_dir / "breezy-exp2.dat").read_text().splitlines()[:60]
    _check_stream(write_text(tmp_path / "r.dat", rover), read_rover)


def _peak_while_streaming(path: Path, trajectory: bool = False) -> tuple[int, int]:
    """``(bytes held once the stream is open, peak bytes while iterating it)``, traced, every
    frame discarded (with ``trajectory``: the stream keeps the odometry trajectory)."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        n = 0
        with open_log(path, trajectory=trajectory) as stream:
            opened = tracemalloc.get_traced_memory()[0] - base
            for _ in stream:
                n += 1
        assert n > 0
        return opened, tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def test_carmen_stream_memory_does_not_grow_with_the_log(tmp_path: Path) -> None:
    """2,000 and 8,000 FLASER+ODOM lines: the peak while streaming stays within 1.5x; the
    odometry trajectory a stream keeps by default is the only thing that grows, by about 32
    bytes a frame."""
    paths = _flaser_odom_log(tmp_path / "short.clf", 1000), _flaser_odom_log(tmp_path / "long.clf", 4000)
    short, long = (_peak_while_streaming(p)[1] for p in paths)
    short_t, long_t = (_peak_while_streaming(p, trajectory=True)[1] for p in paths)
    print(f"CARMEN peak: 2,000 lines {short / 1e3:.0f} kB, 8,000 lines {long / 1e3:.0f} kB")
    print(f"  keeping the trajectory: {short_t / 1e3:.0f} kB, {long_t / 1e3:.0f} kB")
    assert long < 1.5 * short
    assert long_t - short_t < 3000 * 50  # 32 bytes a frame, and the arrays' spare room
    tracemalloc.start()
    try:
        whole = read_log(tmp_path / "long.clf")
        whole_peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    print(f"read_log of the 8,000 lines: {whole_peak / 1e3:.0f} kB")
    assert len(whole) == 4000 and whole_peak > 10 * long  # the whole log is what streaming saves


def test_bag_stream_memory_does_not_grow_with_the_log(tmp_path: Path) -> None:
    def bag(name: str, n: int) -> Path:
        frames = synthetic_frames(n_frames=n, n_beams=360, seed=n)
        for f in frames:
            f.odom[:] = [0.01 * f.index, 0.0, 0.0]
        return write_rosbag(tmp_path / name, frames)

    paths = bag("short.bag", 1500), bag("long.bag", 6000)  # both longer than a bag chunk (1 MB)
    _peak_while_streaming(paths[0])  # the first bag read imports and caches the message types
    (index_s, short), (index_l, long) = (_peak_while_streaming(p) for p in paths)
    print(f"bag peak: 1,500 scans {short / 1e3:.0f} kB, 6,000 scans {long / 1e3:.0f} kB; of which the")
    print(f"  rosbags message index: {index_s / 1e3:.0f} kB, {index_l / 1e3:.0f} kB")
    # rosbags holds the bag's index (an entry per message) while the bag is open; the frames,
    # the messages and the odometry window add a constant on top of it
    assert long - index_l < 1.5 * (short - index_s)
    assert index_l - index_s < 2 * 4500 * 200  # two messages a scan, under 200 bytes each


@pytest.mark.parametrize(("line", "field", "value"), [(502, 2, "x"), (801, 4, "fast")])
def test_corrupt_line_in_the_middle_of_a_stream(tmp_path: Path, line: int, field: int, value: str) -> None:
    """A range (FLASER line 502) or a velocity (ODOM line 801) that is no number: the frames
    before it come, then the one-line error naming the file and line."""
    path = _flaser_odom_log(tmp_path / "c.clf", 400)
    lines = path.read_text().splitlines()
    tokens = lines[line - 1].split()
    tokens[field] = value
    lines[line - 1] = " ".join(tokens)
    write_text(path, lines)
    got = 0
    with pytest.raises(InputError, match=rf"c\.clf:line {line}: non-numeric field .*'{value}'") as err:
        for _ in open_log(path):
            got += 1
    assert got > 100 and "\n" not in str(err.value)  # frames came before the error: a stream


def test_stream_gives_frames_before_reading_the_whole_file(tmp_path: Path) -> None:
    """The first frame comes after a few lines of the second pass, not after the whole log."""
    path = _flaser_odom_log(tmp_path / "a.clf", 2000)
    with open_log(path) as stream:
        first = next(iter(stream))
        assert first.index == 0 and len(stream.odometry_trajectory()) == 1
