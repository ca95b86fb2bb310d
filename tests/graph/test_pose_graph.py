"""Pose graph with GTSAM: relaxation fixes drift; robust kernels bound a wrong loop closure."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d import geometry
from slam2d.errors import EstimatorError
from slam2d.graph.pose_graph import PoseGraph


def _square_truth(n_side: int = 10) -> np.ndarray:
    poses = []
    for side in range(4):
        for k in range(n_side):
            th = side * np.pi / 2
            start = [(0, 0), (5, 0), (5, 5), (0, 5)][side]
            poses.append([start[0] + np.cos(th) * 0.5 * k, start[1] + np.sin(th) * 0.5 * k, th])
    return np.array(poses)


def _build(kernel: str, wrong_loop: bool, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    truth, dead, g = _graph(kernel, wrong_loop, seed)
    return truth, dead, g.optimize()


def _graph(kernel: str, wrong_loop: bool, seed: int = 0) -> tuple[np.ndarray, np.ndarray, PoseGraph]:
    rng = np.random.default_rng(seed)
    truth = _square_truth()
    g = PoseGraph(kernel=kernel, kernel_k=1.0)  # type: ignore[arg-type]
    cov = np.diag([0.02, 0.02, 0.01]) ** 2
    est = truth[0].copy()
    g.add_node(est)
    dead = [est.copy()]
    for k in range(1, truth.shape[0]):
        z = geometry.between(truth[k - 1], truth[k]) + rng.normal(0.0, [0.02, 0.02, 0.01])
        z = z + np.array([0.0, 0.0, 0.01])  # a yaw bias: dead reckoning drifts
        est = geometry.compose(est, z)
        dead.append(est.copy())
        g.add_node(est)
        g.add_edge(k - 1, k, z, cov)
    loop_cov = np.diag([0.01, 0.01, 0.005]) ** 2
    last = truth.shape[0] - 1
    g.add_edge(0, last, geometry.between(truth[0], truth[last]), loop_cov, kind="loop", robust=True)
    g.add_edge(0, 1, geometry.between(truth[0], truth[1]), loop_cov, kind="loop", robust=True)
    g.update(iterations=3)
    if wrong_loop:  # arrives later, as a false closure would, once the map is consistent
        g.add_edge(5, 25, np.array([0.0, 0.0, 0.0]), loop_cov, kind="loop", robust=True)
        g.update(iterations=3)
    return truth, np.array(dead), g


def test_relaxation_removes_drift() -> None:
    truth, dead, opt = _build("huber", wrong_loop=False)
    err_dead = np.hypot(*(dead[:, :2] - truth[:, :2]).T).max()
    err_opt = np.hypot(*(opt[:, :2] - truth[:, :2]).T).max()
    assert err_dead > 1.0
    assert err_opt < 0.15 * err_dead, (err_opt, err_dead)


def test_robust_kernel_bounds_a_wrong_loop_closure() -> None:
    truth, _, plain = _build("none", wrong_loop=True)
    _, _, robust = _build("huber", wrong_loop=True)
    err_plain = np.hypot(*(plain[:, :2] - truth[:, :2]).T).max()
    err_robust = np.hypot(*(robust[:, :2] - truth[:, :2]).T).max()
    assert err_plain > 1.0  # a 5 m closure that is wrong wrecks the least-squares map
    assert err_robust < 0.25 * err_plain, (err_robust, err_plain)


def test_redescending_kernel_ignores_a_late_true_closure() -> None:
    """Why Huber is the default: Cauchy gives a correct closure that arrives after metres of
    drift (hundreds of sigmas) almost no weight, so the drift stays."""
    truth, _, huber = _build("huber", wrong_loop=False)
    _, _, cauchy = _build("cauchy", wrong_loop=False)
    assert np.hypot(*(huber[:, :2] - truth[:, :2]).T).max() < 0.2
    assert np.hypot(*(cauchy[:, :2] - truth[:, :2]).T).max() > 1.0


def test_incremental_equals_batch() -> None:
    _, _, batch = _build("none", wrong_loop=False)
    truth = _square_truth()
    g = PoseGraph(kernel="none")
    g.add_node(truth[0])
    for k in range(1, 6):
        g.add_node(truth[k] + 0.05)
        g.add_edge(k - 1, k, geometry.between(truth[k - 1], truth[k]), np.eye(3) * 1e-4)
        g.update()
    np.testing.assert_allclose(g.poses, truth[:6], atol=5e-3)  # iSAM2: one step per node
    np.testing.assert_allclose(g.optimize(), truth[:6], atol=1e-6)
    assert batch.shape == truth.shape


def test_bad_edges_are_refused() -> None:
    g = PoseGraph()
    g.add_node(np.zeros(3))
    with pytest.raises(EstimatorError):
        g.add_edge(0, 1, np.zeros(3), np.eye(3))
    g.add_node(np.zeros(3))
    with pytest.raises(EstimatorError):
        g.add_edge(0, 1, np.zeros(3), -np.eye(3))


def test_removing_a_wrong_loop_edge_restores_the_map() -> None:
    """remove_edges takes a factor out of iSAM2 and out of the batch graph."""
    truth, _, g = _graph("none", wrong_loop=True)
    wrong = len(g.edges) - 1
    assert g.edges[wrong].i == 5 and g.edges[wrong].j == 25
    assert np.hypot(*(g.estimate()[:, :2] - truth[:, :2]).T).max() > 1.0
    g.remove_edges([wrong])
    for _ in range(3):
        inc = g.update()
    assert wrong in g.removed
    assert np.hypot(*(inc[:, :2] - truth[:, :2]).T).max() < 0.2
    assert np.hypot(*(g.optimize()[:, :2] - truth[:, :2]).T).max() < 0.2


def test_the_in_run_check_takes_a_wrong_closure_out() -> None:
    """GraphSlam's loop check (graph.loop_check_every): GNC over the loop edges so far, and the
    closures it rejects leave iSAM2 during the run, not only at the end."""
    from slam2d.config import build_config
    from slam2d.graph.slam import GraphSlam

    rng = np.random.default_rng(4)
    truth = _square_truth()
    g = PoseGraph(kernel="huber", kernel_k=1.0)
    sd = np.array([0.02, 0.02, 0.01])
    est_pose = truth[0].copy()
    g.add_node(est_pose)
    for k in range(1, truth.shape[0]):  # unbiased odometry, as its covariance says
        z = geometry.between(truth[k - 1], truth[k]) + rng.normal(0.0, sd)
        est_pose = geometry.compose(est_pose, z)
        g.add_node(est_pose)
        g.add_edge(k - 1, k, z, np.diag(sd**2))
    loop_cov = np.diag([0.01, 0.01, 0.005]) ** 2
    last = truth.shape[0] - 1
    g.add_edge(0, last, geometry.between(truth[0], truth[last]), loop_cov, kind="loop", robust=True)
    g.add_edge(5, 25, np.zeros(3), loop_cov, kind="loop", robust=True)  # wrong: 5 m apart
    g.update(iterations=3)
    est = GraphSlam(build_config(None, ["estimator=graph", "graph.loop_check_every=1"]))
    est.graph = g
    est._unchecked = True
    before = np.hypot(*(g.estimate()[:, :2] - truth[:, :2]).T).max()
    poses = est._check_loops(g.estimate())
    wrong = len(g.edges) - 1
    assert g.removed == {wrong} and est.n_loops_removed == 1 and not est._unchecked
    after = np.hypot(*(poses[:, :2] - truth[:, :2]).T).max()
    assert before > 0.5 and after < 0.1, (before, after)


def test_a_prior_holds_a_node_and_replays() -> None:
    g = PoseGraph()
    g.add_node([0.0, 0.0, 0.0])
    g.add_node([1.0, 0.0, 0.0])
    g.add_edge(0, 1, [1.0, 0.0, 0.0], np.diag([0.1, 0.1, 0.05]) ** 2)
    g.update()
    g.add_prior(1, [1.0, 0.0, 0.0], [1e-3, 1e-3, 1e-4])
    g.add_edge(0, 1, [1.5, 0.0, 0.0], np.diag([0.1, 0.1, 0.05]) ** 2)  # pulls against the prior
    held = g.update()
    assert abs(held[1, 0] - 1.0) < 0.01
    assert np.allclose(g.optimize()[1], held[1], atol=1e-3)  # the batch solve keeps the prior
    assert np.allclose(g.solve()[1], held[1], atol=1e-3)
    again = PoseGraph.from_state_dict(g.state_dict())
    assert np.array_equal(again.poses, g.poses) and len(again.priors) == 1
    with pytest.raises(EstimatorError):
        g.add_prior(5, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    with pytest.raises(EstimatorError):
        g.add_prior(0, [0.0, 0.0, 0.0], [0.0, 1.0, 1.0])


def test_freeze_graph_holds_every_saved_node() -> None:
    from types import SimpleNamespace

    from slam2d.localization.graph_session import freeze_graph

    _, _, g = _graph("cauchy", wrong_loop=False)
    g.optimize()
    before = g.poses.copy()
    assert freeze_graph(SimpleNamespace(graph=g), 0.01, 0.002) == g.n_nodes  # type: ignore[arg-type]
    # a new, contradicting edge (a new session bending the map) moves the frozen nodes little
    bent = geometry.between(before[0], before[-1]) + np.array([1.0, 0.0, 0.0])
    g.add_edge(0, g.n_nodes - 1, bent, np.eye(3) * 0.01)
    after = g.update(iterations=3)
    assert float(np.abs(after[:, :2] - before[:, :2]).max()) < 0.05
