"""Pose graph over SE(2) nodes, optimised with GTSAM (maximum-likelihood relaxation, Pomerleau 2009 §2.6).

Nodes are poses ``(x, y, theta)`` (m, m, rad) in the world frame; an edge ``(i, j, z, cov)`` says
``T_i_j = z`` with covariance ``cov`` ``(3, 3)`` in frame ``i`` (m², m·rad, rad²). Loop-closure
edges can carry a robust kernel (Huber, Cauchy, DCS, Geman-McClure), so that a wrong closure that
slipped through verification pulls with a bounded force. Optimisation is incremental
(:meth:`PoseGraph.update`, iSAM2 with the new nodes and edges) or batch
(:meth:`PoseGraph.optimize`, Levenberg-Marquardt on the whole graph).

A graph is saved (:meth:`PoseGraph.state_dict`) as the journal of the calls that built it and
rebuilt (:meth:`PoseGraph.from_state_dict`) by replaying them, so the rebuilt iSAM2 state, and
everything computed from it afterwards, is the same as the original's to the last bit.

GTSAM orders a ``Pose2`` tangent vector ``(x, y, theta)`` like this module, so covariances pass
through unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import gtsam
import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.errors import EstimatorError

FloatArray = NDArray[np.float64]

RobustKernel = Literal["none", "huber", "cauchy", "dcs", "geman_mcclure"]

__all__ = ["Edge", "PoseGraph", "RobustKernel"]


@dataclass(frozen=True)
class Edge:
    """A relative-pose measurement ``T_i_j`` (3,) with covariance ``(3, 3)`` in frame ``i``."""

    i: int
    j: int
    measurement: FloatArray
    covariance: FloatArray
    kind: str = "odometry"
    robust: bool = False


def _pose2(p: ArrayLike) -> gtsam.Pose2:
    a = np.asarray(p, dtype=np.float64)
    return gtsam.Pose2(float(a[0]), float(a[1]), float(a[2]))


class PoseGraph:
    """An SE(2) pose graph with a GTSAM back end.

    Args:
        kernel: robust kernel applied to edges added with ``robust=True``.
        kernel_k: the kernel's parameter, in units of the edge's standard deviations.
        prior_sigma: ``(3,)`` std of the prior that anchors node 0 (m, m, rad).
    """

    def __init__(
        self,
        kernel: RobustKernel = "cauchy",
        kernel_k: float = 1.0,
        prior_sigma: ArrayLike = (1e-3, 1e-3, 1e-4),
    ) -> None:
        self.kernel = kernel
        self.kernel_k = float(kernel_k)
        self.prior_sigma = np.asarray(prior_sigma, dtype=np.float64)
        self.edges: list[Edge] = []
        self.removed: set[int] = set()  # indices into edges of edges taken out again
        self._edge_factor: list[int] = []  # iSAM2 factor index of each edge (-1: not handed over)
        self._pending: list[int] = []  # edge index (-1: the prior) of each factor in _new_factors
        self._poses = np.zeros((0, 3))
        self._factorization = "CHOLESKY"
        self._isam = self._new_isam()
        self._new_factors = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()
        self.n_fallbacks = 0
        self.priors: list[tuple[int, FloatArray, FloatArray]] = []  # (node, pose, sigma) of add_prior
        # the calls that changed the graph, in order: (name, arguments); replayed by from_state_dict
        self._journal: list[tuple[str, tuple[object, ...]]] = []

    def state_dict(self) -> dict[str, Any]:
        """What rebuilds this graph exactly: the constructor's arguments and the journal of calls."""
        return {
            "kernel": self.kernel,
            "kernel_k": self.kernel_k,
            "prior_sigma": self.prior_sigma,
            "journal": list(self._journal),
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> PoseGraph:
        """The graph of :meth:`state_dict`, rebuilt by replaying its journal."""
        g = cls(kernel=state["kernel"], kernel_k=state["kernel_k"], prior_sigma=state["prior_sigma"])
        calls: dict[str, Callable[..., Any]] = {
            "node": g.add_node,
            "edge": g.add_edge,
            "remove": g.remove_edges,
            "update": g.update,
            "optimize": g.optimize,
            "prior": g.add_prior,
        }
        for name, args in state["journal"]:
            calls[name](*args)
        return g

    def _new_isam(self) -> gtsam.ISAM2:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(0.01)
        params.setFactorization(self._factorization)
        return gtsam.ISAM2(params)

    # -- building ------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return int(self._poses.shape[0])

    @property
    def poses(self) -> FloatArray:
        """``(K, 3)`` current node estimates (the initial guesses until an optimisation)."""
        return self._poses

    def add_node(self, pose: ArrayLike) -> int:
        """Append a node with initial estimate ``pose`` (3,); the first node gets the prior."""
        k = self.n_nodes
        p = np.asarray(pose, dtype=np.float64).reshape(1, 3)
        self._journal.append(("node", (p[0].copy(),)))
        self._poses = np.vstack([self._poses, p])
        self._new_values.insert(k, _pose2(p[0]))
        if k == 0:
            noise = gtsam.noiseModel.Diagonal.Sigmas(self.prior_sigma)
            self._new_factors.add(gtsam.PriorFactorPose2(0, _pose2(p[0]), noise))
            self._pending.append(-1)
        return k

    def add_prior(self, node: int, pose: ArrayLike, sigma: ArrayLike) -> None:
        """Hold ``node`` near world pose ``pose`` (3,) with std ``sigma`` (3,) (m, m, rad): a prior
        factor (freezing a saved map's nodes while a localization session is added to it)."""
        if not 0 <= node < self.n_nodes:
            raise EstimatorError(f"prior on node {node} of {self.n_nodes}")
        p = np.asarray(pose, dtype=np.float64).reshape(3).copy()
        sg = np.asarray(sigma, dtype=np.float64).reshape(3).copy()
        if not (sg > 0).all():
            raise EstimatorError(f"prior sigma {sg.tolist()} is not positive")
        self._journal.append(("prior", (int(node), p.copy(), sg.copy())))
        self.priors.append((int(node), p, sg))
        self._new_factors.add(self._prior_factor(int(node), p, sg))
        self._pending.append(-1)

    @staticmethod
    def _prior_factor(node: int, pose: FloatArray, sigma: FloatArray) -> gtsam.PriorFactorPose2:
        return gtsam.PriorFactorPose2(node, _pose2(pose), gtsam.noiseModel.Diagonal.Sigmas(sigma))

    def _noise(self, cov: FloatArray, robust: bool) -> gtsam.noiseModel.Base:
        try:
            base = gtsam.noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=np.float64))
        except (RuntimeError, ValueError) as exc:  # not positive definite
            raise EstimatorError(f"edge covariance is not positive definite: {exc}") from exc
        if not robust or self.kernel == "none":
            return base
        m = gtsam.noiseModel.mEstimator
        k = self.kernel_k
        est = {
            "huber": lambda: m.Huber.Create(k),
            "cauchy": lambda: m.Cauchy.Create(k),
            "dcs": lambda: m.DCS.Create(k),
            "geman_mcclure": lambda: m.GemanMcClure.Create(k),
        }[self.kernel]()
        return gtsam.noiseModel.Robust.Create(est, base)

    def add_edge(
        self,
        i: int,
        j: int,
        measurement: ArrayLike,
        covariance: ArrayLike,
        kind: str = "odometry",
        robust: bool = False,
    ) -> None:
        """Add the measurement ``T_i_j`` with ``covariance`` (frame ``i``)."""
        if not (0 <= i < self.n_nodes and 0 <= j < self.n_nodes) or i == j:
            raise EstimatorError(f"edge ({i}, {j}) does not join two different nodes of {self.n_nodes}")
        z = np.asarray(measurement, dtype=np.float64)
        cov = np.asarray(covariance, dtype=np.float64)
        self._journal.append(("edge", (i, j, z.copy(), cov.copy(), kind, robust)))
        self.edges.append(Edge(i, j, z.copy(), cov.copy(), kind, robust))
        self._edge_factor.append(-1)
        self._pending.append(len(self.edges) - 1)
        self._new_factors.add(gtsam.BetweenFactorPose2(i, j, _pose2(z), self._noise(cov, robust)))

    def remove_edges(self, indices: list[int]) -> None:
        """Take the edges ``self.edges[k]`` for ``k`` in ``indices`` out of the graph (the
        optimiser forgets them; :attr:`removed` remembers them). Call after an :meth:`update`."""
        self._journal.append(("remove", ([int(k) for k in indices],)))
        todo = [k for k in indices if k not in self.removed]
        factors = [self._edge_factor[k] for k in todo if self._edge_factor[k] >= 0]
        self.removed.update(todo)
        if factors:
            self._isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), factors)

    # -- optimising ----------------------------------------------------------------------
    def update(self, iterations: int = 1, recent: int | None = None) -> FloatArray:
        """Hand the new nodes and edges to iSAM2 and return the ``(K, 3)`` estimates.

        With ``recent``, only the estimates of the newest ``recent`` nodes are read back from
        iSAM2 (the others keep the values of the last full read): reading every node costs time
        in proportion to the graph's size at every call, and a caller that only looks at the
        newest nodes between full reads need not pay it.
        """
        self._journal.append(("update", (iterations, recent)))
        try:
            result = self._isam.update(self._new_factors, self._new_values)
            for e, f in zip(self._pending, result.getNewFactorsIndices(), strict=True):
                if e >= 0:
                    self._edge_factor[e] = int(f)
            self._pending = []
            for _ in range(max(iterations, 1) - 1):
                self._isam.update()
        except RuntimeError:
            # Cholesky met an (almost) indeterminate system: solve the whole graph in batch
            # and go on with the slower, more robust QR factorisation.
            self.n_fallbacks += 1
            self._factorization = "QR"
            return self._optimize()
        self._new_factors = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()
        n = self.n_nodes
        if recent is None or recent >= n:
            self._poses = self.estimate()
        else:
            for k in range(n - recent, n):
                p = self._isam.calculateEstimatePose2(k)
                self._poses[k] = (p.x(), p.y(), p.theta())
        return self._poses

    def estimate(self) -> FloatArray:
        """Every node's current iSAM2 estimate ``(K, 3)``, read afresh (nodes added since the
        last :meth:`update` keep their initial guesses); changes nothing."""
        out = self._poses.copy()
        if self._isam.size():
            est = np.asarray(gtsam.utilities.extractPose2(self._isam.calculateEstimate()), dtype=np.float64)
            out[: est.shape[0]] = est
        return out

    def factor_graph(self) -> gtsam.NonlinearFactorGraph:
        """All edges (and the prior) as one GTSAM factor graph."""
        g = gtsam.NonlinearFactorGraph()
        if self.n_nodes:
            g.add(
                gtsam.PriorFactorPose2(
                    0, _pose2(self._poses[0]), gtsam.noiseModel.Diagonal.Sigmas(self.prior_sigma)
                )
            )
        for k, e in enumerate(self.edges):
            if k not in self.removed:
                g.add(
                    gtsam.BetweenFactorPose2(
                        e.i, e.j, _pose2(e.measurement), self._noise(e.covariance, e.robust)
                    )
                )
        for node, pose, sigma in self.priors:  # after the edges: _optimize counts the edges first
            g.add(self._prior_factor(node, pose, sigma))
        return g

    def optimize(self, max_iterations: int = 100) -> FloatArray:
        """Batch Levenberg-Marquardt on the whole graph from the current estimates; returns them.

        The incremental state is rebuilt from the result, so :meth:`update` can go on after it.
        """
        self._journal.append(("optimize", (max_iterations,)))
        return self._optimize(max_iterations)

    def _optimize(self, max_iterations: int = 100) -> FloatArray:
        values = gtsam.Values()
        for k, p in enumerate(self._poses):
            values.insert(k, _pose2(p))
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(int(max_iterations))
        graph = self.factor_graph()
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        self._poses = np.asarray(gtsam.utilities.extractPose2(result), dtype=np.float64)
        self._isam = self._new_isam()
        self._isam.update(graph, result)
        # factor_graph's order: the prior, then the edges not removed
        f = 1 if self.n_nodes else 0
        for k in range(len(self.edges)):
            if k in self.removed:
                self._edge_factor[k] = -1
            else:
                self._edge_factor[k] = f
                f += 1
        self._pending = []
        self._new_factors = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()
        return self._poses

    def solve(self, extra: list[Edge] | None = None, max_iterations: int = 100) -> FloatArray:
        """Batch Levenberg-Marquardt on the whole graph (plus ``extra`` edges) from the current
        estimates, returning the ``(K, 3)`` poses without changing the graph or its state."""
        values = gtsam.Values()
        for k, p in enumerate(self._poses):
            values.insert(k, _pose2(p))
        graph = self.factor_graph()
        for e in extra or []:
            graph.add(
                gtsam.BetweenFactorPose2(e.i, e.j, _pose2(e.measurement), self._noise(e.covariance, e.robust))
            )
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(int(max_iterations))
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        return np.asarray(gtsam.utilities.extractPose2(result), dtype=np.float64)

    def solve_gnc(
        self,
        extra: list[Edge] | None = None,
        initial: ArrayLike | None = None,
        probability: float = 0.9999,
        max_iterations: int = 100,
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Graduated non-convexity (Yang et al. 2020, GTSAM's ``GncLMOptimizer`` with the
        truncated-least-squares loss) over the loop edges: every other edge (and the prior) is a
        known inlier; a loop edge whose whitened squared error stays above ``chi2_3(probability)``
        gets weight 0. Starts from ``initial`` ``(K, 3)`` (default: the current estimates).

        Returns the ``(K, 3)`` poses and, for the loop edges among ``edges`` (not removed) and
        ``extra`` in that order, which were kept ``(L,)``; changes nothing in the graph.
        """
        start = self._poses if initial is None else np.asarray(initial, dtype=np.float64)
        values = gtsam.Values()
        for k, p in enumerate(start):
            values.insert(k, _pose2(p))
        graph = gtsam.NonlinearFactorGraph()
        inliers: list[int] = []
        loops: list[int] = []
        if self.n_nodes:
            graph.add(
                gtsam.PriorFactorPose2(
                    0, _pose2(self._poses[0]), gtsam.noiseModel.Diagonal.Sigmas(self.prior_sigma)
                )
            )
            inliers.append(0)
        for node, pose, sigma in self.priors:
            inliers.append(int(graph.size()))
            graph.add(self._prior_factor(node, pose, sigma))
        kept = [e for k, e in enumerate(self.edges) if k not in self.removed] + list(extra or [])
        for e in kept:
            (loops if e.kind == "loop" else inliers).append(int(graph.size()))
            graph.add(
                gtsam.BetweenFactorPose2(e.i, e.j, _pose2(e.measurement), self._noise(e.covariance, False))
            )
        if not loops:
            return self.solve(extra, max_iterations), np.zeros(0, dtype=bool)
        lm = gtsam.LevenbergMarquardtParams()
        lm.setMaxIterations(int(max_iterations))
        params = gtsam.GncLMParams(lm)
        params.setLossType(gtsam.GncLossType.TLS)
        params.setKnownInliers(inliers)
        opt = gtsam.GncLMOptimizer(graph, values, params)
        opt.setInlierCostThresholdsAtProbability(float(probability))
        result = opt.optimize()
        weights = np.asarray(opt.getWeights(), dtype=np.float64)
        poses = np.asarray(gtsam.utilities.extractPose2(result), dtype=np.float64)
        return poses, weights[np.asarray(loops, dtype=np.int64)] > 0.5

    def chi2(self) -> float:
        """Total weighted squared error of the graph at the current estimates (2x GTSAM's error)."""
        values = gtsam.Values()
        for k, p in enumerate(self._poses):
            values.insert(k, _pose2(p))
        return 2.0 * float(self.factor_graph().error(values))
