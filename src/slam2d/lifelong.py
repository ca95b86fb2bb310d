"""Life after the first map: a new session of a saved graph (``slam2d run LOG --continue DIR``).

The saved run's graph estimator (its ``state.npz``) is loaded, its open local map closed, and the
new log's frames are mapped into the same graph as a second session: new local maps, local
registrations on the old maps where the robot is near them, loop closures across the sessions,
one relaxation over all of it (:meth:`GraphSlam.start_session`).

Where the new log starts in the old map is given (``--initial-pose``) or found by global
localization: the new log's first metres are mapped on their own (a probe), and that cloud is
matched against the old map's local maps over the whole map and every heading
(:func:`slam2d.matching.global_search.global_match`, a multi-resolution correlative search as in
Olson 2009 and Hess et al. 2016) and polished by point-to-line ICP; an ambiguous or poorly
supported match maps more of the log and tries again.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.config import SlamConfig
from slam2d.errors import EstimatorError
from slam2d.graph.merge import as_graph
from slam2d.graph.slam import GraphSlam
from slam2d.io.state import SavedState
from slam2d.matching.icp import icp_point_to_line
from slam2d.matching.nearest import PointGrid
from slam2d.types import Frame, Trajectory

FloatArray = NDArray[np.float64]

PROBE_METRES = (6.0, 12.0, 24.0, 48.0)
"""Distances (m) the probe maps of the new log, in turn, until global localization is sure."""

MAX_AMBIGUITY = 0.9
"""Global localization is accepted when the best distinct other placement scores at most this
fraction of the best one."""

MIN_INLIERS = 0.5
"""... and when at least this fraction of the probe's points has a partner in the old map
within :data:`INLIER_DISTANCE`."""

INLIER_DISTANCE = 0.1
"""Distance (m) within which a probe point has a partner in the old map."""


@dataclass
class PlacedSession:
    """A saved graph with a new session opened for another log's frames.

    Attributes:
        estimator: the estimator to feed the new frames (the saved one, session opened).
        start: ``(3,)`` world pose of the new log's first frame in the old map (m, rad).
        how: ``"initial pose"`` or ``"global localization"``.
        details: the global localization's figures (probe scans, score, ambiguity, inliers).
        previous: the sessions of the saved run.
        overlaps: the new log's stamps do not all come after the saved map's (the same log
            mapped again, a clock reset): one trajectory cannot hold both sessions in time order.
        before: the number of scans of the earlier sessions.
    """

    estimator: Any
    start: FloatArray
    how: str
    details: dict[str, Any] = field(default_factory=dict)
    previous: list[dict[str, Any]] = field(default_factory=list)
    overlaps: bool = False
    before: int = 0

    def this_session(self, result: Any) -> Any:
        """``result`` with the trajectory of this session's scans only."""
        t = result.trajectory
        return replace(result, trajectory=Trajectory(t.stamps[self.before :], t.poses[self.before :]))

    def report(self) -> dict[str, Any]:
        """The session start for report.json."""
        return {"pose": [float(v) for v in self.start], "found_by": self.how, **self.details}

    def sessions(self, log: str | os.PathLike[str], n_frames: int) -> list[dict[str, Any]]:
        """Every session of the continued map, this one last."""
        return [*self.previous, {"log": Path(log).name, "scans": int(n_frames), "start": self.report()}]


