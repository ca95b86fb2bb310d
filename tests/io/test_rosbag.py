"""ROS bag reader: synthetic ROS1/ROS2 bags read back exactly, topic selection, errors, Intel bag."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from slam2d.errors import InputError
from slam2d.io.relations import read_relations
from slam2d.io.rosbag import read_rosbag
from slam2d.sensors.sync import nearest_indices

from .conftest import write_bag

T0_NS = 1_700_000_000_123_456_789


def _data(k: int = 8, n: int = 45) -> tuple[np.ndarray, list[int], np.ndarray, list[int]]:
    rng = np.random.default_rng(1)
    scans = rng.uniform(0.1, 29.0, (k, n)).astype(np.float32).astype(np.float64)
    scans[:, 0] = np.nan
    scans[:, 1] = np.inf
    scan_ns = [T0_NS + i * 100_000_000 for i in range(k)]
    odom = np.column_stack([np.arange(k) * 0.5, np.arange(k) * -0.25, np.linspace(-3.0, 3.0, k)])
    return scans, scan_ns, odom, list(scan_ns)


@pytest.mark.parametrize(
    ("ros1", "storage", "name"), [(True, "", "t.bag"), (False, "sqlite3", "t2"), (False, "mcap", "t3")]
)
def test_bag_round_trip_exact(tmp_path: Path, ros1: bool, storage: str, name: str) -> None:
    scans, scan_ns, odom, odom_ns = _data()
    mount = (0.12, -0.03, 0.4)
    p = write_bag(tmp_path / name, scans, scan_ns, odom, odom_ns, mount, ros1=ros1, storage=storage)
    log = read_rosbag(p)
    assert len(log) == scans.shape[0] and log.notes == []
    for i, f in enumerate(log.frames):
        np.testing.assert_array_equal(f.scan.ranges, scans[i])  # float32 -> float64 exact
        assert f.stamp == (scan_ns[i] // 10**9) + (scan_ns[i] % 10**9) * 1e-9
        np.testing.assert_allclose(f.odom, odom[i], rtol=0, atol=1e-9)
        np.testing.assert_allclose(f.scan.T_robot_laser, mount, rtol=0, atol=1e-7)
        inc = float(np.float32(np.pi / 44))
        np.testing.assert_array_equal(f.scan.angles, float(np.float32(-np.pi / 2)) + np.arange(45) * inc)
        assert f.scan.time_offsets is not None
        np.testing.assert_allclose(f.scan.time_offsets[-1], 44 * float(np.float32(1e-4)))
        assert f.scan.range_min == pytest.approx(0.1) and f.scan.range_max == 30.0
        assert not f.scan.valid()[0] and not f.scan.valid()[1]
    if not ros1:
        assert len(read_rosbag(next(p.glob("*.mcap" if storage == "mcap" else "*.db3")))) == len(log)


def test_topics_missing_and_errors(tmp_path: Path) -> None:
    scans, scan_ns, odom, odom_ns = _data(k=3)
    p = write_bag(tmp_path / "t.bag", scans, scan_ns, odom, odom_ns, (0.0, 0.0, 0.0), ros1=True)
    with pytest.raises(
        InputError, match=r"LaserScan topic '/laser' not in bag; available LaserScan topics: /scan"
    ):
        read_rosbag(p, scan_topic="/laser")
    with pytest.raises(InputError, match=r"available Odometry topics: /odom"):
        read_rosbag(p, odom_topic="/wheels")
    cut = tmp_path / "cut.bag"
    cut.write_bytes(p.read_bytes()[:3000])
    with pytest.raises(InputError, match=r"cut\.bag: corrupt or unreadable bag") as exc:
        read_rosbag(cut)
    assert "\n" not in str(exc.value)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    with pytest.raises(InputError, match="corrupt or unreadable bag"):
        read_rosbag(junk)
    with pytest.raises(InputError, match="file not found"):
        read_rosbag(tmp_path / "nope.bag")


def test_several_scan_topics_pick_busiest(tmp_path: Path) -> None:
    scans, scan_ns, odom, odom_ns = _data(k=4)
    p = write_bag(
        tmp_path / "t.bag",
        scans,
        scan_ns,
        odom,
        odom_ns,
        (0.0, 0.0, 0.0),
        ros1=True,
        extra_scan_topic="/scan_front",
    )
    log = read_rosbag(p)
    assert len(log) == 4
    assert log.notes == ["several LaserScan topics: using /scan (4 messages), ignored /scan_front"]
    assert len(read_rosbag(p, scan_topic="/scan_front")) == 1


def test_intel_bag(data_dir: Path) -> None:
    t = time.perf_counter()
    log = read_rosbag(data_dir / "intel.bag")
    elapsed = time.perf_counter() - t
    print(f"intel.bag read in {elapsed:.2f} s")
    assert elapsed < 60.0
    assert len(log) == 13631 and {len(f.scan) for f in log.frames} == {180}
    s = log.frames[0].scan
    assert s.angles[0] == pytest.approx(-np.pi / 2, abs=1e-6) and s.angles[-1] == pytest.approx(
        np.pi / 2, abs=1e-5
    )
    np.testing.assert_array_equal(s.T_robot_laser, [0.0, 0.0, 0.0])
    # 216 stale /odom messages (a pose from before, with a new stamp) are dropped as spikes.
    assert log.odometry is not None and len(log.odometry) == 26915 - 216
    assert any(n.startswith("216 odometry samples that jumped away") for n in log.notes)
    rel = read_relations(data_dir / "intel.relations")
    stamps = np.array([f.stamp for f in log.frames])
    for q in (rel.t1, rel.t2):
        assert np.max(np.abs(stamps[nearest_indices(stamps, q)] - q)) < 1e-5
