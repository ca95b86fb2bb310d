"""Graph SLAM from local maps (Kd-ICP registration in a pose graph): ICP scan tracking,
local-map registration, verified loop closures and pose-graph relaxation with GTSAM.

Per frame:

1. **Tracking.** The scan (fused to one point per ``graph.track_cell``) is registered by
   point-to-line ICP against the stored local maps near the robot, starting from the previous
   pose composed with the odometry increment (returns beyond ``graph.map_radius`` left out).
   When the registration is poorly supported, a wide ICP pass, then a correlative search over
   the prediction's uncertainty, then one over every heading (a turn the odometry missed,
   accepted only when unambiguous) are tried before the odometry prediction is kept. The
   result is held relative to the *active* local map's origin.
   With ``graph.odometry_check`` the odometry is checked against the tracking first
   (:mod:`slam2d.graph.odometry_faults`: jumps, frozen odometry, disagreements); a suspected
   step, and every scan inside a fault window, is tracked from the tracked constant velocity's
   prediction as well, and that result is kept only where the tracking supports it better
   (then the odometry edges get the tracked increments).
2. **Local maps.** The scan's hits go into the active map's hash table (``CellHash``). When the
   robot has moved more than ``graph.node_distance`` or turned more than ``graph.node_angle_deg``
   from the active map's origin, that map is closed (its cloud, normals and kd-tree are built)
   and a new active map starts at the current pose.
3. **Registration.** A closed map is registered against the recent stored maps within
   ``graph.register_radius``; every verified registration is an edge, and the map's position is
   the information-weighted mean of what they say (Pomerleau 2009 averages them). Where none is
   verified, the tracked offset of the map's first scan joins it to the previous map
   (``graph.track_edges``; keyframe logs, a metre between scans), else an odometry edge with
   the error-propagated covariance (``motion.covariance``).
4. **Loop closure.** Older maps near the new one (one per earlier visit) are registered too, in
   two passes (wide, then tight pair distance); a verified result becomes an edge with a robust
   kernel (``graph.kernel``).
5. **Relaxation.** iSAM2 takes the new node and edges after every map; the result ends with one
   batch Levenberg-Marquardt pass (``graph.final_batch``), a last sweep of loop closures over
   the relaxed graph, and graduated non-convexity over the loop edges (``graph.loop_gnc``,
   Yang et al. 2020), which drops the closures the rest of the graph cannot explain.

Output: a pose for every scan (its map's optimised pose composed with the tracked offset,
optionally polished against the final map, ``graph.relocalize``) and the occupancy grid
rendered from all scans at those poses.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d import geometry
from slam2d.config import SlamConfig
from slam2d.errors import EstimatorError
from slam2d.estimator import MIN_MATCH_POINTS, Estimate, ScanLog, SlamResult, no_scans_error, skipped_scan
from slam2d.geometry import estimate_normals
from slam2d.graph.loop_closure import correlative_search, loop_candidates, register_maps
from slam2d.graph.odometry_faults import OdometryMonitor, nearer_cv, prefer_cv
from slam2d.graph.pose_graph import Edge, PoseGraph
from slam2d.maps.occupancy import OccupancyGrid
from slam2d.matching.icp import IcpResult, icp_point_to_line
from slam2d.matching.local_maps import CellHash, LocalMap, LocalMapStore, fuse_cells
from slam2d.matching.nearest import PointGrid
from slam2d.matching.relocalize import relocalize_poses
from slam2d.matching.verify import Verdict, verify
from slam2d.motion.covariance import RelativePoseAccumulator, compound
from slam2d.motion.odometry import odometry_pose_covariance
from slam2d.sensors.preprocess import prepare_scan
from slam2d.timing import timed
from slam2d.types import Frame

FloatArray = NDArray[np.float64]


@dataclass
class _ActiveMap:
    """The local map being filled: its node index, origin scan, offset from the previous node
    ``T_prev_this`` (tracked) and the odometry edge from the previous node (pose, covariance)."""

    index: int
    scan_index: int
    cells: CellHash
    from_prev: FloatArray = field(default_factory=lambda: np.zeros(3))
    odom_pose: FloatArray = field(default_factory=lambda: np.zeros(3))
    odom_cov: FloatArray = field(default_factory=lambda: np.zeros((3, 3)))
    track_cov: FloatArray | None = None  # covariance of from_prev (frame of the previous node)
    session_start: bool = False  # the first map of a session: no odometry joins it to the previous


def _rotate_cov(cov: FloatArray, theta: float) -> FloatArray:
    """A pose covariance ``(3, 3)`` turned by ``theta`` (rad): ``R C R^T`` with ``R`` the planar
    rotation by ``theta``; a covariance in a frame at heading ``theta`` into the world frame, or
    with ``-theta`` from the world into that frame."""
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out: FloatArray = rot @ cov @ rot.T
    return out


@dataclass(frozen=True)
class _Closure:
    """A verified loop closure ``T_j_i`` = ``z`` (covariance ``cov``, frame ``j``) between an old
    map ``j`` and a new one ``i``; ``correction`` is how far (m, rad) it moves the graph's
    estimate."""

    j: int
    i: int
    z: FloatArray
    cov: FloatArray
    correction: tuple[float, float]


@dataclass
class _Target:
    """The tracking target: world points ``(P, 2)``, their normals and nearest-neighbour grid."""

    points: FloatArray
    normals: FloatArray
    grid: PointGrid


@dataclass
class _TrackProblem:
    """One scan's tracking: the scan ``src`` ``(M, 2)`` (robot frame), the target local maps, the
    prediction ``(3,)`` and its covariance ``(3, 3)`` (world frame), and the ICP's prior."""

    slam: GraphSlam
    src: FloatArray
    target: _Target
    predicted: FloatArray
    pred_cov: FloatArray
    prior: tuple[FloatArray, FloatArray] | None
    # where a turn search is centred (the prediction's position at the previous scan's heading)
    # and how far it may look: the most the robot can have turned since the last tracked scan
    turn_center: FloatArray | None = None
    turn_limit: float = np.pi

    def run(self, start: FloatArray, distance: float) -> IcpResult:
        """Point-to-line ICP of the scan on the target from ``start``, pairs within ``distance`` m."""
        g = self.slam.gc
        t = self.target
        return icp_point_to_line(
            self.src,
            t.points,
            t.normals,
            t.grid,
            start,
            distance,
            max_iterations=g.icp_iterations,
            prior=self.prior,
            prior_ratio=g.track_prior_ratio,
        )

    def check(
        self, res: IcpResult, max_deg: float | None = None, reference: FloatArray | None = None
    ) -> Verdict:
        """Is ``res`` a fit (inliers, residual, correction of ``reference``, default the
        prediction, within ``max_deg``, default ``graph.max_correction_deg``)?"""
        g = self.slam.gc
        deg = g.max_correction_deg if max_deg is None else max_deg
        return verify(
            res,
            self.predicted if reference is None else reference,
            g.min_inlier_ratio,
            g.track_max_residual,
            g.max_correction,
            np.deg2rad(deg),
            require_converged=False,
        )

    def turn_reach(self, syaw: float) -> bool:
        """Whether the turn search reaches headings beyond the prediction's ``syaw`` (rad)."""
        if self.turn_center is None:
            return False
        off = abs(geometry.wrap_angle(float(self.turn_center[2]) - float(self.predicted[2])))
        return bool(off + self.turn_limit > syaw)

    def search(self, syaw: float, center: FloatArray | None = None) -> tuple[IcpResult, float]:
        """A correlative search over the prediction's uncertainty (``syaw`` rad either side of
        ``center``'s heading, default the prediction), then ICP from its optimum; returns the
        result and the search's heading ambiguity (the best score at a heading 10 deg or more
        from the optimum, over the optimum's: a corridor's axis is no doubt about the heading)."""
        g = self.slam.gc
        sd = np.sqrt(np.maximum(np.diag(self.pred_cov), 0.0))
        sxy = min(max(g.track_search_xy, 3.0 * float(max(sd[0], sd[1]))), g.max_correction)
        match = correlative_search(
            self.src,
            self.target.points,
            self.predicted if center is None else center,
            sxy,
            syaw,
            0.05,
            max_points=300,
            distinct_xy=np.inf,
            distinct_yaw=float(np.deg2rad(10.0)),
        )
        self.slam.n_track_search += 1
        return self.run(self.run(match.pose, g.loop_distance).pose, g.track_distance), match.ambiguity


