"""Format dispatch and log validation."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

from slam2d.errors import InputError
from slam2d.io.carmen import write_carmen
from slam2d.io.logs import detect_format, read_log, validate_log
from slam2d.types import Frame, LaserScan, Log

from .conftest import synthetic_frames, write_bag


def test_dispatch_by_extension_and_content(tmp_path: Path, data_dir: Path) -> None:
    frames = synthetic_frames(n_frames=3, n_beams=7)
    write_carmen(tmp_path / "a.clf", frames)
    assert len(read_log(tmp_path / "a.clf")) == 3
    (tmp_path / "noext").write_bytes((tmp_path / "a.clf").read_bytes())
    (tmp_path / "zipped").write_bytes(gzip.compress((tmp_path / "a.clf").read_bytes()))
    assert detect_format(tmp_path / "noext") == "carmen" and detect_format(tmp_path / "zipped") == "carmen"
    assert len(read_log(tmp_path / "zipped")) == 3
    assert detect_format(data_dir / "breezy-exp2.dat") == "rover"
    assert detect_format(data_dir / "intel.bag") == "rosbag"
    scans = np.ones((2, 5))
    bag2 = write_bag(
        tmp_path / "r2",
        scans,
        [10**18, 10**18 + 10**8],
        np.zeros((2, 3)),
        [10**18, 10**18 + 10**8],
        (0.0, 0.0, 0.0),
        ros1=False,
    )
    assert detect_format(bag2) == "rosbag" and len(read_log(bag2)) == 2


def test_dispatch_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_log(tmp_path / "missing.clf")
    (tmp_path / "x.txt").write_text("hello world\n")
    with pytest.raises(InputError, match="unknown log format"):
        read_log(tmp_path / "x.txt")
    with pytest.raises(InputError, match="unknown log format"):
        read_log(tmp_path)


def test_validate_log() -> None:
    f = synthetic_frames(n_frames=1, n_beams=5)[0]
    dead = LaserScan(
        stamp=f.stamp, ranges=np.full(5, np.nan), angles=f.scan.angles, range_min=0.1, range_max=5.0
    )
    validate_log(Log("p", [Frame(0, dead, f.odom)]))  # all-invalid scans are allowed
    short = LaserScan(stamp=f.stamp, ranges=np.ones(4), angles=f.scan.angles, range_min=0.1, range_max=5.0)
    with pytest.raises(InputError, match=r"frame 0 .*4 ranges but 5 angles"):
        validate_log(Log("p", [Frame(0, short, f.odom)]))
    bad_angle = LaserScan(
        stamp=f.stamp, ranges=np.ones(2), angles=np.array([0.0, np.nan]), range_min=0.1, range_max=5.0
    )
    with pytest.raises(InputError, match="non-finite beam angle"):
        validate_log(Log("p", [Frame(0, bad_angle, f.odom)]))
    bad_stamp = LaserScan(stamp=np.inf, ranges=np.ones(2), angles=np.zeros(2), range_min=0.1, range_max=5.0)
    with pytest.raises(InputError, match="non-finite stamp"):
        validate_log(Log("p", [Frame(0, bad_stamp, f.odom)]))
