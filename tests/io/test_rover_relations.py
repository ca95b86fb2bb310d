"""Rover .dat reader (real log and bad lines) and relations files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slam2d.errors import InputError
from slam2d.io.relations import read_relations
from slam2d.io.rover import read_rover, wheel_odometry

from .conftest import write_text


def _rover_line(stamp_us: int, left: int, right: int, mm: list[int] | None = None) -> str:
    mm = mm if mm is not None else [1000] * 682
    return " ".join(map(str, [stamp_us, 0, left, right, *([0] * 20), *mm, 0]))


def test_breezy_rover_log(data_dir: Path) -> None:
    log = read_rover(data_dir / "breezy-exp2.dat")
    assert len(log) == 641 and {len(f.scan) for f in log.frames} == {682}
    s = log.frames[0].scan
    assert s.range_max == 4.0
    np.testing.assert_array_equal(s.T_robot_laser, [0.145, 0.0, 0.0])
    assert s.angles[0] == pytest.approx(-np.deg2rad(120)) and s.angles[-1] == pytest.approx(np.deg2rad(120))
    assert log.frames[-1].stamp - log.frames[0].stamp == pytest.approx(63.0, abs=0.5)
    poses = np.array([f.odom for f in log.frames])
    np.testing.assert_array_equal(poses[0], [0.0, 0.0, 0.0])
    length = float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())
    print(f"rover odometry path length {length:.3f} m")
    assert 42.0 < length < 47.0  # measured 44.5 m over 63 s (PF SLAM's path: 43.8 m)
    raw0 = np.array((data_dir / "breezy-exp2.dat").read_text().split("\n", 1)[0].split()[24:706], dtype=float)
    np.testing.assert_array_equal(np.isinf(s.ranges), raw0 == 0)


def test_wheel_odometry_straight_and_turn() -> None:
    ticks = np.array([0.0, 1000.0])  # half a wheel turn each: pi * r forward
    np.testing.assert_allclose(wheel_odometry(ticks, ticks)[-1], [np.pi * 0.077, 0, 0], atol=1e-12)
    spin = wheel_odometry(np.array([0.0, -500.0]), np.array([0.0, 500.0]))[-1]
    np.testing.assert_allclose(spin, [0, 0, np.pi / 2 * 0.077 / 0.165], atol=1e-12)


def test_rover_bad_lines(tmp_path: Path) -> None:
    ok = _rover_line(1_000_000, 0, 0)
    with pytest.raises(InputError, match=r"r\.dat:line 2: expected 706 fields \(682 ranges\), got 700"):
        read_rover(write_text(tmp_path / "r.dat", [ok, " ".join(ok.split()[:700])]))
    bad = ok.split()
    bad[30] = "12x"
    with pytest.raises(InputError, match=r"line 2: non-numeric field range\[6\]: '12x'"):
        read_rover(write_text(tmp_path / "r.dat", [ok, " ".join(bad)]))
    with pytest.raises(InputError, match="empty file"):
        read_rover(write_text(tmp_path / "r.dat", [""]))
    log = read_rover(write_text(tmp_path / "r.dat", [_rover_line(2_000_000, 10, 10), ok]))
    assert [f.stamp for f in log.frames] == [1.0, 2.0] and log.notes


def test_relations_real(data_dir: Path) -> None:
    intel = read_relations(data_dir / "intel.relations")
    mit = read_relations(data_dir / "mit-csail.relations")
    assert len(intel) == 2984 and len(mit) == 1172
    assert intel.delta.shape == (2984, 3)
    assert intel.t1[0] == 976052905.167303 and intel.delta[0, 2] == -1.682210


def test_relations_bad(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="empty relations file"):
        read_relations(write_text(tmp_path / "e.rel", ["", "# nothing"]))
    with pytest.raises(InputError, match=r"b\.rel:line 2: expected 8 fields"):
        read_relations(write_text(tmp_path / "b.rel", ["1 2 0 0 0 0 0 0", "1 2 0 0"]))
    with pytest.raises(InputError, match=r"b\.rel:line 1: non-numeric field yaw: 'q'"):
        read_relations(write_text(tmp_path / "b.rel", ["1 2 0 0 0 0 0 q"]))
