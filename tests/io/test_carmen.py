"""CARMEN reader/writer: real MIT log, error messages, recoveries and exact round trips."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

from slam2d import geometry
from slam2d.errors import InputError
from slam2d.io.carmen import read_carmen, write_carmen
from slam2d.types import Frame, LaserScan, OdometryTrack

from .conftest import T0, flaser_line, synthetic_frames, write_text

R5 = [1.0, 2.0, 3.0, 4.0, 5.0]


def test_mit_csail_reads(data_dir: Path) -> None:
    log = read_carmen(data_dir / "mit-csail.clf")
    assert len(log) == 1988
    assert {len(f.scan) for f in log.frames} == {361}
    f0 = log.frames[0].scan
    assert f0.angles[0] == pytest.approx(-np.pi / 2) and f0.angles[-1] == pytest.approx(np.pi / 2)
    assert f0.range_max == 80.0 and not f0.valid()[24]  # 81.91 is a no-return
    assert np.all(np.diff([f.stamp for f in log.frames]) >= 0)
    assert [f.index for f in log.frames] == list(range(1988))
    # 86 scans repeat the previous odometry pose (odometry slower than the laser); each pose is
    # kept at the stamp it was first reported and interpolated in between.
    assert log.odometry is not None and len(log.odometry) == 1988 - 86
    assert log.unknown == {}
    assert len(log.notes) == 1 and log.notes[0].startswith("86 scans repeated the previous odometry pose")


def test_flaser_fields_and_param_offset(tmp_path: Path) -> None:
    p = write_text(
        tmp_path / "a.clf",
        [
            "# comment",
            "",
            f"PARAM robot_frontlaser_offset 0.25 {T0} h {T0}",
            f"PARAM laser_front_laser_max_range 50.0 {T0} h {T0}",
            flaser_line([1.0, "nan", "inf", 0.0, 60.0], T0, odom=(1.0, 2.0, 0.5)),
        ],
    )
    log = read_carmen(p)
    s = log.frames[0].scan
    assert s.stamp == T0
    np.testing.assert_array_equal(s.T_robot_laser, [0.25, 0.0, 0.0])
    np.testing.assert_array_equal(s.angles, np.linspace(-np.pi / 2, np.pi / 2, 5))
    assert s.range_max == 50.0
    np.testing.assert_array_equal(s.valid(), [True, False, False, False, False])  # NaN/inf/0/>=max masked
    np.testing.assert_array_equal(log.frames[0].odom, [1.0, 2.0, 0.5])


def test_rlaser_selected_and_rotated(tmp_path: Path) -> None:
    lines = [
        f"PARAM robot_rearlaser_offset -0.3 {T0} h {T0}",
        flaser_line(R5, T0),
        flaser_line(R5, T0).replace("FLASER", "RLASER", 1),
    ]
    log = read_carmen(write_text(tmp_path / "a.clf", lines), laser="rear")
    np.testing.assert_allclose(log.frames[0].scan.T_robot_laser, [-0.3, 0.0, np.pi])
    assert any("FLASER" in n for n in log.notes)
    assert len(read_carmen(tmp_path / "a.clf")) == 1


@pytest.mark.parametrize(
    ("line", "match"),
    [
        (flaser_line(R5, T0, count=7), r"a\.clf:line 3: truncated FLASER line"),
        (flaser_line(R5, T0, count=3), r"a\.clf:line 3: beam count mismatch"),
        (flaser_line([1.0, "x1", 3.0, 4.0, 5.0], T0), r"a\.clf:line 3: non-numeric field range\[1\]: 'x1'"),
        (flaser_line(R5, T0).replace(repr(T0), "noon", 1), r"line 3: non-numeric field ipc_timestamp"),
        ("FLASER many 1.0", r"line 3: non-numeric field num_readings"),
        ("ODOM 1 2 3 0 0 0", r"line 3: truncated ODOM line"),
    ],
)
def test_bad_lines_name_file_and_line(tmp_path: Path, line: str, match: str) -> None:
    p = write_text(tmp_path / "a.clf", ["# header", flaser_line(R5, T0 - 1), line])
    with pytest.raises(InputError, match=match) as exc:
        read_carmen(p)
    assert exc.value.line == 3 and "\n" not in str(exc.value)


def test_rawlaser_beam_count_mismatch(tmp_path: Path) -> None:
    ok = f"RAWLASER1 0 -1.5707963 3.1415926 0.7853981 80 0 0 5 1 2 3 4 5 0 {T0} h {T0}"
    bad = f"RAWLASER1 0 -1.5707963 3.1415926 0.7853981 80 0 0 3 1 2 3 0 {T0 + 1} h {T0}"
    p = write_text(tmp_path / "a.clf", [f"ODOM 0 0 0 0 0 0 {T0} h 0", ok, bad])
    with pytest.raises(InputError, match=r"a\.clf:line 3: beam count mismatch in RAWLASER1: num_readings 3"):
        read_carmen(p)


def test_empty_and_no_laser(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="empty file"):
        read_carmen(write_text(tmp_path / "e.clf", ["# only a comment", ""]))
    (tmp_path / "z.clf").write_bytes(b"")
    with pytest.raises(InputError, match="empty file"):
        read_carmen(tmp_path / "z.clf")
    with pytest.raises(InputError, match="no laser messages"):
        read_carmen(write_text(tmp_path / "o.clf", [f"ODOM 1 2 3 0 0 0 {T0} h {T0}"]))


def test_no_odometry(tmp_path: Path) -> None:
    head = "RAWLASER1 0 -1.5707963267948966 3.141592653589793 0.7853981633974483 80 0 0"
    raw = f"{head} 5 1 2 3 4 5 0 {T0} h {T0}"
    with pytest.raises(InputError, match="no odometry"):
        read_carmen(write_text(tmp_path / "r.clf", [raw]))
    log = read_carmen(
        write_text(
            tmp_path / "r2.clf",
            [raw, f"ODOM 1 2 0.5 0 0 0 {T0 - 1} h {T0}", f"ODOM 3 2 0.5 0 0 0 {T0 + 1} h {T0}"],
        )
    )
    np.testing.assert_allclose(log.frames[0].odom, [2.0, 2.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(log.frames[0].scan.angles[[0, -1]], [-np.pi / 2, np.pi / 2])


def test_unknown_counted_and_out_of_order_resorted(tmp_path: Path) -> None:
    lines = [
        flaser_line(R5, T0 + 2),
        "SYNC 1 2 3",
        flaser_line(R5, T0),
        "TRUEPOS 1 2",
        "SYNC x",
        flaser_line(R5, T0 + 1),
    ]
    log = read_carmen(write_text(tmp_path / "a.clf", lines))
    assert log.unknown == {"SYNC": 2, "TRUEPOS": 1}
    assert [f.stamp for f in log.frames] == [T0, T0 + 1, T0 + 2]
    assert [f.index for f in log.frames] == [0, 1, 2]
    assert "2 FLASER lines out of time order were re-sorted" in log.notes


def test_odom_interpolated_and_clamped(tmp_path: Path) -> None:
    lines = [
        f"ODOM 0 0 0 0 0 0 {T0} h 0",
        f"ODOM 1 0 0 0 0 0 {T0 + 1} h 0",
        flaser_line(R5, T0 + 0.25),
        flaser_line(R5, T0 + 5),
    ]
    log = read_carmen(write_text(tmp_path / "a.clf", lines))
    np.testing.assert_allclose(log.frames[0].odom, [0.25, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(log.frames[1].odom, [1.0, 0, 0])
    assert any("1 scans outside the odometry time span" in n for n in log.notes)


def _assert_frames_equal(a: list[Frame], b: list[Frame], mount_tol: float = 1e-12) -> None:
    assert len(a) == len(b)
    for fa, fb in zip(a, b, strict=True):
        assert fa.stamp == fb.stamp
        np.testing.assert_array_equal(fa.scan.ranges, fb.scan.ranges)  # bit-exact, NaN == NaN
        np.testing.assert_array_equal(fa.odom, fb.odom)
        np.testing.assert_allclose(fa.scan.angles, fb.scan.angles, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fa.scan.T_robot_laser, fb.scan.T_robot_laser, rtol=0, atol=mount_tol)
        assert fa.scan.range_max == fb.scan.range_max


@pytest.mark.parametrize("name", ["rt.clf", "rt.clf.gz"])
def test_write_read_round_trip_exact(tmp_path: Path, name: str) -> None:
    frames = synthetic_frames(n_frames=6, n_beams=361)
    p = tmp_path / name
    write_carmen(p, frames, header=["made by a test"])
    text = gzip.decompress(p.read_bytes()).decode() if name.endswith(".gz") else p.read_text()
    assert text.startswith("# made by a test\nPARAM robot_frontlaser_offset 0.2 ")
    log = read_carmen(p)
    _assert_frames_equal(frames, log.frames)
    assert list(tmp_path.iterdir()) == [p]  # no temp file left behind


def test_round_trip_general_mount_and_odometry(tmp_path: Path) -> None:
    frames = synthetic_frames(n_frames=4, n_beams=10, mount=(0.1, -0.05, 0.3))
    track = OdometryTrack(np.array([f.stamp for f in frames]), np.array([f.odom for f in frames]))
    p = tmp_path / "m.clf"
    write_carmen(p, frames, odometry=track)
    assert "PARAM" not in p.read_text()
    log = read_carmen(p)
    _assert_frames_equal(frames, log.frames)  # ODOM at the scan stamps: interpolation is exact
    assert log.odometry is not None
    np.testing.assert_array_equal(log.odometry.poses, track.poses)


def test_write_rejects_uneven_angles(tmp_path: Path) -> None:
    f = synthetic_frames(n_frames=1, n_beams=5)[0]
    bad = LaserScan(
        stamp=f.stamp,
        ranges=f.scan.ranges,
        angles=np.array([0.0, 0.1, 0.2, 0.35, 0.4]),
        range_min=0.0,
        range_max=10.0,
    )
    with pytest.raises(ValueError, match="not evenly spaced"):
        write_carmen(tmp_path / "u.clf", [Frame(0, bad, f.odom)])
    assert not (tmp_path / "u.clf").exists()


def test_gzip_detected_by_magic_and_truncated_gzip(tmp_path: Path) -> None:
    text = "\n".join(flaser_line(R5, T0 + i) for i in range(200)) + "\n"
    blob = gzip.compress(text.encode())
    (tmp_path / "log.txt").write_bytes(blob)  # no .gz extension
    assert len(read_carmen(tmp_path / "log.txt")) == 200
    (tmp_path / "cut.clf.gz").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(InputError, match=r"cut\.clf\.gz: corrupt or truncated gzip"):
        read_carmen(tmp_path / "cut.clf.gz")
    (tmp_path / "bad.gz").write_bytes(b"\x1f\x8b" + b"\x00" * 30)
    with pytest.raises(InputError, match="corrupt or truncated gzip"):
        read_carmen(tmp_path / "bad.gz")


def test_robotlaser_mount_from_poses(tmp_path: Path) -> None:
    robot = np.array([1.0, 2.0, 0.7])
    laser = geometry.compose(robot, [0.3, 0.1, -0.2])
    fields = " ".join(repr(float(v)) for v in [*laser, *robot])
    line = f"ROBOTLASER1 0 -1.0 2.0 0.5 20 0 0 5 1 2 3 4 5 0 {fields} 0 0 0 0 0 {T0} h {T0}"
    log = read_carmen(write_text(tmp_path / "r.clf", [line]))
    np.testing.assert_allclose(log.frames[0].scan.T_robot_laser, [0.3, 0.1, -0.2], atol=1e-12)
    np.testing.assert_array_equal(log.frames[0].odom, robot)
    np.testing.assert_allclose(log.frames[0].scan.angles, [-1.0, -0.5, 0.0, 0.5, 1.0])
    assert log.frames[0].scan.range_max == 20.0
