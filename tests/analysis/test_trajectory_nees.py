"""Pose NEES of filter beliefs against a truth trajectory."""

from __future__ import annotations

import numpy as np

from slam2d.analysis.metrics import trajectory_nees
from slam2d.types import Trajectory


def test_consistent_beliefs_average_three_and_overconfident_ones_do_not() -> None:
    rng = np.random.default_rng(0)
    k = 4000
    stamps = np.arange(k, dtype=np.float64)
    truth = Trajectory(stamps, np.column_stack([rng.normal(size=(k, 2)), rng.uniform(-3, 3, k)]))
    cov = np.diag([0.04, 0.01, 0.002])
    err = rng.multivariate_normal(np.zeros(3), cov, size=k)
    means = truth.poses + err
    means[:, 2] = (means[:, 2] + np.pi) % (2 * np.pi) - np.pi  # wrapped: the metric unwraps the error
    covs = np.repeat(cov[None], k, axis=0)
    nz = trajectory_nees(truth, stamps, means, covs)
    assert abs(nz.mean() - 3.0) < 0.15
    over = trajectory_nees(truth, stamps, means, covs / 10.0)
    assert abs(over.mean() - 30.0) < 1.5