def continue_session(
    saved: SavedState,
    folder: str | os.PathLike[str],
    frames: Sequence[Frame],
    cfg: SlamConfig,
    initial_pose: FloatArray | None,
) -> PlacedSession:
    """Open a new session of the saved graph of ``folder`` for ``frames``, at ``initial_pose``
    (world frame of the old map) or where global localization places them."""
    graph = as_graph(saved.estimator, str(Path(folder) / "state.npz"), "continued")
    stamps = graph._scans.stamps
    overlaps = bool(stamps and frames and not frames[0].stamp > stamps[-1])
    kept = len(stamps)
    previous = list(saved.meta.get("sessions") or [])
    if not previous:
        log = (saved.meta.get("log") or {}).get("name")
        previous = [{"log": log, "scans": int(saved.meta.get("frames_consumed", 0))}]
    graph.end_session()
    if initial_pose is not None:
        start, how = np.asarray(initial_pose, dtype=np.float64), "initial pose"
        details: dict[str, Any] = {}
    else:
        start, details = locate(graph, frames, cfg)
        how = "global localization"
    graph.start_session(start)
    return PlacedSession(saved.estimator, start, how, details, previous, overlaps, kept)


def map_cloud(graph: GraphSlam) -> tuple[FloatArray, FloatArray]:
    """Every stored local map's points and normals in the world frame ``(P, 2)`` (m)."""
    idx = np.arange(len(graph.store), dtype=np.int64)
    return graph.store.cloud(idx)


def _probe(frames: Sequence[Frame], cfg: SlamConfig, metres: float) -> tuple[FloatArray, FloatArray, int]:
    """The first ``metres`` of ``frames`` mapped on their own: the cloud ``(P, 2)`` and the
    first frame's pose ``(3,)``, both in the probe's frame, and the number of frames used."""
    probe = GraphSlam(cfg)
    travelled = 0.0
    prev: FloatArray | None = None
    n = 0
    for f in frames:
        est = probe.update(f)
        n += 1
        if prev is not None:
            travelled += float(np.hypot(*(est.pose[:2] - prev[:2])))
        prev = est.pose
        if travelled >= metres:
            break
    if not probe._scans.stamps:
        raise EstimatorError("the new log has no scan with returns to localize with")
    probe.end_session()
    first = geometry.compose(probe.store.poses[probe._scan_node[0]], probe._scan_rel[0])
    return map_cloud(probe)[0], first, n


def _inlier_ratio(cloud: FloatArray, target: PointGrid, pose: FloatArray) -> float:
    """The fraction of ``cloud`` ``(P, 2)`` placed at ``pose`` that lies within
    :data:`INLIER_DISTANCE` of a target point."""
    dist, _ = target.query(geometry.transform_points(pose, cloud), INLIER_DISTANCE)
    return float(np.mean(np.isfinite(dist))) if len(dist) else 0.0


def locate(graph: GraphSlam, frames: Sequence[Frame], cfg: SlamConfig) -> tuple[FloatArray, dict[str, Any]]:
    """Where the first of ``frames`` lies in ``graph``'s map ``(3,)``, by global localization
    of ever longer probes; :class:`EstimatorError` when no probe is placed unambiguously."""
    from slam2d.matching.global_search import global_match

    target, normals = map_cloud(graph)
    target_grid = PointGrid(target)
    tried: list[str] = []
    used = -1
    for metres in PROBE_METRES:
        cloud, first, n = _probe(frames, cfg, metres)
        if n == used:  # the log is shorter than this probe: no more to try
            break
        used = n
        match = global_match(cloud, target)
        # the global grid's answer, polished by point-to-line ICP on the old maps
        pose = icp_point_to_line(cloud, target, normals, target_grid, match.pose, 0.3, max_points=2000).pose
        inliers = _inlier_ratio(cloud, target_grid, pose)
        details = {
            "probe_scans": n,
            "probe_metres": metres,
            "score": float(match.score),
            "ambiguity": float(match.ambiguity),
            "inlier_ratio": inliers,
            "seconds": float(match.seconds),
        }
        if match.ambiguity <= MAX_AMBIGUITY and inliers >= MIN_INLIERS:
            return geometry.compose(pose, first), details
        tried.append(f"{metres:g} m: ambiguity {match.ambiguity:.2f}, inliers {inliers:.2f}")
    raise EstimatorError(
        "could not place the new log in the old map (" + "; ".join(tried) + "): does it overlap the "
        "old map? Pass --initial-pose x,y,yaw"
    )
