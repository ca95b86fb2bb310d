"""A ROS 2 MCAP recording of a run (``slam2d run LOG --record run.mcap``), written with rosbags.

Topics (ROS 2 Humble message definitions, CDR; stamps are the log's times):

- ``/scan`` ``sensor_msgs/msg/LaserScan`` (frame ``laser``) and ``/odom`` ``nav_msgs/msg/Odometry``
  (``odom`` -> ``base_link``): every processed scan and its odometry pose;
- ``/tf`` ``tf2_msgs/msg/TFMessage``: ``map -> odom`` (the estimate times the inverse odometry)
  and ``odom -> base_link`` at every scan; ``/tf_static``: ``base_link -> laser`` (the first scan's
  mounting) once;
- ``/map`` ``nav_msgs/msg/OccupancyGrid``, ``/trajectory`` ``nav_msgs/msg/Path`` and, for the
  graph estimator, ``/graph`` ``visualization_msgs/msg/MarkerArray`` (nodes, loop edges):
  every ``period_s`` seconds of log time (5 s, as slam_toolbox and GMapping publish their maps;
  further apart only where writing them costs more than ``cost_share`` of the run's wall time)
  the map as it grows: a log-odds grid into which every scan is ray-cast at the estimator's pose
  of the moment (what the robot believed then, before later loop closures moved it), the path
  of those poses (one pose per 10 cm or 5 deg) and the graph drawn on them; and once more at
  the end from the final result. So the last ``/map`` is the run's map.pgm cell for cell
  (row-major from the lower-left cell at ``info.origin``; -1 unknown, 0 free, 100 occupied)
  and the last ``/trajectory`` is trajectory.tum.

Chunks are zstd-compressed (MCAP's own chunk compression, which Foxglove, ``ros2 bag`` and the
``mcap`` package read): occupancy grids shrink about twentyfold.

The bag is written into a temporary folder beside the target; at the end (also at the end of an
interrupted or failed run) the writer is closed and its single ``.mcap`` file is renamed onto the
target, so the target is always a complete, indexed MCAP file (a run killed outright leaves no
target and a temporary folder ``.NAME.*.tmp`` that the next recording to the same target removes).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.config import GridConfig, LaserConfig
from slam2d.errors import InputError
from slam2d.maps.grid import GridSpec, to_three_state
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.sensors.preprocess import prepare_scan
from slam2d.types import Frame, Trajectory

__all__ = ["TOPICS", "McapRecorder", "check_record_target", "occupancy_values"]

TOPICS = {
    "/scan": "sensor_msgs/msg/LaserScan",
    "/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/trajectory": "nav_msgs/msg/Path",
    "/graph": "visualization_msgs/msg/MarkerArray",
}
MAP_FRAME, ODOM_FRAME, BASE_FRAME, LASER_FRAME = "map", "odom", "base_link", "laser"
SPHERE_LIST, LINE_LIST = 7, 5  # visualization_msgs/Marker types


def check_record_target(path: str | os.PathLike[str]) -> Path:
    """The recording's path, checked before the run: it must end in ``.mcap``, not be a folder,
    and its folder must exist and be writable; else :class:`InputError` naming it."""
    p = Path(path)
    if p.suffix != ".mcap":
        raise InputError(p, "--record needs a file name ending in .mcap")
    if p.is_dir():
        raise InputError(p, "--record names an existing folder, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(p, f"--record: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise InputError(p, "--record: not writable")
    return p


def occupancy_values(prob: Any) -> NDArray[np.int8]:
    """OccupancyGrid cell values ``[iy, ix]`` (row 0 at the lowest y) of a probability grid,
    with map.pgm's thresholds (:func:`slam2d.maps.grid.to_three_state`): -1, 0 or 100."""
    state = to_three_state(np.asarray(prob))
    out = np.full(state.shape, -1, dtype=np.int8)
    out[state == 0] = 0
    out[state == 1] = 100
    return out


PATH_STEP_XY, PATH_STEP_YAW = 0.1, float(np.deg2rad(5.0))
"""The growing path keeps a pose this far (m) or this much turned (rad) from the last it kept."""