class GraphSlam:
    """Local-map graph SLAM with Kd-ICP registration and GTSAM relaxation (see the module doc).

    Sessions (``slam2d run --continue``): :meth:`end_session` closes the open local map and
    :meth:`start_session` places the next frame, from a new log, at a pose in the same map; the
    maps of earlier sessions then count as recent for tracking and local registration wherever
    the robot is near them (they are relaxed already), and loop closure joins the sessions.
    """

    _session_first = 0  # index of the first local map of the current session
    _track_dt = 0.0  # (state files written before it was kept)
    _session_pose: FloatArray | None = None  # world pose of the next session's first frame
    _session_sigma = (0.5, float(np.deg2rad(10.0)))  # its std (m, rad), for a joining edge

    def __init__(self, cfg: SlamConfig) -> None:
        self.cfg = cfg
        self.gc = cfg.graph
        g = self.gc
        self.graph = PoseGraph(kernel=g.kernel, kernel_k=g.kernel_k)
        self.store = LocalMapStore()
        m = cfg.motion
        self._odom = RelativePoseAccumulator(m.alphas, (m.min_std_xy, m.min_std_theta))
        self._active: _ActiveMap | None = None
        self._active_world = np.zeros(3)
        self._rel = np.zeros(3)  # T_activeorigin_robot
        self._prev_odom: FloatArray | None = None
        self._target: _Target | None = None
        self._edge_floor = (
            np.diag([g.edge_min_std_xy, g.edge_min_std_xy, np.deg2rad(g.edge_min_std_theta_deg)]) ** 2
        )
        # per scan
        self._scan_node: list[int] = []
        self._scan_rel: list[FloatArray] = []
        self._scans = ScanLog()
        self.n_skipped = 0
        self._scan_match: list[FloatArray] = []
        self.n_track_fail = 0
        self.n_track_edges = 0
        self.n_track_search = 0
        self.n_track_turns = 0
        self.n_track_rechecks = 0
        self.n_track_second = 0
        self._last_corr = np.zeros(3)  # the last tracked scan's correction of its prediction
        self.n_local_edges = 0
        self.n_local_rejected = 0
        self.n_loop_tried = 0
        self.n_loops = 0
        self.n_pruned = 0
        self.loop_rejections: Counter[str] = Counter()
        self.track_rejections: Counter[str] = Counter()
        self._since_loop = 0.0  # metres driven since the last accepted loop closure
        # pose uncertainty propagated along the graph since the last closure (frame of that node)
        self._chain_pose = np.zeros(3)
        self._chain_cov = np.zeros((3, 3))
        self._pending: list[_Closure] = []  # closures that wait for another of the same loop
        self.n_loops_alone = 0
        self.n_loops_grouped = 0
        self.n_loops_expired = 0
        self.n_wide_windows = 0
        self.n_loops_removed = 0
        self.n_loop_checks = 0
        self._unchecked = False  # a closure that moved the graph far was added since the last check
        self._last_check = 0
        self._track_ok = True  # the last scan was tracked (else its prediction's error carries on)
        self._track_cov = np.zeros((3, 3))  # the last tracking ICP's covariance (world frame)
        self._pred_cov = np.zeros((3, 3))
        self._track_dt = 0.0  # seconds since the last tracked scan (as of the scan being tracked)
        self._monitor = OdometryMonitor(g) if g.odometry_check else None

    # -- pieces ---------------------------------------------------------------------------
    def _scan_points(self, frame: Frame) -> FloatArray:
        """Robot-frame hit points ``(M, 2)``; the beams are kept for rendering the map."""
        scan = frame.scan
        prepared = prepare_scan(scan, self.cfg.laser)
        pts_all, hit_mask = prepared.all_points()
        self._scans.beams.append((pts_all, hit_mask, scan.T_robot_laser))
        return geometry.transform_points(scan.T_robot_laser, prepared.hits)

    def _track(self, src: FloatArray, predicted: FloatArray, pred_cov: FloatArray) -> FloatArray:
        """World pose of the scan ``src`` (robot frame): ICP on the target, else ``predicted``.

        ``pred_cov`` ``(3, 3)`` (world frame) is the prediction's covariance: with
        ``graph.track_point_std > 0`` the ICP minimises the point-to-line residuals plus the
        prediction as a Gaussian prior (each point weighed as if its residual std were
        ``track_point_std``), so the directions the scan does not constrain keep the odometry.
        """
        t = self._target
        g = self.gc
        self._track_ok = False
        if t is None or t.points.shape[0] < MIN_MATCH_POINTS or src.shape[0] < MIN_MATCH_POINTS:
            self.n_track_fail += 1
            return predicted
        prior = None
        if g.track_point_std > 0.0:
            lo = np.diag(
                [g.track_prior_min_std_xy, g.track_prior_min_std_xy, np.deg2rad(g.track_prior_min_std_deg)]
            )
            prior = (predicted, g.track_point_std**2 * np.linalg.inv(pred_cov + lo**2))
        previous = geometry.compose(self._active_world, self._rel)
        center = np.array([predicted[0], predicted[1], previous[2]])
        p = _TrackProblem(self, src, t, predicted, pred_cov, prior, center, self._turn_limit())
        res, v = self._track_fit(p)
        if not v.ok:
            self.n_track_fail += 1
            self.track_rejections[v.reason] += 1
            return predicted
        self._track_ok = True
        self._track_cov = res.covariance
        self._last_corr = geometry.between(predicted, res.pose)
        return res.pose

    def _turn_limit(self) -> float:
        """The most (rad) the robot can have turned since the last tracked scan, at
        ``graph.max_turn_rate_deg``; pi when unbounded (rate 0, or stamps that did not advance)."""
        rate = np.deg2rad(self.gc.max_turn_rate_deg)
        dt = self._track_dt
        if rate <= 0.0 or not np.isfinite(dt) or dt <= 0.0:
            return float(np.pi)
        return float(min(np.pi, rate * dt))

    def _track_fit(self, p: _TrackProblem) -> tuple[IcpResult, Verdict]:
        """ICP from the prediction; failing that, a wide pass, then a correlative search over the
        prediction's uncertainty and (``graph.track_turn_search``) over every heading."""
        g = self.gc
        res = p.run(p.predicted, g.track_distance)
        v = p.check(res)
        if v.ok and g.track_second_start:
            res = self._second_start(p.src, res, p.predicted, p.run, p.check)
        if not v.ok:  # the odometry may be far off: a wide pass first, then the tight one
            res = p.run(p.run(p.predicted, g.loop_distance).pose, g.track_distance)
            v = p.check(res)
        if not v.ok and g.track_search_xy > 0.0:
            # still no fit: the scan may be a metre and several degrees from the last (keyframe
            # logs), out of ICP's basin
            sd_yaw = 3.0 * float(np.sqrt(max(p.pred_cov[2, 2], 0.0)))
            syaw = min(max(np.deg2rad(g.track_search_deg), sd_yaw), np.deg2rad(g.max_correction_deg))
            res, _ = p.search(syaw)
            v = p.check(res)
            if not v.ok and g.track_turn_search and p.turn_center is not None and p.turn_reach(syaw):
                # The odometry may have missed a turn altogether (a wheel off the floor, a stale
                # odometry message) or made one up (a glitch): every heading the robot can have
                # reached from the previous scan's since the last tracked scan (10 ms after it
                # the robot cannot be 50 degrees round, however well a symmetric room fits the
                # scan there), accepted only when the fit is good and no other heading explains
                # the scan nearly as well.
                res, ambiguity = p.search(p.turn_limit, p.turn_center)
                v = p.check(res, min(180.0, float(np.rad2deg(p.turn_limit)) + 2.0), p.turn_center)
                if v.ok and (
                    ambiguity > g.track_turn_ambiguity or res.inlier_ratio < g.track_turn_min_inliers
                ):
                    v = Verdict(False, "ambiguous")
                if v.ok:
                    self.n_track_turns += 1
        return res, v

    def _track_counts(self) -> tuple[int, int, int, int, int, Counter[str]]:
        """The tracking's counters (:meth:`_track` adds to them), to undo a tracking not kept."""
        return (
            self.n_track_fail,
            self.n_track_search,
            self.n_track_turns,
            self.n_track_rechecks,
            self.n_track_second,
            self.track_rejections.copy(),
        )

    def _set_track_counts(self, c: tuple[int, int, int, int, int, Counter[str]]) -> None:
        (
            self.n_track_fail,
            self.n_track_search,
            self.n_track_turns,
            self.n_track_rechecks,
            self.n_track_second,
            rejections,
        ) = c
        self.track_rejections = rejections.copy()

    def _second_start(
        self,
        src: FloatArray,
        res: IcpResult,
        predicted: FloatArray,
        run: Callable[[FloatArray, float], IcpResult],
        check: Callable[[IcpResult], Verdict],
    ) -> IcpResult:
        """A tracking result that corrects the prediction by more than ``graph.track_recheck_xy``
        / ``track_recheck_deg`` is checked against ICP from a second start, the prediction
        corrected as the last scan was (odometry errors persist for a few scans: slip in a turn,
        a lagging stamp); the start whose result fits more of the scan wins (the fraction of
        points within ``track_cell`` of the target)."""
        g = self.gc
        d = geometry.between(predicted, res.pose)
        if float(np.hypot(d[0], d[1])) <= g.track_recheck_xy and abs(float(d[2])) <= np.deg2rad(
            g.track_recheck_deg
        ):
            return res
        start = geometry.compose(predicted, self._last_corr)
        if float(np.linalg.norm(geometry.between(start, res.pose)[:2])) < 0.5 * g.track_recheck_xy:
            return res  # the same start, near enough
        alt = run(start, g.track_distance)
        if not check(alt).ok:
            return res
        self.n_track_rechecks += 1
        if self._fit(src, alt.pose) > self._fit(src, res.pose):
            self.n_track_second += 1
            return alt
        return res

    def _fit(self, src: FloatArray, pose: FloatArray) -> float:
        """Fraction of the scan's points ``src`` (robot frame) at ``pose`` within
        ``graph.track_cell`` of a target point."""
        t = self._target
        assert t is not None
        dist, _ = t.grid.query(geometry.transform_points(pose, src), self.gc.track_cell)
        return float(np.mean(np.isfinite(dist)))

    def _build_target(self, position: FloatArray) -> None:
        g = self.gc
        # Only recent maps: older ones near the robot may not be aligned with it before the
        # loop is closed, and a target with doubled walls pulls the scan half-way.
        newest = len(self.store) - 1
        first = self._session_first
        idx = np.array(
            [
                j
                for j in self.store.near(position, g.track_radius)
                if newest - j < g.track_gap or (j < first and newest - j >= 0)
            ],
            dtype=np.int64,
        )
        idx = idx[: g.track_maps]
        if idx.shape[0] == 0 and len(self.store):
            idx = np.array([len(self.store) - 1])
        pts, nrm = self.store.cloud(idx)
        if self._active is not None and len(self._active.cells) and len(self.store) == 0:
            cells, _ = self._active.cells.points()
            p = geometry.transform_points(self._active_world, cells)
            pts = np.vstack([pts, p])
            nrm = np.vstack([nrm, estimate_normals(p, 8, viewpoint=self._active_world[:2])])
        self._target = _Target(pts, nrm, PointGrid(pts, copy=False)) if pts.shape[0] else None

    def _edge_cov(self, res: IcpResult) -> FloatArray:
        cov = self.gc.edge_cov_scale * res.covariance + self._edge_floor
        return 0.5 * (cov + cov.T)

    def _register_local(
        self, lm: LocalMap, pose: FloatArray
    ) -> tuple[FloatArray, list[tuple[int, IcpResult]], FloatArray]:
        """Register a closed map against recent stored ones; returns the combined world pose, the
        accepted registrations ``(j, result)`` and the combined pose's covariance ``(3, 3)``
        (world frame; zeros when none was accepted)."""
        g = self.gc
        i = lm.index
        first = self._session_first
        near = [
            int(j)
            for j in self.store.near(pose, g.register_radius)
            if i - int(j) < g.loop_gap or int(j) < first
        ]
        if i - 1 not in near and i - 1 >= first:
            near.insert(0, i - 1)
        accepted: list[tuple[int, IcpResult]] = []
        for j in near[: g.max_neighbours]:
            init = geometry.between(self.store.poses[j], pose)
            res = register_maps(
                lm, self.store.maps[j], init, g.track_distance, g.icp_iterations, g.max_points
            )
            v = verify(
                res,
                init,
                g.min_inlier_ratio,
                g.max_residual,
                g.local_max_correction,
                np.deg2rad(g.local_max_correction_deg),
                require_converged=False,
            )
            if v.ok:
                accepted.append((j, res))
            else:
                self.n_local_rejected += 1
        if not accepted:
            return pose, accepted, np.zeros((3, 3))
        # Information-weighted mean of the implied world poses, in the tangent space at `pose`.
        info_sum = np.zeros((3, 3))
        vec = np.zeros(3)
        for j, res in accepted:
            pj = self.store.poses[j]
            w = geometry.compose(pj, res.pose)
            info = np.linalg.inv(_rotate_cov(self._edge_cov(res), float(pj[2])))
            d = w - pose
            d[2] = geometry.wrap_angle(d[2])
            info_sum += info
            vec += info @ d
        delta = np.linalg.solve(info_sum, vec)
        out = pose + delta
        out[2] = geometry.wrap_angle(out[2])
        cov = np.linalg.inv(info_sum)
        return out, accepted, 0.5 * (cov + cov.T)

    def _close_loops(self, lm: LocalMap, pose: FloatArray) -> int:
        g = self.gc
        i = lm.index
        added = 0
        source = self.store.run_around(i, g.loop_window, 0)
        # The search window grows with the distance driven since the last closure (the drift
        # the tracking may have accumulated), up to graph.loop_search_max.
        search_xy = g.loop_search_xy + g.loop_drift * self._since_loop
        search_deg = g.loop_search_deg + g.loop_drift_deg * self._since_loop
        if g.loop_window_sigma > 0.0:
            # ... or with the uncertainty propagated along the graph since then, when wider (the
            # xy block's largest eigenvalue does not depend on the frame it is expressed in)
            c = self._chain_cov
            sd_xy = g.loop_window_sigma * float(np.sqrt(max(np.linalg.eigvalsh(c[:2, :2])[-1], 0.0)))
            sd_deg = g.loop_window_sigma * float(np.rad2deg(np.sqrt(max(c[2, 2], 0.0))))
            if sd_xy > search_xy or sd_deg > search_deg:
                self.n_wide_windows += 1
            search_xy, search_deg = max(search_xy, sd_xy), max(search_deg, sd_deg)
        search_xy = min(search_xy, g.loop_search_max)
        search_deg = min(search_deg, 45.0)
        radius = g.loop_radius + search_xy - g.loop_search_xy
        resolution = max(0.1, search_xy / 15.0)
        for j in loop_candidates(self.store, pose[:2], i, radius, g.loop_gap, g.loop_candidates):
            j = int(j)
            self.n_loop_tried += 1
            init = geometry.between(self.store.poses[j], pose)
            target = self.store.run_around(j, g.loop_window, g.loop_window)
            match = correlative_search(
                source.points, target.points, init, search_xy, np.deg2rad(search_deg), resolution
            )
            if match.score < g.loop_min_score:
                self.loop_rejections["score"] += 1
                continue
            if match.ambiguity > g.loop_max_ambiguity:
                self.loop_rejections["ambiguous"] += 1
                continue
            start = match.pose
            coarse = register_maps(source, target, start, g.loop_distance, g.icp_iterations, g.max_points)
            res = register_maps(
                source, target, coarse.pose, g.track_distance, g.icp_iterations, 2 * g.max_points
            )
            v = verify(
                res,
                init,
                g.loop_min_inlier_ratio,
                g.max_residual,
                search_xy + g.loop_distance,
                np.deg2rad(search_deg + 2.0),
            )
            if not v.ok:
                self.loop_rejections[v.reason] += 1
                continue
            if g.loop_cross_check and not self._cross_check(source, j, res):
                self.loop_rejections["cross_check"] += 1
                continue
            e = geometry.between(init, res.pose)
            moved = (float(np.hypot(e[0], e[1])), abs(float(e[2])))
            closure = _Closure(j, i, res.pose, self._edge_cov(res), moved)
            added += self._accept(closure)
        self.n_loops += added
        if added:
            self._since_loop = 0.0
            self._chain_pose = np.zeros(3)
            self._chain_cov = np.zeros((3, 3))
        return added

    def _cross_check(self, source: LocalMap, j: int, res: IcpResult) -> bool:
        """Verify a closure ``res`` (``T_j_source``) against two independent sets of local maps:
        the run before map ``j`` and the run after it (``graph.loop_window`` maps each, each joined
        in ``j``'s frame), registered on their own from ``res``'s pose. Every half that overlaps
        the source (at least half ``graph.loop_min_inlier_ratio`` paired) must converge within
        ``graph.loop_cross_xy`` m / ``loop_cross_deg`` deg of it, and one half at least must
        overlap: an alignment that fits the joined cloud by pairing its walls with different
        halves' walls does not pass."""
        g = self.gc
        w = g.loop_window
        n = len(self.store)
        halves = [np.arange(max(j - w, 0), j + 1), np.arange(j, min(j + w + 1, n))]
        overlap = 0
        for idx in halves:
            if idx.shape[0] < 2:
                continue
            target = self.store.submap(j, idx)
            if len(target) < MIN_MATCH_POINTS:
                continue
            r = register_maps(source, target, res.pose, g.track_distance, g.icp_iterations, 2 * g.max_points)
            if not np.isfinite(r.residual) or r.inlier_ratio < 0.5 * g.loop_min_inlier_ratio:
                continue
            overlap += 1
            d = geometry.between(res.pose, r.pose)
            if float(np.hypot(d[0], d[1])) > g.loop_cross_xy or abs(float(d[2])) > np.deg2rad(
                g.loop_cross_deg
            ):
                return False
        return overlap > 0

    def _consistent(self, a: _Closure, b: _Closure) -> bool:
        """Whether closures ``a`` and ``b`` are of the same loop (both ends within
        ``graph.loop_group_gap`` maps) and agree: the cycle ``a.z^-1 T_ja_jb b.z T_ib_ia``, with the
        graph's estimates between the old maps and between the new ones, is near the identity."""
        g = self.gc
        if a.i == b.i or abs(a.i - b.i) > g.loop_group_gap or abs(a.j - b.j) > g.loop_group_gap:
            return False
        p = self.store.poses
        cycle = geometry.compose(
            geometry.compose(geometry.between(a.z, geometry.between(p[a.j], p[b.j])), b.z),
            geometry.between(p[b.i], p[a.i]),
        )
        return bool(
            np.hypot(cycle[0], cycle[1]) <= g.loop_group_xy
            and abs(float(geometry.wrap_angle(cycle[2]))) <= np.deg2rad(g.loop_group_deg)
        )

    def _accept(self, c: _Closure) -> int:
        """Add closure ``c`` as a robust loop edge if it is close to the graph's estimate, or once
        another closure of the same loop agrees with it (then both); else it waits
        ``graph.loop_group_gap`` maps. Returns how many edges were added."""
        g = self.gc
        keep = [p for p in self._pending if p.i >= c.i - g.loop_group_gap]
        self.n_loops_expired += len(self._pending) - len(keep)
        self._pending = keep
        small = c.correction[0] <= g.loop_accept_xy and c.correction[1] <= np.deg2rad(g.loop_accept_deg)
        group = [c]
        if g.loop_group and not small:
            partners = [p for p in self._pending if self._consistent(p, c)]
            if not partners:
                self._pending.append(c)
                return 0
            self._pending = [p for p in self._pending if p not in partners]
            group += partners
            self.n_loops_grouped += len(group)
        else:
            self.n_loops_alone += 1
        if not small:
            self._unchecked = True
        for m in group:
            self.graph.add_edge(m.j, m.i, m.z, m.cov, kind="loop", robust=True)
        return len(group)

    def _prune_loops(self, poses: FloatArray, newest: int) -> int:
        """Take out loop edges that the relaxed graph ``poses`` ``(K, 3)`` still contradicts by
        more than ``graph.loop_prune_xy`` m or ``loop_prune_deg`` deg ``loop_prune_age`` maps
        after they were added: by then their neighbours' edges have had their say, and a closure
        that stays that far off is a wrong one the robust kernel only bounded. Returns how many."""
        g = self.gc
        edges = self.graph.edges
        cand = [
            k
            for k, e in enumerate(edges)
            if e.kind == "loop" and e.j <= newest - g.loop_prune_age and k not in self.graph.removed
        ]
        if not cand:
            return 0
        z = np.array([edges[k].measurement for k in cand])
        ii = np.array([edges[k].i for k in cand])
        jj = np.array([edges[k].j for k in cand])
        err = geometry.between(z, geometry.between(poses[ii], poses[jj]))
        bad = (np.hypot(err[:, 0], err[:, 1]) > g.loop_prune_xy) | (
            np.abs(err[:, 2]) > np.deg2rad(g.loop_prune_deg)
        )
        out = [cand[int(b)] for b in np.flatnonzero(bad)]
        if out:
            self.graph.remove_edges(out)
            self.n_pruned += len(out)
        return len(out)

    def _check_loops(self, poses: FloatArray) -> FloatArray:
        """Graduated non-convexity over the loop edges of the graph so far (``graph.loop_gnc``'s
        quantile, from the relaxed ``poses`` ``(K, 3)``): closures the rest of the graph now
        contradicts are taken out of iSAM2. Returns the relaxed poses."""
        self._unchecked = False
        self.n_loop_checks += 1
        _, kept = self.graph.solve_gnc(None, poses, self.gc.loop_gnc)
        loops = [
            k for k, e in enumerate(self.graph.edges) if e.kind == "loop" and k not in self.graph.removed
        ]
        bad = [loops[int(t)] for t in np.flatnonzero(~kept)]
        if not bad:
            return poses
        self.graph.remove_edges(bad)
        self.n_loops_removed += len(bad)
        return self.graph.update()

    def _final_loop_edges(self, poses: FloatArray) -> list[Edge]:
        """One more pass of loop closures over the relaxed graph ``poses`` ``(K, 3)``: every
        ``loop_every``-th map against older maps near it that no edge joins yet, by ICP alone
        (the graph is consistent now, so the tight local correction limits apply). Returns the
        edges; nothing in the estimator changes (the store's poses are restored)."""
        g = self.gc
        n = len(self.store)
        joined = {(e.i, e.j) for e in self.graph.edges}
        saved = self.store.poses.copy()
        self.store.set_poses(poses)
        edges: list[Edge] = []
        try:
            for i in range(g.loop_gap, n, g.loop_every):
                pose = poses[i]
                near = loop_candidates(self.store, pose[:2], i, g.loop_radius, g.loop_gap, 2)
                cands = [int(j) for j in near if (int(j), i) not in joined]
                if not cands:
                    continue
                source = self.store.run_around(i, g.loop_window, 0)
                for j in cands:
                    target = self.store.run_around(j, g.loop_window, g.loop_window)
                    init = geometry.between(poses[j], pose)
                    res = register_maps(
                        source, target, init, g.track_distance, g.icp_iterations, 2 * g.max_points
                    )
                    v = verify(
                        res,
                        init,
                        g.loop_min_inlier_ratio,
                        g.max_residual,
                        g.local_max_correction,
                        np.deg2rad(g.local_max_correction_deg),
                    )
                    if v.ok:
                        edges.append(Edge(j, i, res.pose, self._edge_cov(res), "loop", True))
        finally:
            self.store.set_poses(saved)
        return edges

    def _close_active(self) -> None:
        """Close the active map: build its cloud, register it, add it to the graph, relax."""
        a = self._active
        assert a is not None
        g = self.gc
        lm = LocalMap.from_cells(a.index, a.scan_index, a.cells, g.map_radius, g.min_hits)
        self._since_loop += float(np.hypot(a.from_prev[0], a.from_prev[1])) if a.index else 0.0
        pose = self._active_world.copy()
        reg_cov = np.zeros((3, 3))
        if a.index == 0 or len(lm) < MIN_MATCH_POINTS:
            accepted: list[tuple[int, IcpResult]] = []
        else:
            with timed(self._phases(), "local_registration"):
                pose, accepted, reg_cov = self._register_local(lm, pose)
        k = self.graph.add_node(pose)
        assert k == a.index
        self.store.add(lm, pose)
        # Odometry joins a map to its predecessor only where registration failed (or always, with
        # graph.odometry_edges): wheel odometry's error is systematic (Intel: about 0.7 deg of
        # yaw per map), and even a weak edge that is biased bends every corridor a little.
        if a.session_start:
            if not accepted:
                self._join_session(k, pose)
        elif k > 0 and not accepted and a.track_cov is not None and g.track_edges and not g.odometry_edges:
            # No registration of the whole map, but its first scan was tracked against the
            # recent maps: that offset is a measurement (keyframe logs, a metre between scans,
            # where a one-scan map rarely registers within the tight local limits).
            self.graph.add_edge(k - 1, k, a.from_prev, a.track_cov, kind="track", robust=g.robust_all)
            self.n_track_edges += 1
        elif k > 0 and (g.odometry_edges or not accepted):
            self.graph.add_edge(
                k - 1, k, a.odom_pose, a.odom_cov + 1e-12 * np.eye(3), kind="odometry", robust=g.robust_all
            )
        for j, res in accepted:
            self.graph.add_edge(j, k, res.pose, self._edge_cov(res), kind="local", robust=g.robust_all)
        self.n_local_edges += len(accepted)
        if g.prune_sessions and self._session_first and k >= self._session_first:
            self._retire_covered(lm, accepted)
        if k > 0 and not a.session_start:
            # the uncertainty since the last closure grows by this map's (error propagation along
            # the chain: Pomerleau 2009, appendix B): the registrations' combined covariance, else the
            # tracking edge's, else the odometry edge's, in the previous map's frame
            prev = self.store.poses[k - 1]
            if accepted:
                step_cov = _rotate_cov(reg_cov, -float(prev[2]))
            elif a.track_cov is not None and g.track_edges:
                step_cov = a.track_cov
            else:
                step_cov = a.odom_cov
            self._chain_pose, self._chain_cov = compound(
                self._chain_pose, self._chain_cov, geometry.between(prev, pose), step_cov
            )
        try_loops = k > 0 and k % g.loop_every == 0 and len(lm) >= MIN_MATCH_POINTS and g.loop_candidates > 0
        with timed(self._phases(), "loop_closure"):
            loops = self._close_loops(lm, pose) if try_loops else 0
        # Between loop-closure attempts only the recent maps' poses are read (tracking and
        # local registration look no further back); every pose is read afresh after a closure
        # and before the next attempt.
        full = loops > 0 or (k + 1) % g.loop_every == 0
        window = max(g.track_gap, g.loop_gap) + 1
        with timed(self._phases(), "optimisation"):
            poses = self.graph.update(iterations=2 if loops else 1, recent=None if full else window)
            if full and g.loop_prune_xy > 0.0 and self._prune_loops(poses, k):
                poses = self.graph.update()
            check = g.loop_check_every > 0 and self._unchecked and k - self._last_check >= g.loop_check_every
            if full and check:
                poses = self._check_loops(poses)
                self._last_check = k
        self.store.set_poses(poses)

    def _retire_covered(self, lm: LocalMap, accepted: list[tuple[int, IcpResult]]) -> None:
        """Retire the maps of earlier sessions that the new map ``lm`` registered on and covers
        (``graph.prune_overlap`` of their points within two cells of its points): their clouds
        and their scans' beams are freed; their nodes and edges keep the graph connected."""
        g = self.gc
        nodes: NDArray[np.int64] | None = None
        for j, res in accepted:
            if j >= self._session_first or j in self.store.retired:
                continue
            old = self.store.maps[j]
            if not len(old):
                continue
            pts = geometry.transform_points(geometry.inverse(res.pose), old.points)
            dist, _ = lm.grid.query(pts, 2.0 * g.cell_size)
            if float(np.mean(np.isfinite(dist))) < g.prune_overlap:
                continue
            self.store.retire(j)
            if nodes is None:
                nodes = np.asarray(self._scan_node, dtype=np.int64)
            for s in np.flatnonzero(nodes == j).tolist():
                T = self._scans.beams[s][2]
                self._scans.beams[s] = (np.zeros((0, 2)), np.zeros(0, dtype=bool), T)

    def _join_session(self, k: int, pose: FloatArray) -> None:
        """The first map ``k`` of a session that registered on no stored map: an edge from the
        nearest map of an earlier session, with the session start's uncertainty."""
        near = self._old_near(pose[:2], np.inf)
        j = near[0] if near else k - 1
        sx, sth = self._session_sigma
        cov = np.diag([sx**2, sx**2, sth**2])
        self.graph.add_edge(j, k, geometry.between(self.store.poses[j], pose), cov, kind="session")

    def _start_active(
        self, scan_index: int, from_prev: FloatArray, tracked: bool = False, session_start: bool = False
    ) -> None:
        n = len(self.store)
        track_cov = None
        if tracked and n and not session_start:
            # the ICP covariance (world frame) turned into the previous node's frame, floored
            turned = _rotate_cov(self._track_cov, -float(self.store.poses[-1][2]))
            cov = self.gc.edge_cov_scale * turned + self._edge_floor
            track_cov = 0.5 * (cov + cov.T)
        self._active = _ActiveMap(
            n,
            scan_index,
            CellHash(self.gc.cell_size),
            from_prev.copy(),
            self._odom.pose.copy(),
            self._odom.cov.copy(),
            track_cov,
            session_start,
        )
        self._odom.reset()
        self._active_world = geometry.compose(self.store.poses[-1], from_prev) if n else from_prev.copy()
        self._rel = np.zeros(3)

    # -- sessions -----------------------------------------------------------------------
    def end_session(self) -> None:
        """Close the open local map (its scans join the graph as a node) and forget the odometry,
        so that frames of another log can follow after :meth:`start_session`."""
        if self._active is None:
            return
        self._close_active()
        self._active = None
        self._prev_odom = None
        self._target = None

    def start_session(
        self, pose: ArrayLike, sigma: tuple[float, float] = (0.5, float(np.deg2rad(10.0)))
    ) -> None:
        """The next frame starts a new session at world pose ``pose`` (3,) (where the new log's
        first scan lies in this map, found by global localization), known to ``sigma`` (m, rad).
        Call after :meth:`end_session`."""
        if self._active is not None:
            raise EstimatorError("a session is open: end_session() first")
        if not len(self.store):
            raise EstimatorError("there is no map to continue")
        self._session_pose = np.asarray(pose, dtype=np.float64).reshape(3).copy()
        self._session_sigma = (float(sigma[0]), float(sigma[1]))
        self._session_first = len(self.store)
        self._track_ok = True
        self._pred_cov = np.zeros((3, 3))
        self._last_corr = np.zeros(3)
        self._monitor = OdometryMonitor(self.gc) if self.gc.odometry_check else None
        self._since_loop = 0.0
        self._chain_pose = np.zeros(3)
        self._chain_cov = np.diag([sigma[0] ** 2, sigma[0] ** 2, sigma[1] ** 2])

    def _old_near(self, position: ArrayLike, radius: float) -> list[int]:
        """Maps of earlier sessions within ``radius`` m of ``position`` (2,), nearest first."""
        first = self._session_first
        if not first:
            return []
        return [int(j) for j in self.store.near(position, radius, exclude_after=first - 1)]

    # -- the estimator face -------------------------------------------------------------
    def update(self, frame: Frame) -> Estimate:
        odom = np.asarray(frame.odom, dtype=np.float64)
        hits = self._scan_points(frame)
        src, _ = fuse_cells(hits, self.gc.track_cell)
        # the local maps keep map_radius around their origins: farther returns have no partners
        src = src[np.einsum("ij,ij->i", src, src) <= self.gc.map_radius**2]
        k_scan = len(self._scans.stamps)
        if self._prev_odom is None:
            if hits.shape[0] == 0:  # no map can start from this scan: wait for one with returns
                self._scans.beams.pop()
                self.n_skipped += 1
                return skipped_scan(frame)
            if self._session_pose is not None:
                start = geometry.between(self.store.poses[-1], self._session_pose)
                self._start_active(k_scan, start, session_start=True)
                self._session_pose = None
                self._build_target(self._active_world[:2])
            else:
                self._start_active(k_scan, odom)
        else:
            with timed(self._phases(), "tracking"):
                world = self._predict_and_track(frame, odom, src, k_scan)
            self._advance(k_scan, world)
        assert self._active is not None
        self._active.cells.add(geometry.transform_points(self._rel, hits))
        if len(self.store) == 0:
            self._build_target(self._active_world[:2])
        self._prev_odom = odom.copy()
        self._scans.stamps.append(frame.stamp)
        self._scan_node.append(self._active.index)
        self._scan_rel.append(self._rel.copy())
        if self.gc.relocalize:
            self._scan_match.append(src)
        pose = geometry.compose(self._active_world, self._rel)
        return Estimate(frame.stamp, pose, float("nan"), True)

    def _predict_and_track(self, frame: Frame, odom: FloatArray, src: FloatArray, k_scan: int) -> FloatArray:
        """World pose of scan ``k_scan``: the odometry's prediction tracked against the local
        maps; under a suspected odometry fault also the tracked velocity's, and the better kept
        (the odometry edge then carries the tracked increment, not the faulty one)."""
        assert self._prev_odom is not None
        step = geometry.between(self._prev_odom, odom)
        previous = geometry.compose(self._active_world, self._rel)
        m = self.cfg.motion
        floor = np.diag([m.min_std_xy**2, m.min_std_xy**2, m.min_std_theta**2])
        mon = self._monitor
        dt = frame.stamp - self._scans.stamps[-1]
        before = (self._odom.pose, self._odom.cov)  # (compound makes new arrays)
        self._odom.add(self._prev_odom, odom)
        odo_cov = self._odom.last_cov  # the step's covariance, previous robot frame
        try_cv = mon is not None and mon.screen(k_scan, frame.stamp, dt, step, odo_cov)
        predicted = geometry.compose(previous, step)
        _, step_cov = odometry_pose_covariance(
            previous, self._prev_odom, odom, m.alphas, (m.min_std_xy, m.min_std_theta)
        )
        # the prediction's uncertainty grows over scans the tracking had to skip
        carried = 0.0 if self._track_ok else self._pred_cov
        self._track_dt = dt if self._track_ok else self._track_dt + dt
        self._pred_cov = step_cov + floor + carried
        counts = self._track_counts() if try_cv else None
        last_corr = self._last_corr
        world = self._track(src, predicted, self._pred_cov)
        faulty = False
        if try_cv:
            assert counts is not None
            world, faulty = self._track_from_velocity(
                src,
                world,
                (predicted, previous),
                (floor, carried),
                (counts, last_corr),
                (k_scan, frame.stamp, dt),
            )
        if mon is not None:
            track_cov = self._track_cov if self._track_ok else None
            mon.observe(k_scan, frame.stamp, dt, step, odo_cov, previous, world, track_cov)
        if mon is not None and (faulty or mon.active):
            # the odometry edges must not carry the faulty increment: the tracked one, loosely
            self._odom.pose, self._odom.cov = before
            self._odom.add_increment(geometry.between(previous, world), mon.cv_step(dt)[1])
        return world

    def _track_from_velocity(
        self,
        src: FloatArray,
        world: FloatArray,
        poses: tuple[FloatArray, FloatArray],
        added: tuple[FloatArray, FloatArray | float],
        undo: tuple[tuple[int, int, int, int, int, Counter[str]], FloatArray],
        when: tuple[int, float, float],
    ) -> tuple[FloatArray, bool]:
        """An odometry fault is suspected (or a window is open): the scan is tracked from the
        tracked velocity's prediction (loosely) as well, and the better-supported result kept.
        ``world`` is the odometry-predicted tracking's result, ``poses`` that prediction and the
        previous pose, ``added`` the covariance floor and the one carried over skipped scans,
        ``undo`` the tracking counters and correction before it, ``when`` the scan index, stamp
        and step (s).
        Returns the kept pose and whether the velocity's won."""
        mon = self._monitor
        assert mon is not None
        predicted, previous = poses
        counts, last_corr = undo
        k_scan, stamp, dt = when
        kept = (world, self._track_ok, self._track_cov, self._last_corr, self._pred_cov)
        counts_odo = self._track_counts()
        self._set_track_counts(counts)
        self._last_corr = last_corr
        cv, cv_cov = mon.cv_step(dt)
        floor, carried = added
        self._pred_cov = _rotate_cov(cv_cov, float(previous[2])) + floor + carried
        world_cv = self._track(src, geometry.compose(previous, cv), self._pred_cov)
        cv_ok = self._track_ok
        fit_odo = self._fit(src, world) if kept[1] else 0.0
        fit_cv = self._fit(src, world_cv) if cv_ok else 0.0
        faulty = prefer_cv(self.gc, (world, kept[1], fit_odo), (world_cv, cv_ok, fit_cv), mon.suspected)
        confirmed = False
        if faulty:
            confirmed = nearer_cv(
                world_cv, (predicted, kept[4]), (geometry.compose(previous, cv), self._pred_cov)
            )
            world = world_cv
        else:
            world, self._track_ok, self._track_cov, self._last_corr, self._pred_cov = kept
            self._set_track_counts(counts_odo)
        mon.resolve(k_scan, stamp, faulty, cv_ok, confirmed)
        return world, faulty

    def _advance(self, k_scan: int, world: FloatArray) -> None:
        """Place scan ``k_scan`` at ``world`` relative to the active node; a new node starts when
        the robot has moved ``graph.node_distance`` or turned ``graph.node_angle_deg`` from it."""
        self._rel = geometry.between(self._active_world, world)
        g = self.gc
        if float(np.hypot(self._rel[0], self._rel[1])) > g.node_distance or abs(
            float(self._rel[2])
        ) > np.deg2rad(g.node_angle_deg):
            rel = self._rel.copy()
            self._close_active()
            self._start_active(k_scan, rel, self._track_ok)
            self._build_target(self._active_world[:2])

    def _node_poses(self, poses: FloatArray) -> FloatArray:
        """World poses of every node, the active one included ``(K + 1, 3)`` (``(K, 3)`` between
        sessions, when no map is open)."""
        if self._active is None:
            return poses
        active = geometry.compose(poses[-1], self._active.from_prev) if poses.shape[0] else self._active_world
        return np.vstack([poses, active[None, :]])

    def _polish(self, nodes: FloatArray, poses: FloatArray) -> tuple[FloatArray, int]:
        """Every scan registered once more, by ICP against the relaxed local maps around its own
        (``graph.track_radius``, at most ``track_maps``, its own map left out), from its pose in
        the relaxed graph ``poses`` ``(S, 3)``; ``nodes`` ``(K + 1, 3)`` are the maps' relaxed
        poses. The tracking placed each scan against the maps *before* the loops were closed, so
        a scan it misplaced stays misplaced in the graph (only whole maps move); the polish
        pulls it onto the consistent map. A result is kept when it passes the tracking's checks
        within ``graph.polish_max_xy`` / ``polish_max_deg``. Returns the poses and how many
        scans moved."""
        g = self.gc
        n = len(self.store)
        saved = self.store.poses.copy()
        self.store.set_poses(nodes[:n])
        out = poses.copy()
        node_of = np.array(self._scan_node, dtype=np.int64)
        lo = np.diag(
            [g.track_prior_min_std_xy, g.track_prior_min_std_xy, np.deg2rad(g.track_prior_min_std_deg)]
        )
        prior_info = g.track_point_std**2 * np.linalg.inv(lo**2)
        moved = 0
        try:
            order = np.argsort(node_of, kind="stable")
            bounds = np.flatnonzero(np.diff(node_of[order])) + 1
            for scans in np.split(order, bounds):
                k = int(node_of[scans[0]])
                near = [int(j) for j in self.store.near(nodes[k][:2], g.polish_radius) if int(j) != k]
                near = near[: g.polish_maps]
                if not near:
                    continue
                pts, nrm = self.store.cloud(np.array(near))
                if pts.shape[0] < MIN_MATCH_POINTS:
                    continue
                tree = PointGrid(pts)
                for i in scans.tolist():
                    pts_all, mask, T_rl = self._scans.beams[i]
                    src, _ = fuse_cells(geometry.transform_points(T_rl, pts_all[mask]), g.track_cell)
                    src = src[np.einsum("ij,ij->i", src, src) <= g.map_radius**2]
                    if src.shape[0] < MIN_MATCH_POINTS:
                        continue
                    res = icp_point_to_line(
                        src,
                        pts,
                        nrm,
                        tree,
                        poses[i],
                        g.track_distance,
                        max_iterations=g.icp_iterations,
                        prior=(poses[i], prior_info) if g.track_point_std > 0.0 else None,
                        prior_ratio=g.track_prior_ratio,
                    )
                    v = verify(
                        res,
                        poses[i],
                        g.min_inlier_ratio,
                        g.track_max_residual,
                        g.polish_max_xy,
                        np.deg2rad(g.polish_max_deg),
                        require_converged=False,
                    )
                    if v.ok:
                        out[i] = res.pose
                        moved += 1
        finally:
            self.store.set_poses(saved)
        return out, moved

    def _render(self, poses: FloatArray) -> OccupancyGrid:
        return self._scans.render(self.cfg.grid, poses)

    def _relocalize(self, grid: OccupancyGrid, poses: FloatArray) -> FloatArray:
        return relocalize_poses(grid.score, grid.spec, self._scan_match, poses, self.cfg.relocalize)

    def result(self) -> SlamResult:
        """Every scan's pose from the optimised graph, and the map rendered at those poses."""
        if not self._scans.stamps:
            raise no_scans_error(self.n_skipped)
        return self._result(final=True)

    def snapshot(self) -> SlamResult:
        """The result so far for a checkpoint: the incremental estimate, without the final batch
        passes (which :meth:`result` runs on a copy, so neither call changes the run)."""
        if not self._scans.stamps:
            raise no_scans_error(self.n_skipped)
        return self._result(final=False)

    def _result(self, final: bool) -> SlamResult:
        node_poses = self.graph.estimate()
        final_loops = 0
        loops_rejected = 0
        if final and self.gc.final_batch and self.graph.n_nodes > 1:
            node_poses, final_loops, loops_rejected = self._final_solve()
        nodes = self._node_poses(node_poses)
        idx = np.array(self._scan_node, dtype=np.int64)
        rel = np.array(self._scan_rel, dtype=np.float64).reshape(-1, 3)
        poses = geometry.compose(nodes[idx], rel)
        n_polished = 0
        if final and self.gc.polish:
            with timed(self._phases(), "polish"):
                poses, n_polished = self._polish(nodes, poses)
        with timed(self._phases(), "map_rendering"):
            grid = self._render(poses)
        if self.gc.relocalize:
            with timed(self._phases(), "polish"):
                poses = self._relocalize(grid, poses)
        stats = self._stats(final_loops, loops_rejected, n_polished)
        return SlamResult(self._scans.trajectory(poses), grid, stats)

    def _final_solve(self) -> tuple[FloatArray, int, int]:
        """The final batch solve (with the final loop edges and the GNC pass): the node poses,
        the final loop edges added and the loop edges GNC rejected."""
        with timed(self._phases(), "optimisation"):
            final_loops = 0
            loops_rejected = 0
            node_poses = self.graph.solve()
            extra = self._final_loop_edges(node_poses) if self.gc.final_loops else []
            final_loops = len(extra)
            if extra:
                node_poses = self.graph.solve(extra)
            if self.gc.loop_gnc < 1.0:
                # loop closures that the relaxed graph cannot explain are dropped, and the graph
                # is solved again without them
                node_poses, kept = self.graph.solve_gnc(extra, node_poses, self.gc.loop_gnc)
                loops_rejected = int((~kept).sum())
        return node_poses, final_loops, loops_rejected

    def _phases(self) -> dict[str, float]:
        """Wall time (s) per phase so far: tracking, local_registration, loop_closure,
        optimisation, polish, map_rendering (a state saved before phases were timed has none)."""
        phases: dict[str, float] = self.__dict__.setdefault("phase_s", {})
        return phases

    def graph_view(self) -> dict[str, list[int] | list[list[int]]]:
        """The graph's shape for drawing: ``node_scans`` (the index of each node's first scan
        in the trajectory; a node's origin is that scan's pose) and ``loops`` (node pairs
        ``[i, j]`` of the loop-closure edges still in the graph)."""
        nodes = [int(m.scan_index) for m in self.store.maps]
        if self._active is not None:
            nodes.append(int(self._active.scan_index))
        removed = self.graph.removed
        loops = [
            [int(e.i), int(e.j)]
            for k, e in enumerate(self.graph.edges)
            if e.kind == "loop" and k not in removed
        ]
        return {"node_scans": nodes, "loops": loops}

    def _stats(self, final_loops: int, loops_rejected: int, n_polished: int) -> dict[str, Any]:
        """The run statistics of a result (counts of edges, closures, tracking outcomes)."""
        stats = {
            "scans": len(self._scans.stamps),
            "skipped_scans": self.n_skipped,
            "local_maps": len(self.store) + 1,
            "local_maps_kept": self.store.n_kept + (self._active is not None),
            "local_maps_retired": len(self.store.retired),
            "local_edges": self.n_local_edges,
            "local_rejected": self.n_local_rejected,
            "loop_candidates_tried": self.n_loop_tried,
            "loop_closures": self.n_loops,
            "final_loop_closures": final_loops,
            "loop_closures_pruned": self.n_pruned,
            "loop_closures_rejected_final": loops_rejected,
            "loop_closures_alone": self.n_loops_alone,
            "loop_closures_grouped": self.n_loops_grouped,
            "loop_closures_unconfirmed": len(self._pending) + self.n_loops_expired,
            "loop_windows_widened": self.n_wide_windows,
            "loop_closures_removed": self.n_loops_removed,
            "loop_checks": self.n_loop_checks,
            "loop_rejections": dict(self.loop_rejections),
            "tracking_edges": self.n_track_edges,
            "tracking_fallbacks": self.n_track_fail,
            "tracking_searches": self.n_track_search,
            "tracking_turns_found": self.n_track_turns,
            "tracking_rechecks": self.n_track_rechecks,
            "tracking_second_starts": self.n_track_second,
            "tracking_rejections": dict(self.track_rejections),
            "odometry_check": self._monitor is not None,
            "scans_polished": n_polished,
        }
        if self._monitor is not None:
            stats.update(self._monitor.stats())
        return stats
