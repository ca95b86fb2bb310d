"""``slam2d run LOG --record run.mcap``: the recording reads back with rosbags and with the
``mcap`` package, its message counts match the run, its last OccupancyGrid is map.pgm cell for
cell and its last Path is trajectory.tum (a short simulated log)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.io.maps import read_ros_map
from slam2d.io.trajectory import read_tum
from tests.cli_helpers import one_line_error

runner = CliRunner()
pytestmark = pytest.mark.xdist_group("mcap_record")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A 200-scan simulated graph run with --record: (sim folder, run folder, mcap file)."""
    d = tmp_path_factory.mktemp("rec")
    res = runner.invoke(app, ["simulate", "--out", str(d / "sim"), "--set", "sim.steps=200"])
    assert res.exit_code == 0, res.output
    mcap = d / "run.mcap"
    args = ["run", str(d / "sim" / "log.clf"), "--out", str(d / "out"), "--record", str(mcap)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    return d / "sim", d / "out", mcap


def _rosbags_messages(path: Path) -> dict[str, list[Any]]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    out: dict[str, list[Any]] = {}
    with Reader(path) as reader:
        for conn, _t, raw in reader.messages():
            out.setdefault(conn.topic, []).append(ts.deserialize_cdr(raw, conn.msgtype))
    return out


def test_message_counts_match_the_run_in_rosbags_and_mcap(recorded: tuple[Path, Path, Path]) -> None:
    from mcap.reader import make_reader

    _, out, mcap = recorded
    report = json.loads((out / "report.json").read_text())
    n = report["processed_scans"]
    counts = report["recording"]["messages"]
    assert counts["/scan"] == counts["/odom"] == counts["/tf"] == n == 200
    assert counts["/tf_static"] == 1
    assert counts["/map"] == counts["/trajectory"] == counts["/graph"] >= 2  # first, ..., final
    msgs = _rosbags_messages(mcap)
    assert {k: len(v) for k, v in msgs.items()} == counts
    with mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    by_topic = {
        ch.topic: summary.statistics.channel_message_counts[cid] for cid, ch in summary.channels.items()
    }
    assert by_topic == counts
    from mcap_ros2.decoder import DecoderFactory  # a second, independent CDR decoder (Foxglove's)

    with mcap.open("rb") as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == sum(counts.values())
    last_map = [m for _, ch, _, m in decoded if ch.topic == "/map"][-1]
    np.testing.assert_array_equal(np.asarray(last_map.data, dtype=np.int8), msgs["/map"][-1].data)
    assert {s.name for s in summary.schemas.values()} >= {
        "sensor_msgs/msg/LaserScan",
        "nav_msgs/msg/OccupancyGrid",
        "visualization_msgs/msg/MarkerArray",
    }


def test_last_map_is_map_pgm_and_last_path_is_trajectory_tum(recorded: tuple[Path, Path, Path]) -> None:
    _, out, mcap = recorded
    msgs = _rosbags_messages(mcap)
    grid = msgs["/map"][-1]
    state, spec = read_ros_map(out / "map.yaml")  # [iy, ix], row 0 at the lowest y
    assert (grid.info.width, grid.info.height) == (spec.width, spec.height)
    assert grid.info.resolution == pytest.approx(spec.resolution)
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == pytest.approx(
        (spec.origin_x, spec.origin_y)
    )
    expected = np.select([state == 1, state == 0], [100, 0], -1).astype(np.int8)
    cells = np.asarray(grid.data, dtype=np.int8).reshape(spec.height, spec.width)
    np.testing.assert_array_equal(cells, expected)
    assert (cells == 100).sum() > 100 and (cells == 0).sum() > 1000

    traj = read_tum(out / "trajectory.tum")
    path = msgs["/trajectory"][-1]
    assert len(path.poses) == len(traj)
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])
    yaw = np.array([2 * np.arctan2(p.pose.orientation.z, p.pose.orientation.w) for p in path.poses])
    stamps = np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in path.poses])
    np.testing.assert_allclose(stamps, traj.stamps, atol=1e-6)
    np.testing.assert_allclose(xy, traj.poses[:, :2], atol=1e-6)  # trajectory.tum holds 6+ decimals
    dyaw = np.angle(np.exp(1j * (yaw - traj.poses[:, 2])))
    np.testing.assert_allclose(dyaw, 0.0, atol=1e-6)