class McapRecorder:
    """Writes the recording; ``frame()`` after every scan, ``due()``/``state()`` for the map,
    path and graph, ``close()`` at the end (see the module doc)."""

    def __init__(
        self,
        target: Path,
        graph: bool,
        period_s: float = 5.0,
        cost_share: float = 0.03,
        grid: GridConfig | None = None,
        laser: LaserConfig | None = None,
    ) -> None:
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.target = check_record_target(target)
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.period_s, self.cost_share = period_s, cost_share
        self.counts = dict.fromkeys(TOPICS, 0)
        if not graph:
            del self.counts["/graph"]
        parent = self.target.parent if str(self.target.parent) else Path(".")
        for stale in parent.glob(f".{self.target.name}.*.tmp"):
            shutil.rmtree(stale, ignore_errors=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", suffix=".tmp", dir=parent))
        self.writer = Writer(self.tmp / "bag", version=8, storage_plugin=StoragePlugin.MCAP)
        self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.writer.open()
        # the map as it grows and the poses it was drawn from (m, rad; map frame)
        self.grid_cfg = grid if grid is not None else GridConfig()
        self.live: OccupancyGrid | None = None  # started around the first pose
        self.laser = laser if laser is not None else LaserConfig()  # the returns the maps use
        self.live_stamps: list[float] = []
        self.live_poses: list[tuple[float, float, float]] = []
        self.path_stamps: list[float] = []  # the thinned path (PATH_STEP_XY / PATH_STEP_YAW)
        self.path_poses: list[tuple[float, float, float]] = []
        self.conns = {t: self.writer.add_connection(t, TOPICS[t], typestore=self.ts) for t in self.counts}
        self.next_state = -np.inf  # log time (s) of the next map/path/graph message
        self.not_before = 0.0  # wall time before which no snapshot is taken (cost share)
        self.last_stamp = 0.0
        self.closed = False

    # -- messages ----------------------------------------------------------------------------
    def _write(self, topic: str, msg: Any, stamp: float) -> None:
        data = self.ts.serialize_cdr(msg, TOPICS[topic])
        self.writer.write(self.conns[topic], int(round(stamp * 1e9)), data)
        self.counts[topic] += 1

    def _header(self, stamp: float, frame_id: str) -> Any:
        t = self.ts.types
        sec = int(np.floor(stamp))
        nsec = min(int(round((stamp - sec) * 1e9)), 999_999_999)
        return t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id
        )

    def _pose(self, p: Any) -> Any:
        t = self.ts.types
        half = 0.5 * float(p[2])
        q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(half)), w=float(np.cos(half)))
        return t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=0.0), orientation=q
        )

    def _transform(self, stamp: float, parent: str, child: str, p: Any) -> Any:
        t = self.ts.types
        half = 0.5 * float(p[2])
        q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(half)), w=float(np.cos(half)))
        tr = t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=float(p[0]), y=float(p[1]), z=0.0), rotation=q
        )
        return t["geometry_msgs/msg/TransformStamped"](
            header=self._header(stamp, parent), child_frame_id=child, transform=tr
        )

    def frame(self, frame: Frame, T_map_base: Any) -> None:
        """The scan, its odometry and the tf of one processed frame (``T_map_base``: the
        estimator's pose of the base after it, map frame, m and rad)."""
        t = self.ts.types
        stamp, scan, odom = float(frame.stamp), frame.scan, np.asarray(frame.odom, dtype=np.float64)
        if self.counts["/tf_static"] == 0:
            static = t["tf2_msgs/msg/TFMessage"](
                transforms=[self._transform(stamp, BASE_FRAME, LASER_FRAME, scan.T_robot_laser)]
            )
            self._write("/tf_static", static, stamp)
        n = len(scan.ranges)
        a0 = float(scan.angles[0]) if n else 0.0
        a1 = float(scan.angles[-1]) if n else 0.0
        inc = (a1 - a0) / (n - 1) if n > 1 else 0.0
        empty = np.zeros(0, dtype=np.float32)
        intens = empty if scan.intensities is None else np.asarray(scan.intensities, dtype=np.float32)
        msg = t["sensor_msgs/msg/LaserScan"](
            header=self._header(stamp, LASER_FRAME),
            angle_min=a0,
            angle_max=a1,
            angle_increment=inc,
            time_increment=0.0,
            scan_time=0.0,
            range_min=float(scan.range_min),
            range_max=float(scan.range_max),
            ranges=np.asarray(scan.ranges, dtype=np.float32),
            intensities=intens,
        )
        self._write("/scan", msg, stamp)
        cov = np.zeros(36, dtype=np.float64)
        twist = t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](
                linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            ),
            covariance=cov,
        )
        pose = t["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose(odom), covariance=cov)
        odo = t["nav_msgs/msg/Odometry"](
            header=self._header(stamp, ODOM_FRAME), child_frame_id=BASE_FRAME, pose=pose, twist=twist
        )
        self._write("/odom", odo, stamp)
        T_map_odom = geometry.compose(np.asarray(T_map_base, dtype=np.float64), geometry.inverse(odom))
        tf = t["tf2_msgs/msg/TFMessage"](
            transforms=[
                self._transform(stamp, MAP_FRAME, ODOM_FRAME, T_map_odom),
                self._transform(stamp, ODOM_FRAME, BASE_FRAME, odom),
            ]
        )
        self._write("/tf", tf, stamp)
        self.last_stamp = stamp
        base = np.asarray(T_map_base, dtype=np.float64)
        if self.live is None:
            self.live = OccupancyGrid(self.grid_cfg, center=(float(base[0]), float(base[1])))
        pts, hits = prepare_scan(scan, self.laser).all_points()
        if len(pts):
            self.live.integrate_scan(base, scan.T_robot_laser, pts, hits)
        p = (float(base[0]), float(base[1]), float(base[2]))
        self.live_stamps.append(stamp)
        self.live_poses.append(p)
        if self.path_poses:
            q = self.path_poses[-1]
            far = (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 >= PATH_STEP_XY**2
            if not far and abs(float(geometry.wrap_angle(p[2] - q[2]))) < PATH_STEP_YAW:
                return
        self.path_stamps.append(stamp)
        self.path_poses.append(p)

    def live_state(self, stamp: float, graph: dict[str, Any] | None) -> None:
        """Write the map as it grows, the path of the poses so far (thinned to one per
        :data:`PATH_STEP_XY` / :data:`PATH_STEP_YAW`, the last one always) and the graph on them,
        at log time ``stamp`` (s)."""
        if self.live is None:
            return
        started = time.perf_counter()
        self._write_map(stamp, self.live)
        path_stamps, path_poses = list(self.path_stamps), list(self.path_poses)
        if self.live_stamps and path_stamps[-1] != self.live_stamps[-1]:
            path_stamps.append(self.live_stamps[-1])
            path_poses.append(self.live_poses[-1])
        path = Trajectory(np.asarray(path_stamps, dtype=np.float64), np.asarray(path_poses).reshape(-1, 3))
        self._write_path(stamp, path)
        if "/graph" in self.counts:
            poses = np.asarray(self.live_poses, dtype=np.float64).reshape(-1, 3)
            self._write_graph(stamp, Trajectory(np.asarray(self.live_stamps), poses), graph)
        # the first write pays for building the message serialisers: it spaces nothing out
        self._space(stamp, time.perf_counter() - started if self.counts["/map"] > 1 else 0.0)

    def _space(self, stamp: float, spent: float) -> None:
        """The next map, path and graph: ``period_s`` of log time after ``stamp``, and no sooner
        than ``spent`` (s, what these took) allows within ``cost_share`` of the wall time."""
        self.next_state = stamp + self.period_s
        self.not_before = time.perf_counter() + (spent / self.cost_share if self.cost_share > 0 else 0.0)

    def due(self, stamp: float) -> bool:
        """Whether the map, path and graph are due at log time ``stamp`` (s)."""
        return stamp >= self.next_state and time.perf_counter() >= self.not_before

    def _final_state(self, stamp: float, result: Any, graph: dict[str, Any] | None) -> None:
        """Write the map, path and graph of the run's final ``result`` (a SlamResult) at log
        time ``stamp`` (the last of the recording: nothing is spaced out after it)."""
        self._write_map(stamp, result.grid)
        self._write_path(stamp, result.trajectory)
        if "/graph" in self.counts:
            self._write_graph(stamp, result.trajectory, graph)

    def _write_map(self, stamp: float, grid: Any) -> None:
        t = self.ts.types
        spec: GridSpec = grid.spec
        values = occupancy_values(grid.probability_with_unknown())
        origin = self._pose((spec.origin_x, spec.origin_y, 0.0))
        info = t["nav_msgs/msg/MapMetaData"](
            map_load_time=self._header(stamp, "").stamp,
            resolution=float(spec.resolution),
            width=int(spec.width),
            height=int(spec.height),
            origin=origin,
        )
        msg = t["nav_msgs/msg/OccupancyGrid"](
            header=self._header(stamp, MAP_FRAME), info=info, data=np.ascontiguousarray(values).reshape(-1)
        )
        self._write("/map", msg, stamp)

    def _write_path(self, stamp: float, traj: Trajectory) -> None:
        t = self.ts.types
        poses = [
            t["geometry_msgs/msg/PoseStamped"](header=self._header(float(s), MAP_FRAME), pose=self._pose(p))
            for s, p in zip(traj.stamps, traj.poses, strict=True)
        ]
        self._write(
            "/trajectory", t["nav_msgs/msg/Path"](header=self._header(stamp, MAP_FRAME), poses=poses), stamp
        )

    def _marker(
        self, stamp: float, ident: int, kind: int, points: Any, rgba: tuple[float, ...], size: float
    ) -> Any:
        t = self.ts.types
        pts = [t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0) for x, y in points]
        fields = getattr(t["visualization_msgs/msg/Marker"], "__dataclass_fields__", {})
        kw: dict[str, Any] = {}
        if "texture" in fields:  # newer Marker definitions carry texture and mesh fields
            kw = {
                "texture_resource": "",
                "texture": t["sensor_msgs/msg/CompressedImage"](
                    header=self._header(stamp, ""), format="", data=np.zeros(0, dtype=np.uint8)
                ),
                "uv_coordinates": [],
                "mesh_file": t["visualization_msgs/msg/MeshFile"](
                    filename="", data=np.zeros(0, dtype=np.uint8)
                ),
            }
        return t["visualization_msgs/msg/Marker"](
            header=self._header(stamp, MAP_FRAME),
            ns="slam2d_graph",
            id=ident,
            type=kind,
            action=0,
            pose=self._pose((0.0, 0.0, 0.0)),
            scale=t["geometry_msgs/msg/Vector3"](x=size, y=size, z=size),
            color=t["std_msgs/msg/ColorRGBA"](r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
            lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False,
            points=pts,
            colors=[],
            text="",
            mesh_resource="",
            mesh_use_embedded_materials=False,
            **kw,
        )

    def _write_graph(self, stamp: float, traj: Trajectory, graph: dict[str, Any] | None) -> None:
        t = self.ts.types
        g = graph or {}
        scans = np.asarray(g.get("node_scans") or [], dtype=np.int64)
        scans = scans[(scans >= 0) & (scans < len(traj))]
        nodes = traj.poses[scans, :2] if len(scans) else np.zeros((0, 2))
        all_scans = np.asarray(g.get("node_scans") or [], dtype=np.int64)
        loops = np.asarray(g.get("loops") or [], dtype=np.int64).reshape(-1, 2)
        ends: list[Any] = []
        for i, j in loops:
            if max(i, j) < len(all_scans) and max(all_scans[i], all_scans[j]) < len(traj):
                ends += [traj.poses[all_scans[i], :2], traj.poses[all_scans[j], :2]]
        markers = [
            self._marker(stamp, 0, SPHERE_LIST, nodes, (0.1, 0.3, 0.9, 1.0), 0.15),
            self._marker(stamp, 1, LINE_LIST, ends, (0.1, 0.6, 0.9, 0.8), 0.03),
        ]
        self._write("/graph", t["visualization_msgs/msg/MarkerArray"](markers=markers), stamp)

    # -- the end -----------------------------------------------------------------------------
    def close(self, result: Any = None, graph: dict[str, Any] | None = None) -> dict[str, Any]:
        """Write the final map, path and graph of ``result`` (if any), close the bag and rename
        its MCAP file onto the target; returns the recording's summary for report.json."""
        if self.closed:
            return self.summary()
        try:
            if result is not None and len(result.trajectory):
                stamp = max(self.last_stamp, float(result.trajectory.stamps[-1]))
                self._final_state(stamp, result, graph)
        finally:
            self.closed = True
            self.writer.close()
            files = sorted(self.tmp.rglob("*.mcap"))
            try:
                if files:
                    os.replace(files[0], self.target)
            finally:
                shutil.rmtree(self.tmp, ignore_errors=True)
        return self.summary()

    def abort(self) -> None:
        """Close without renaming (the target is left as it was)."""
        if not self.closed:
            self.closed = True
            with contextlib.suppress(Exception):
                self.writer.close()
            shutil.rmtree(self.tmp, ignore_errors=True)

    def summary(self) -> dict[str, Any]:
        return {
            "path": str(self.target.resolve()),
            "messages": dict(self.counts),
            "format": "mcap (ROS 2, CDR)",
        }
