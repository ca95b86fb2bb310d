"""Merging two graph-SLAM sessions of the same place into one graph (``slam2d merge``).

:func:`merge_graphs` takes two :class:`~slam2d.graph.slam.GraphSlam` estimators (two runs,
each in its own world frame: two sessions start in unrelated frames) and returns one whose
graph, local maps and scans hold both, in session A's frame:

1. **Close the open maps.** Each session's active local map (its last scans, not yet a graph
   node) is closed as the estimator closes a map (registered, added to the graph, relaxed).
2. **Place B in A.** All of B's local-map points (world frame) are matched against all of A's
   by :func:`~slam2d.matching.global_search.global_match`, with no initial guess: the
   transform ``T_A_B`` that puts the most of B's map on A's surfaces, over the whole of A and
   every heading.
3. **Verify.** Every ``stride``-th local map of B, moved by ``T_A_B``, is registered (point-to-line
   ICP of its run of ``graph.loop_window`` maps each side, wide then tight pair distance, as
   loop closure does) against the nearest of A's maps; a registration that passes
   :func:`~slam2d.graph.loop_closure.verify` implies its own ``T_A_B``. At least ``min_edges``
   of those must agree with their median (within ``agree_xy`` m and ``agree_deg`` deg), else
   :class:`MergeError`: the maps do not overlap enough to be merged safely (so is a global
   match whose ambiguity exceeds ``max_ambiguity``: verification alone cannot tell a shift
   along a corridor of evenly spaced pillars from the true placement). ``T_A_B`` becomes
   the agreeing registrations' mean.
4. **Join.** A's nodes, then B's moved by ``T_A_B`` (B's edges reindexed; edges B's graph had
   removed stay out), and the agreeing registrations as robust loop edges; one batch
   Levenberg-Marquardt pass relaxes the whole, then graduated non-convexity over the loop edges
   (``graph.loop_gnc``) takes out the closures the rest contradicts, as the estimator's
   result does. The local maps, the scans (A's first, then B's) and their nodes follow.
5. **Grow.** Two maps of one place are each distorted a little in their own way (a long
   corridor bends differently in each session), so one rigid ``T_A_B`` fits only part of B.
   Rounds of registrations over the relaxed merged graph (every ``stride``-th map of B on the
   nearest of A's, tight local limits) add robust loop edges where the relaxed graph now brings
   the maps close, each round followed by LM and GNC, until a round adds none (at most
   ``rounds``).

The merged estimator is a session of its own: its :meth:`~GraphSlam.result` gives one
trajectory and one map (the final batch pass, the loop-closure sweep, which now also joins the
two sessions wherever they overlap, and GNC), it can be saved with
:func:`slam2d.io.state.write_state`, and it continues from B's last pose (a new, empty active
map there).
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slam2d import geometry
from slam2d.errors import EstimatorError
from slam2d.graph.loop_closure import register_maps
from slam2d.graph.pose_graph import PoseGraph
from slam2d.graph.slam import GraphSlam
from slam2d.matching.global_search import GlobalMatch, global_match, thin_points
from slam2d.matching.verify import verify

FloatArray = NDArray[np.float64]

__all__ = ["MergeError", "MergeResult", "as_graph", "merge_graphs", "move_session"]


class MergeError(EstimatorError):
    """Two sessions cannot be merged (not graph states, or maps that do not overlap enough)."""


@dataclass
class MergeResult:
    """The merged estimator and how it was found.

    Attributes:
        slam: the merged :class:`GraphSlam` (A's frame; A's scans first, then B's).
        T_a_b: ``(3,)`` B's world frame in A's (m, m, rad), after verification.
        match: the global match that proposed it.
        cross_edges: the verified registrations added as loop edges: ``(A node, merged node of
            B's map, T_a_b implied (3,))``.
        stats: counts and timings.
    """

    slam: GraphSlam
    T_a_b: FloatArray
    match: GlobalMatch
    cross_edges: list[tuple[int, int, FloatArray]]
    stats: dict[str, Any]

    def report(self) -> dict[str, Any]:
        """The merge's fields for a run report (JSON types)."""
        m = self.match
        return {
            "T_a_b": [float(v) for v in self.T_a_b],
            "T_a_b_deg": float(np.rad2deg(self.T_a_b[2])),
            "global_match": {
                "pose": [float(v) for v in m.pose],
                "score": m.score,
                "ambiguity": m.ambiguity,
                "points": m.points,
                "heading_step_deg": float(np.rad2deg(m.heading_step)),
                "levels": m.levels,
                "nodes": m.nodes,
                "seconds": m.seconds,
            },
            "cross_edges": [[int(i), int(j)] for i, j, _ in self.cross_edges],
            **self.stats,
        }


def as_graph(estimator: Any, name: str, use: str = "merged") -> GraphSlam:
    """The :class:`GraphSlam` in a loaded estimator (unwrapping ``TsdfMapping``), else
    :class:`MergeError` naming ``name`` (``use``: what only a graph map can be: merged,
    continued)."""
    inner = getattr(estimator, "inner", estimator)
    if not isinstance(inner, GraphSlam):
        kind = type(inner).__name__
        raise MergeError(
            f"{name}: its state is a {kind}'s, not a graph estimator's: only graph maps can be {use}"
        )
    if not inner._scans.stamps:
        raise MergeError(f"{name}: its state holds no scans")
    return inner


def move_session(slam: GraphSlam, T: FloatArray) -> None:
    """Express the session ``slam`` in another world frame: every world pose ``p`` becomes
    ``T p`` (``T`` ``(3,)``: the old world frame in the new one). The graph is rebuilt from its
    current estimates moved and its edges (relative, so unchanged; removed ones left out); two
    sessions of a robot start in unrelated frames, and this makes one of a continuous log."""
    g = slam.graph
    moved = PoseGraph(kernel=g.kernel, kernel_k=g.kernel_k, prior_sigma=g.prior_sigma)
    for p in geometry.compose(T, g.poses):
        moved.add_node(p)
    for k, e in enumerate(g.edges):
        if k not in g.removed:
            moved.add_edge(e.i, e.j, e.measurement, e.covariance, e.kind, e.robust)
    moved.update()
    slam.graph = moved
    slam.store.set_poses(geometry.compose(T, slam.store.poses))
    slam._active_world = geometry.compose(T, slam._active_world)
    slam._build_target(slam._active_world[:2])


def _world_points(slam: GraphSlam, spacing: float) -> FloatArray:
    """All local maps' points in the world frame, one per ``spacing`` cell."""
    pts, _ = slam.store.cloud(np.arange(len(slam.store)))
    return thin_points(pts, spacing, pts.shape[0])


def _register(
    a: GraphSlam, b: GraphSlam, T_a_b: FloatArray, stride: int, limits: tuple[float, float]
) -> list[tuple[int, int, FloatArray, FloatArray]]:
    """Registrations of every ``stride``-th map of ``b`` (moved by ``T_a_b``) on the nearest
    map of ``a`` within ``graph.loop_radius`` that pass :func:`verify` within ``limits`` (m,
    rad) of ``T_a_b``: ``(A map, B map, T_Amap_Bmap, covariance)``."""
    g = a.gc
    out: list[tuple[int, int, FloatArray, FloatArray]] = []
    poses_b = geometry.compose(T_a_b, b.store.poses)
    for j in range(0, len(b.store), stride):
        near = a.store.near(poses_b[j][:2], g.loop_radius)
        if near.shape[0] == 0:
            continue
        i = int(near[0])
        source = b.store.run_around(j, g.loop_window, g.loop_window)
        target = a.store.run_around(i, g.loop_window, g.loop_window)
        init = geometry.between(a.store.poses[i], poses_b[j])
        coarse = register_maps(source, target, init, g.loop_distance, g.icp_iterations, 2 * g.max_points)
        res = register_maps(source, target, coarse.pose, g.track_distance, g.icp_iterations, 2 * g.max_points)
        v = verify(res, init, g.loop_min_inlier_ratio, g.max_residual, limits[0], limits[1])
        if v.ok:
            out.append((i, j, res.pose, a._edge_cov(res)))
    return out


def _implied(a: GraphSlam, b: GraphSlam, reg: tuple[int, int, FloatArray, FloatArray]) -> FloatArray:
    """``T_A_B`` that registration ``reg`` implies (A's map pose, the registration, B's map pose)."""
    i, j, z, _ = reg
    return geometry.compose(geometry.compose(a.store.poses[i], z), geometry.inverse(b.store.poses[j]))


def _agreeing(implied: FloatArray, agree_xy: float, agree_rad: float) -> tuple[NDArray[np.bool_], FloatArray]:
    """Which implied transforms ``(R, 3)`` agree with the one nearest all others (the medoid)
    and their mean."""
    if implied.shape[0] == 0:
        return np.zeros(0, dtype=bool), np.zeros(3)
    r = implied.shape[0]
    dd = geometry.between(np.repeat(implied, r, axis=0), np.tile(implied, (r, 1))).reshape(r, r, 3)
    close = (np.hypot(dd[..., 0], dd[..., 1]) <= agree_xy) & (np.abs(dd[..., 2]) <= agree_rad)
    centre = int(np.argmax(close.sum(axis=1)))
    keep = close[centre]
    sel = implied[keep]
    ref = implied[centre]
    rel = geometry.between(ref, sel)
    return keep, geometry.compose(ref, rel.mean(axis=0))


def _join(
    a: GraphSlam, b: GraphSlam, T_a_b: FloatArray, cross: list[tuple[int, int, FloatArray, FloatArray]]
) -> None:
    """Append ``b``'s graph, maps and scans to ``a`` (B moved by ``T_a_b``) with the ``cross``
    registrations as robust loop edges."""
    n_a = len(a.store)
    n_scans = len(a._scans.stamps)
    poses_b = geometry.compose(T_a_b, b.store.poses)
    for k, lm in enumerate(b.store.maps):
        a.graph.add_node(poses_b[k])
        moved = dataclasses.replace(lm, index=lm.index + n_a, scan_index=lm.scan_index + n_scans)
        a.store.add(moved, poses_b[k])
    for k, e in enumerate(b.graph.edges):
        if k not in b.graph.removed:
            a.graph.add_edge(e.i + n_a, e.j + n_a, e.measurement, e.covariance, e.kind, e.robust)
    for i, j, z, cov in cross:
        a.graph.add_edge(i, j + n_a, z, cov, kind="loop", robust=True)
    a._scan_node += [k + n_a for k in b._scan_node]
    a._scan_rel += [r.copy() for r in b._scan_rel]
    a._scans.stamps += b._scans.stamps
    a._scans.beams += b._scans.beams
    a._scan_match += b._scan_match
    for name, value in vars(b).items():  # the counters: both sessions' together
        if name.startswith("n_") and isinstance(value, int):
            setattr(a, name, getattr(a, name) + value)
        elif isinstance(value, Counter):
            setattr(a, name, getattr(a, name) + value)


def _grow(a: GraphSlam, n_a: int, stride: int, joined: set[tuple[int, int]]) -> int:
    """One round of cross registrations over the relaxed merged graph: every ``stride``-th map
    of B (merged index ``>= n_a``) on the nearest of A's maps within ``graph.loop_radius`` that
    no edge joins yet, verified within the tight local limits (the graph is consistent where
    the sessions are already joined, and bends towards A elsewhere); each is a robust loop
    edge. Returns how many were added."""
    g = a.gc
    added = 0
    poses = a.store.poses
    for j in range(n_a + g.loop_window, len(a.store), stride):
        near = [int(i) for i in a.store.near(poses[j][:2], g.loop_radius) if int(i) < n_a]
        if not near or (near[0], j) in joined:
            continue
        i = near[0]
        source = a.store.run_around(j, g.loop_window, g.loop_window)
        target = a.store.run_around(i, g.loop_window, g.loop_window)
        init = geometry.between(poses[i], poses[j])
        res = register_maps(source, target, init, g.track_distance, g.icp_iterations, 2 * g.max_points)
        lim = (g.local_max_correction, float(np.deg2rad(g.local_max_correction_deg)))
        if verify(res, init, g.loop_min_inlier_ratio, g.max_residual, *lim).ok:
            a.graph.add_edge(i, j, res.pose, a._edge_cov(res), kind="loop", robust=True)
            joined.add((i, j))
            added += 1
    return added


def _relax(a: GraphSlam) -> int:
    """Batch LM over the joined graph, then GNC over its loop edges (those it rejects are taken
    out); returns how many were taken out."""
    poses = a.graph.optimize()
    removed = 0
    if a.gc.loop_gnc < 1.0:
        _, kept = a.graph.solve_gnc(None, poses, a.gc.loop_gnc)
        loops = [k for k, e in enumerate(a.graph.edges) if e.kind == "loop" and k not in a.graph.removed]
        bad = [loops[int(t)] for t in np.flatnonzero(~kept)]
        if bad:
            a.graph.remove_edges(bad)
            poses = a.graph.optimize()
        removed = len(bad)
    a.store.set_poses(poses)
    return removed


def merge_graphs(
    a: GraphSlam,
    b: GraphSlam,
    names: tuple[str, str] = ("A", "B"),
    resolution: float = 0.05,
    min_edges: int = 4,
    stride: int = 2,
    agree_xy: float = 0.5,
    agree_deg: float = 3.0,
    max_correction: tuple[float, float] = (1.5, 6.0),
    rounds: int = 5,
    max_ambiguity: float = 0.95,
) -> MergeResult:
    """Merge session ``b`` into session ``a`` (see the module doc); both are changed (``a``
    becomes the merged estimator). ``resolution`` (m) is the global match's fine cell,
    ``max_correction`` (m, deg) how far a verified registration may move B's map from where the
    global match put it, ``rounds`` how many rounds of cross registrations over the relaxed
    merged graph follow (:func:`_grow`). Raises :class:`MergeError` naming ``names`` when the
    maps do not overlap enough: fewer than ``min_edges`` agreeing registrations, or a global
    match more ambiguous than ``max_ambiguity`` (a second place fits nearly as well)."""
    t0 = time.perf_counter()
    a.end_session()
    b.end_session()
    pts_a = _world_points(a, 0.5 * resolution)
    pts_b = _world_points(b, 0.5 * resolution)
    if pts_a.shape[0] < 3 or pts_b.shape[0] < 3:
        raise MergeError(f"{names[0]} and {names[1]}: a map without points cannot be merged")
    match = global_match(pts_b, pts_a, resolution=resolution)
    t_match = time.perf_counter() - t0
    if match.ambiguity > max_ambiguity:
        raise MergeError(
            f"{names[0]} and {names[1]}: B's map fits A's about as well in two places (global match "
            f"score {match.score:.2f}, ambiguity {match.ambiguity:.2f} > {max_ambiguity}): the maps "
            "do not overlap enough, or only along repeated structure, to be merged safely"
        )
    regs = _register(a, b, match.pose, stride, (max_correction[0], float(np.deg2rad(max_correction[1]))))
    implied = np.array([_implied(a, b, r) for r in regs]).reshape(-1, 3)
    keep, T_a_b = _agreeing(implied, agree_xy, float(np.deg2rad(agree_deg)))
    n_ok = int(keep.sum())
    if n_ok < min_edges:
        raise MergeError(
            f"{names[0]} and {names[1]}: the maps do not overlap enough to be merged "
            f"({n_ok} agreeing registrations of B's maps on A's, {min_edges} needed; best global "
            f"match score {match.score:.2f}, ambiguity {match.ambiguity:.2f})"
        )
    cross = [r for r, k in zip(regs, keep, strict=True) if k]
    n_a, n_b = len(a.store), len(b.store)
    scans = (len(a._scans.stamps), len(b._scans.stamps))
    t1 = time.perf_counter()
    _join(a, b, T_a_b, cross)
    removed = _relax(a)
    joined = {(e.i, e.j) for e in a.graph.edges}
    grown = []
    for _ in range(rounds):  # the joined graph bends B towards A: more of it registers
        grown.append(_grow(a, n_a, stride, joined))
        if grown[-1] == 0:
            break
        removed += _relax(a)
    stats = {
        "scans": {"a": scans[0], "b": scans[1]},
        "local_maps": {"a": n_a, "b": n_b},
        "registrations_tried": len(range(0, n_b, stride)),
        "registrations_verified": len(regs),
        "registrations_agreeing": n_ok,
        "cross_edges_grown": grown,
        "cross_edges_rejected_by_gnc": removed,
        "seconds": {"global_match": t_match, "verify": t1 - t0 - t_match, "join": time.perf_counter() - t1},
    }
    return MergeResult(
        a, T_a_b, match, [(i, j + n_a, implied[k]) for k, (i, j, _, _) in enumerate(regs) if keep[k]], stats
    )
