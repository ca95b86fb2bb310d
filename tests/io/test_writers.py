"""Tests of the atomic writers, TUM trajectories, PNG / ROS map files and JSON reports."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from slam2d.errors import InputError
from slam2d.geometry import wrap_angle
from slam2d.io.atomic import atomic_path, atomic_write_bytes, atomic_write_text
from slam2d.io.maps import read_ros_map, write_png, write_ros_map
from slam2d.io.report import versions, write_report
from slam2d.io.trajectory import read_tum, write_tum
from slam2d.maps.grid import GridSpec
from slam2d.types import Trajectory


def test_tum_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    k = 500
    stamps = 976052905.167303 + np.cumsum(rng.uniform(1e-6, 0.2, k))
    poses = np.column_stack([rng.normal(0, 50, k), rng.normal(0, 50, k), rng.uniform(-np.pi, np.pi, k)])
    poses[0, 2] = np.pi  # the wrap point
    path = tmp_path / "traj.tum"
    write_tum(path, Trajectory(stamps, poses))
    back = read_tum(path)
    assert np.max(np.abs(back.stamps - stamps)) < 1e-6
    assert np.max(np.abs(back.poses[:, :2] - poses[:, :2])) < 1e-9
    assert np.max(np.abs(wrap_angle(back.poses[:, 2] - poses[:, 2]))) < 1e-9
    assert path.read_text().startswith("#")
    assert not list(tmp_path.glob(".*tmp*"))


def test_tum_reads_full_quaternion_and_comments(tmp_path: Path) -> None:
    path = tmp_path / "t.txt"
    # Line 2 is a half-turn about the horizontal axis at 0.15 rad: its yaw (0.3) comes only from the
    # qx*qy term of the full formula (the yaw-only formula would give 0).
    qz, qw = np.sin(0.15), np.cos(0.15)
    path.write_text(
        f"# comment\n\n1.0 1 2 0 0 0 {qz} {qw}\n  # indented comment\n2.0 3 4 0.5 {qw} {qz} 0 0\n"
    )
    traj = read_tum(path)
    np.testing.assert_allclose(traj.stamps, [1.0, 2.0])
    np.testing.assert_allclose(traj.poses[0], [1, 2, 0.3], atol=1e-12)
    np.testing.assert_allclose(traj.poses[1], [3, 4, 0.3], atol=1e-12)


@pytest.mark.parametrize(
    ("text", "line", "match"),
    [
        ("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n", 2, "expected 8"),
        ("# h\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 x 1\n", 3, "not a number"),
        ("1 0 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n", 3, "not after"),
        ("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", 2, "not after"),
        ("1 0 0 0 0 0 0 0\n", 1, "zero quaternion"),
        ("1 nan 0 0 0 0 0 1\n", 1, "non-finite"),
    ],
)
def test_tum_bad_input_names_line(tmp_path: Path, text: str, line: int, match: str) -> None:
    path = tmp_path / "bad.tum"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        read_tum(path)
    assert info.value.line == line
    assert str(path) in str(info.value)


def test_tum_empty_raises(tmp_path: Path) -> None:
    path = tmp_path / "empty.tum"
    path.write_text("# only a header\n\n")
    with pytest.raises(InputError, match="no poses"):
        read_tum(path)
    with pytest.raises(InputError):
        read_tum(tmp_path / "missing.tum")


def _three_state(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    return rng.integers(-1, 2, size=shape).astype(np.int8)


def test_ros_map_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    spec = GridSpec(resolution=0.05, origin_x=-12.325, origin_y=3.1, width=37, height=23)
    state = _three_state(rng, spec.shape)
    prob = np.where(state < 0, np.nan, np.where(state > 0, 0.9, 0.1))
    pgm, yml = write_ros_map(tmp_path / "map", prob, spec)
    assert pgm.name == "map.pgm" and yml.name == "map.yaml"
    assert pgm.read_bytes().startswith(b"P5\n37 23\n255\n")
    meta = yaml.safe_load(yml.read_text())
    assert meta["image"] == "map.pgm" and meta["mode"] == "trinary" and meta["negate"] == 0
    assert meta["origin"] == [-12.325, 3.1, 0.0]
    assert meta["occupied_thresh"] == 0.65 and meta["free_thresh"] == 0.196
    back, back_spec = read_ros_map(yml)
    assert back.dtype == np.int8
    np.testing.assert_array_equal(back, state)
    assert back_spec == spec
    # The first image row is the highest y; pixel values are map_server's 0 / 254 / 205.
    pix = np.asarray(Image.open(pgm))
    expected = np.select([state == 1, state == 0], [0, 254], 205)[::-1]
    np.testing.assert_array_equal(pix, expected)
    # Integer three-state input and a '.yaml' stem give the same files.
    write_ros_map(tmp_path / "map2.yaml", state, spec)
    np.testing.assert_array_equal(read_ros_map(tmp_path / "map2.yaml")[0], state)


def test_read_ros_map_rejects_rotated_origin(tmp_path: Path) -> None:
    spec = GridSpec(0.1, 0.0, 0.0, 4, 3)
    _, yml = write_ros_map(tmp_path / "m", np.zeros(spec.shape), spec)
    yml.write_text(yml.read_text().replace("0.0]", "0.5]"))
    with pytest.raises(InputError, match="rotated"):
        read_ros_map(yml)


def test_png_size_orientation_and_trajectory(tmp_path: Path) -> None:
    spec = GridSpec(resolution=0.1, origin_x=1.0, origin_y=-2.0, width=30, height=20)
    prob = np.zeros(spec.shape)
    prob[:, :5] = np.nan
    prob[18, 10] = 1.0  # high y -> near the top of the image
    path = tmp_path / "map.png"
    write_png(path, prob, spec)
    img = Image.open(path)
    assert img.size == (30, 20) and img.mode == "L"
    a = np.asarray(img)
    assert a[20 - 1 - 18, 10] == 0  # black occupied cell in row 1 from the top
    assert a[20 - 1 - 1, 10] == 255  # white free
    assert a[0, 0] == 128  # grey unknown
    assert int(np.argmin(a[:, 10])) < 5
    # Trajectory along y = origin_y + 0.25 (cell row 2 -> image row 17), drawn red.
    xy = np.column_stack([np.linspace(2.0, 3.5, 10), np.full(10, -2.0 + 0.25)])
    write_png(path, prob, spec, trajectory_xy=xy)
    rgb = np.asarray(Image.open(path))
    assert rgb.shape == (20, 30, 3)
    red = (rgb[..., 0] == 255) & (rgb[..., 1] == 0) & (rgb[..., 2] == 0)
    rows = np.flatnonzero(red.any(axis=1))
    assert rows.size and set(rows.tolist()) <= {16, 17, 18}
    with pytest.raises(ValueError, match="shape"):
        write_png(path, prob.T, spec)


class Boom(RuntimeError):
    pass


def test_atomic_writes_keep_old_file_on_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "out.txt"
    atomic_write_text(path, "old")
    with pytest.raises(Boom), atomic_path(path) as tmp:
        tmp.write_text("half-written")
        raise Boom
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]
    atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"new"
    # A failing PIL save through the writers leaves the previous PNG untouched.
    png = tmp_path / "m.png"
    spec = GridSpec(0.1, 0.0, 0.0, 3, 2)
    write_png(png, np.zeros(spec.shape), spec)
    before = png.read_bytes()

    def broken_save(self: Image.Image, fp: Path, *args: object, **kwargs: object) -> None:
        Path(fp).write_bytes(b"\x89PNG partial")
        raise Boom

    monkeypatch.setattr(Image.Image, "save", broken_save)
    with pytest.raises(Boom):
        write_png(png, np.ones(spec.shape), spec)
    assert png.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.png", "out.txt"]


def test_report_converts_numpy_and_records_versions(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    data = {
        "a": np.float32(1.5),
        "b": np.arange(3),
        "c": {"d": np.int64(7), "e": (np.bool_(True), float("nan"))},
        "p": tmp_path,
        "versions": versions(),
    }
    write_report(path, data)
    back = json.loads(path.read_text())
    assert back["a"] == 1.5 and back["b"] == [0, 1, 2]
    assert back["c"] == {"d": 7, "e": [True, None]}
    assert back["p"] == str(tmp_path)
    assert {"python", "numpy", "scipy", "numba", "slam2d", "platform"} <= set(back["versions"])


def test_a_full_disk_names_the_file_being_written(tmp_path: Path) -> None:
    import errno
    from unittest import mock

    def full(*_a: object, **_k: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    target = tmp_path / "report.json"
    target.write_text("old")
    with mock.patch("os.fsync", full), pytest.raises(OSError) as exc:
        atomic_write_text(target, "new")
    assert exc.value.errno == errno.ENOSPC and exc.value.filename == str(target)
    assert target.read_text() == "old" and not list(tmp_path.glob(".*.tmp*"))
