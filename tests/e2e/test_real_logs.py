"""Whole-log accuracy of PF SLAM against the reference relations (Kümmerle et al. 2009 metric).

These run the CLI exactly as a user would and read the report it writes.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.sensors.perturb import ROBUSTNESS_PERTURBATIONS as PERTURBATIONS


def _run(data_dir: Path, log: str, rel: str, out: Path, extra: list[str] | None = None) -> dict:
    res = CliRunner().invoke(
        app,
        ["run", str(data_dir / log), "--out", str(out), "--relations", str(data_dir / rel), *(extra or [])],
    )
    assert res.exit_code == 0, res.output
    report = json.loads((out / "report.json").read_text())
    assert report["complete"] is True
    return report


# Issue 12: a whole-log figure must not hinge on the seed or on the last bits of the ranges (another
# CPU's rounding): the five perturbations of benchmarks/robustness.py (seed 0; seeds 1 and 2 with a
# seeded 1 mm range jitter; the log started 7 scans late; seed 13 with a 1 nm jitter).


@pytest.mark.slow
@pytest.mark.parametrize("perturbation", list(PERTURBATIONS))
def test_pf_mit_csail_relations(data_dir: Path, tmp_path: Path, perturbation: str) -> None:
    """The PF defaults (the MAP polish with its x/y prior on the scan's weak directions only,
    docs/pf_slam.md); about 20-40 s a perturbation on a 2-core machine."""
    extra = ["--estimator", "pf"]
    for s in PERTURBATIONS[perturbation]:
        extra += ["--set", s]
    report = _run(data_dir, "mit-csail.clf", "mit-csail.relations", tmp_path, extra)
    m = report["metrics"]["relations"]
    skip = 7 if perturbation == "late" else 0
    assert report["processed_scans"] == 1988 - skip
    assert m["n"] == 1172 if skip == 0 else 1000 < m["n"] <= 1172
    # Issue 12's bar: 0.10 m on the worst perturbation (odometry alone 1.68 m). Before (polish
    # without a prior) seeds 0-3 gave 0.38 / 0.033 / 0.047 / 0.67 m. Measured with the defaults:
    # base 0.049, seed1 0.032, seed2 0.038, late 0.032 m, at most 0.40 deg.
    if skip == 0:
        assert report["metrics"]["relations_odometry"]["trans_mean_m"] == pytest.approx(1.68, abs=0.01)
    assert m["trans_mean_m"] <= 0.10
    assert m["rot_mean_deg"] <= 1.0


@pytest.mark.slow
def test_pf_intel_relations(data_dir: Path, tmp_path: Path) -> None:
    report = _run(data_dir, "intel.bag", "intel.relations", tmp_path, ["--estimator", "pf"])
    m = report["metrics"]["relations"]
    assert m["n"] == 2984
    assert report["processed_scans"] == 13631
    # Issue bar 0.25 m (odometry alone 7.38 m). Measured 0.165 m / 0.55 deg (seed 0; the worst of
    # the four perturbations 0.52 m, before the weak-direction MAP polish 6.58 m; docs/pf_slam.md).
    assert report["metrics"]["relations_odometry"]["trans_mean_m"] == pytest.approx(7.38, abs=0.05)
    assert m["trans_mean_m"] <= 0.25
    assert m["rot_mean_deg"] <= 1.5


@pytest.mark.slow
def test_rbpf_intel_relations(data_dir: Path, tmp_path: Path) -> None:
    report = _run(data_dir, "intel.bag", "intel.relations", tmp_path, ["--estimator", "rbpf"])
    m = report["metrics"]["relations"]
    assert m["n"] == 2984 and report["processed_scans"] == 13631
    # Issue 3's bar: 0.05 m / 1.5 deg (GMapping on this run: 0.057 m / 2.32 deg). Measured 0.029 m / 0.61 deg.
    assert m["trans_mean_m"] <= 0.05
    assert m["rot_mean_deg"] <= 1.5
    stats = report["estimator_stats"]
    assert 0 < stats["processed"] < 13631
    assert stats["peak_map_bytes"] < 1 << 30


@pytest.mark.slow
def test_rbpf_mit_relations(data_dir: Path, tmp_path: Path) -> None:
    report = _run(data_dir, "mit-csail.clf", "mit-csail.relations", tmp_path, ["--estimator", "rbpf"])
    m = report["metrics"]["relations"]
    assert m["n"] == 1172
    # Issue 3's bar: 0.05 m. Measured 0.036 m / 0.98 deg over seeds 0-2.
    assert m["trans_mean_m"] <= 0.05


@pytest.mark.slow
def test_graph_intel_relations(data_dir: Path, tmp_path: Path) -> None:
    report = _run(data_dir, "intel.bag", "intel.relations", tmp_path, ["--estimator", "graph"])
    m = report["metrics"]["relations"]
    assert m["n"] == 2984 and report["processed_scans"] == 13631
    # Issue 12's bar: 0.022 m / 0.45 deg on the worst perturbation (Cartographer 0.0229 m / 0.453
    # deg). Measured 0.0178 m / 0.265 deg here, worst of the five perturbations 0.0199 m / 0.271
    # deg (benchmarks/robustness.py; before the turn-rate bound the nano one gave 0.645 m).
    assert m["trans_mean_m"] <= 0.022
    assert m["rot_mean_deg"] <= 0.45