def test_the_map_grows_every_five_seconds_of_log_time(recorded: tuple[Path, Path, Path]) -> None:
    """Before the final map, the recording holds the map as it grows: one every 5 s of log time
    (the writes are cheap, so the cost rule does not space them out on so small a map), each
    knowing at least the cells of the one before, with the path so far (thinned, ending at that
    moment's pose)."""
    _, _, mcap = recorded
    msgs = _rosbags_messages(mcap)

    def stamp(m: Any) -> float:
        return float(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)

    maps, paths = msgs["/map"][:-1], msgs["/trajectory"][:-1]
    scans = [stamp(m) for m in msgs["/scan"]]
    assert len(maps) >= int((scans[-1] - scans[0]) // 5.0) >= 3
    gaps = np.diff([stamp(m) for m in maps])
    assert np.all(gaps >= 5.0 - 1e-6)
    known = [int((np.asarray(m.data) != -1).sum()) for m in maps]
    assert known == sorted(known) and known[-1] > known[0] > 0
    assert (np.asarray(maps[0].data) == 100).sum() > 10
    for k, path in enumerate(paths):  # the first at the first scan: its one pose
        assert len(path.poses) >= min(k + 1, 2)
        assert stamp(path.poses[-1]) == pytest.approx(stamp(path), abs=1e-6)
    assert len(paths[-1].poses) < sum(1 for s in scans if s <= stamp(paths[-1]) + 1e-6)  # thinned


def test_scans_odometry_and_tf_are_the_logs(recorded: tuple[Path, Path, Path]) -> None:
    from slam2d.io.carmen import read_carmen

    sim, _, mcap = recorded
    log = read_carmen(sim / "log.clf")
    msgs = _rosbags_messages(mcap)
    first, scan = log.frames[0], msgs["/scan"][0]
    np.testing.assert_allclose(scan.ranges, first.scan.ranges.astype(np.float32))
    assert scan.angle_min == pytest.approx(first.scan.angles[0])
    assert scan.header.frame_id == "laser"
    odo = msgs["/odom"][-1]
    assert (odo.header.frame_id, odo.child_frame_id) == ("odom", "base_link")
    assert odo.pose.pose.position.x == pytest.approx(log.frames[199].odom[0])
    tf = msgs["/tf"][0]
    assert [(t.header.frame_id, t.child_frame_id) for t in tf.transforms] == [
        ("map", "odom"),
        ("odom", "base_link"),
    ]
    static = msgs["/tf_static"][0].transforms[0]
    assert (static.header.frame_id, static.child_frame_id) == ("base_link", "laser")
    markers = msgs["/graph"][-1].markers
    assert [m.header.frame_id for m in markers] == ["map", "map"] and len(markers[0].points) >= 2


def test_bad_record_paths_are_one_line_errors(recorded: tuple[Path, Path, Path], tmp_path: Path) -> None:
    sim, _, _ = recorded
    log = str(sim / "log.clf")
    for target, words in (
        (tmp_path / "nofolder" / "r.mcap", "does not exist"),
        (tmp_path / "r.bag", ".mcap"),
        (tmp_path, ".mcap"),
    ):
        args = ["run", log, "--out", str(tmp_path / "o"), "--max-scans", "5", "--record", str(target)]
        line = one_line_error(runner.invoke(app, args))
        assert str(target) in line and words in line, line
    assert not (tmp_path / "o" / "report.json").exists()  # checked before any work


def test_an_interrupted_run_leaves_a_complete_recording(
    recorded: tuple[Path, Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from slam2d import pipeline
    from tests.cli_helpers import failing_after

    monkeypatch.setattr(
        pipeline, "make_estimator", failing_after(pipeline.make_estimator, 50, KeyboardInterrupt())
    )
    sim, _, _ = recorded
    mcap, out = tmp_path / "cut.mcap", tmp_path / "out"
    res = runner.invoke(app, ["run", str(sim / "log.clf"), "--out", str(out), "--record", str(mcap)])
    assert res.exit_code == 130, res.output
    msgs = _rosbags_messages(mcap)
    assert len(msgs["/scan"]) == 50 and "/graph" not in msgs  # the stand-in estimator has no graph
    state, spec = read_ros_map(out / "map.yaml")
    cells = np.asarray(msgs["/map"][-1].data, dtype=np.int8).reshape(spec.height, spec.width)
    np.testing.assert_array_equal(cells, np.select([state == 1, state == 0], [100, 0], -1))
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary bag left
