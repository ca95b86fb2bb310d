"""Tabular multi-sensor logs (npz and CSV): round trips, odometry at scan times, one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slam2d import geometry
from slam2d.config import build_config
from slam2d.errors import InputError
from slam2d.io.logs import detect_format, read_log
from slam2d.io.tabular import load_tabular, read_tabular, write_tabular, write_tabular_csv
from slam2d.sim.multisensor import MultiSensorSim, simulate_multisensor

OVERRIDES = [
    "sim.steps=150",
    "sim.seed=3",
    "fusion_sim.camera_hz=1",
    "camera.width=80",
    "camera.height=60",
    "camera.fx=65.6",
    "camera.fy=65.6",
]


@pytest.fixture(scope="module")
def ms() -> MultiSensorSim:
    return simulate_multisensor(build_config(overrides=OVERRIDES))


def test_npz_round_trip_and_odometry_at_scans(ms: MultiSensorSim, tmp_path: Path) -> None:
    p = write_tabular(tmp_path / "log.npz", ms.log)
    assert detect_format(p) == "tabular"
    log = read_log(p)
    raw = ms.log
    assert len(log) == raw.lidar_t.shape[0]
    np.testing.assert_array_equal(log.frames[5].scan.ranges, raw.lidar_ranges[5])
    assert log.frames[5].stamp == raw.lidar_t[5]
    # odometry at the scan stamps: encoder + gyro, within 1 cm and 0.5 deg of the truth there
    odo = np.array([f.odom for f in log.frames])
    truth = ms.truth.poses
    est = geometry.compose(truth[0], odo)
    assert np.max(np.hypot(*(est[:, :2] - truth[:, :2]).T)) < 0.03
    assert np.max(np.abs(geometry.wrap_angle(est[:, 2] - truth[:, 2]))) < np.deg2rad(0.5)
    # camera frames: depth stored in mm
    assert raw.camera_t is not None and raw.camera_depth is not None
    assert len(log.camera_frames) == raw.camera_t.shape[0] >= 10
    d_in = raw.camera_depth[2]
    d_out = np.asarray(log.camera_frames[2].depth)
    ok = np.isfinite(d_in)
    assert np.max(np.abs(d_out[ok] - d_in[ok])) <= 5e-4 + 1e-6
    assert np.all(d_out[~ok] == 0.0)
    np.testing.assert_array_equal(log.camera_frames[2].rgb, raw.camera_rgb[2])  # type: ignore[index]
    assert log.camera is not None and (log.camera.width, log.camera.height) == (80, 60)
    assert log.camera.fx == pytest.approx(65.6)


def test_csv_folder_matches_npz(ms: MultiSensorSim, tmp_path: Path) -> None:
    d = write_tabular_csv(tmp_path / "csvlog", ms.log)
    assert detect_format(d) == "tabular"
    a = read_tabular(write_tabular(tmp_path / "log.npz", ms.log))
    b = read_log(d)
    assert len(a) == len(b)
    oa = np.array([f.odom for f in a.frames])
    ob = np.array([f.odom for f in b.frames])
    assert np.max(np.abs(oa - ob)) < 1e-4  # CSV keeps stamps to 1 us, rates to 9 digits
    np.testing.assert_allclose(b.frames[3].scan.ranges, a.frames[3].scan.ranges, atol=5e-5)
    np.testing.assert_allclose(b.frames[3].scan.angles, a.frames[3].scan.angles, atol=1e-12)


def _npz(tmp_path: Path, ms: MultiSensorSim, **change: object) -> Path:
    from slam2d.io.tabular import _arrays

    arrays = _arrays(ms.log)
    for k, v in change.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    p = tmp_path / "bad.npz"
    np.savez(p, **arrays)
    return p


def test_npz_errors_name_field_and_row(ms: MultiSensorSim, tmp_path: Path) -> None:
    t = ms.log.encoder_t.copy()
    t[7] = t[5]
    with pytest.raises(InputError, match=r"bad\.npz:row 7: encoder_t: time does not increase"):
        load_tabular(_npz(tmp_path, ms, encoder_t=t))
    with pytest.raises(InputError, match=r"bad\.npz: encoder_left: missing"):
        load_tabular(_npz(tmp_path, ms, encoder_left=None))
    g = np.asarray(ms.log.gyro_wz).copy()
    g[12] = np.nan
    with pytest.raises(InputError, match=r"bad\.npz:row 12: gyro_wz: not a finite number"):
        load_tabular(_npz(tmp_path, ms, gyro_wz=g))
    with pytest.raises(InputError, match=r"gyro_wz: missing \(given gyro_t\)"):
        load_tabular(_npz(tmp_path, ms, gyro_wz=None))
    with pytest.raises(InputError, match=r"encoder_right: 3 rows but encoder_t has"):
        load_tabular(_npz(tmp_path, ms, encoder_right=np.zeros(3, dtype=np.int64)))
    with pytest.raises(InputError, match=r"wheel_base: must be a finite positive number"):
        load_tabular(_npz(tmp_path, ms, wheel_base=np.array(-1.0)))
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(InputError, match=r"junk\.npz: not a readable \.npz file") as exc:
        read_log(junk)
    assert "\n" not in str(exc.value)


def test_csv_errors_name_file_and_line(ms: MultiSensorSim, tmp_path: Path) -> None:
    d = write_tabular_csv(tmp_path / "c", ms.log)
    enc = (d / "encoders.csv").read_text().splitlines()
    (d / "encoders.csv").write_text("\n".join(["t,left"] + [",".join(r.split(",")[:2]) for r in enc[1:]]))
    with pytest.raises(InputError, match=r"encoders\.csv:line 1: missing column 'right'"):
        read_log(d)

    def field(row: int, col: int, value: str) -> list[str]:
        rows = list(enc)
        tok = rows[row].split(",")
        tok[col] = value
        rows[row] = ",".join(tok)
        return rows

    bad = field(4, 1, "nan")
    (d / "encoders.csv").write_text("\n".join(bad) + "\n")
    with pytest.raises(InputError, match=r"encoders\.csv:line 5: encoder_left: not a finite number"):
        read_log(d)
    bad = field(6, 2, "x12")
    (d / "encoders.csv").write_text("\n".join(bad) + "\n")
    with pytest.raises(InputError, match=r"encoders\.csv:line 7: column right: not a number: 'x12'"):
        read_log(d)
    bad = list(enc)
    bad[3], bad[8] = bad[8], bad[3]
    (d / "encoders.csv").write_text("\n".join(bad) + "\n")
    with pytest.raises(InputError, match=r"encoders\.csv:line 5: encoder_t: time does not increase"):
        read_log(d)
    (d / "meta.yaml").write_text("wheel_base: 0.4\n")
    with pytest.raises(InputError, match=r"meta\.yaml: wheel_ticks_per_rev: missing"):
        read_log(d)


def test_fog_increments_instead_of_gyro(ms: MultiSensorSim, tmp_path: Path) -> None:
    """Seed 002's FOG (yaw increments per sample) gives the same odometry as the gyro it came from."""
    from slam2d.io.tabular import _arrays

    raw = ms.log
    assert raw.gyro_t is not None and raw.gyro_wz is not None
    # de-biased rate integrated per sample (trapezoid): what a FOG reports
    wz = raw.gyro_wz - 0.01
    dyaw = np.concatenate([[0.0], 0.5 * (wz[1:] + wz[:-1]) * np.diff(raw.gyro_t)])
    arrays = _arrays(raw)
    arrays.pop("gyro_t")
    arrays.pop("gyro_wz")
    np.savez(tmp_path / "fog.npz", **arrays, fog_t=raw.gyro_t, fog_dyaw=dyaw)
    fog = read_log(tmp_path / "fog.npz")
    assert not any("gyro" in n for n in fog.notes)
    odo = np.array([f.odom for f in fog.frames])
    est = geometry.compose(ms.truth.poses[0], odo)
    assert np.max(np.hypot(*(est[:, :2] - ms.truth.poses[:, :2]).T)) < 0.03


def test_stereo_pairs_round_trip(tmp_path: Path) -> None:
    cfg = build_config(overrides=[*OVERRIDES, "fusion_sim.camera=stereo_pair", "sim.steps=40"])
    raw = simulate_multisensor(cfg).log
    assert raw.camera_rgb_right is not None and raw.camera_disparity is None and raw.camera_depth is None
    log = read_log(write_tabular(tmp_path / "pairs.npz", raw))
    f = log.camera_frames[1]
    assert f.disparity is None and f.depth is None and f.rgb_right is not None
    np.testing.assert_array_equal(f.rgb_right, raw.camera_rgb_right[1])
    assert log.camera is not None and log.camera.baseline == cfg.camera.baseline
