"""slam2d merge: two runs of the same place joined into one map.

The Intel lab split in halves (each half run with the default graph estimator) merges into a
trajectory as good as the single whole-log run's; halves of the simulated office merge even
when one session is first moved into an unrelated frame; maps that do not overlap, folders
that are not runs, corrupt states and filter states are refused with one line.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from slam2d import geometry
from slam2d.cli import app
from slam2d.graph.merge import MergeError, as_graph, merge_graphs, move_session
from slam2d.graph.slam import GraphSlam
from slam2d.io.state import read_state
from slam2d.io.trajectory import read_tum
from tests.cli_helpers import one_line_error

# the module's fixtures are whole-log runs: keep its tests on one worker (pytest --dist loadgroup)
pytestmark = pytest.mark.xdist_group("merge")

runner = CliRunner()

#: relations error (m) of `slam2d run intel.bag --out W` (the whole log, default graph
#: estimator), measured once (0.0180 m, 2984 relations) instead of re-run here (~100 s)
INTEL_WHOLE_TRANS_M = 0.0180
SIM_STEPS = 2400


def _run(*args: str) -> None:
    res = runner.invoke(app, ["run", *args])
    assert res.exit_code == 0, res.output


@pytest.fixture(scope="module")
def intel_halves(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("merge_intel")
    bag = str(data_dir / "intel.bag")
    _run(bag, "--scans", ":6815", "--out", str(d / "A"))
    _run(bag, "--scans", "6815:", "--out", str(d / "B"))
    return d / "A", d / "B"


@pytest.fixture(scope="module")
def sim_halves(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    d = tmp_path_factory.mktemp("merge_sim")
    res = runner.invoke(app, ["simulate", "--out", str(d / "sim"), "--set", f"sim.steps={SIM_STEPS}"])
    assert res.exit_code == 0, res.output
    log = str(d / "sim" / "log.clf")
    half = SIM_STEPS // 2
    _run(log, "--scans", f":{half}", "--out", str(d / "A"))
    _run(log, "--scans", f"{half}:", "--out", str(d / "B"))
    return d / "A", d / "B", d / "sim" / "truth.tum"


def test_intel_halves_merge_as_well_as_the_whole_run(
    intel_halves: tuple[Path, Path], data_dir: Path, tmp_path: Path
) -> None:
    a, b = intel_halves
    out = tmp_path / "M"
    rel = str(data_dir / "intel.relations")
    res = runner.invoke(app, ["merge", str(a), str(b), "--out", str(out), "--relations", rel])
    assert res.exit_code == 0, res.output
    report = json.loads((out / "report.json").read_text())
    r = report["metrics"]["relations"]
    assert r["n"] == 2984  # every relation, across the two sessions too
    assert r["trans_mean_m"] <= 1.15 * INTEL_WHOLE_TRANS_M, r
    m = report["merge"]
    assert len(m["cross_edges"]) >= 10
    assert m["global_match"]["ambiguity"] < 0.9
    for name in ("map.png", "map.pgm", "map.yaml", "trajectory.tum", "config.yaml"):
        assert (out / name).is_file(), name
    traj = read_tum(out / "trajectory.tum")
    assert len(traj) == 13631
    assert np.all(np.diff(traj.stamps) > 0)  # A's scans, then B's
    saved = read_state(out / "state.npz")
    assert isinstance(saved.estimator, GraphSlam)
    assert len(saved.estimator._scans.stamps) == 13631
    sessions = saved.meta["merge"]["sessions"]
    assert [s["scans"] for s in sessions] == [6815, 6816]
    assert all(s["log"]["name"] == "intel.bag" for s in sessions)


def _ate(traj: object, truth: Path) -> float:
    from slam2d.analysis.metrics import ate

    return float(ate(traj, read_tum(truth), align=True)["trans_rmse_m"])  # type: ignore[arg-type]


def test_sim_halves_merge_from_unrelated_frames(sim_halves: tuple[Path, Path, Path]) -> None:
    """B's session moved 40 m away and turned 137 deg first: the merge finds it all the same."""
    a, b, truth = sim_halves
    errors = []
    found = []
    for T in (None, np.array([40.0, -25.0, np.deg2rad(137.0)])):
        sa = as_graph(read_state(a / "state.npz").estimator, "A")
        sb = as_graph(read_state(b / "state.npz").estimator, "B")
        if T is not None:
            move_session(sb, T)
        merged = merge_graphs(sa, sb)
        assert merged.stats["registrations_agreeing"] >= 4
        # B's frame in A's, undoing the move: the same as found without it
        found.append(merged.T_a_b if T is None else geometry.compose(merged.T_a_b, T))
        errors.append(_ate(merged.slam.result().trajectory, truth))
    # (B's frame origin lies far from B's maps, and the halves share little more than the
    # corridor: the mean of the agreeing registrations may slide along it a little)
    d = geometry.between(found[0], found[1])
    assert np.hypot(d[0], d[1]) < 1.0 and abs(d[2]) < np.deg2rad(1.0), (found, errors)
    assert max(errors) < 0.05, errors
    assert abs(errors[0] - errors[1]) < 0.01, errors


def test_maps_that_do_not_overlap_are_refused(
    sim_halves: tuple[Path, Path, Path], intel_halves: tuple[Path, Path], tmp_path: Path
) -> None:
    res = runner.invoke(
        app, ["merge", str(sim_halves[0]), str(intel_halves[1]), "--out", str(tmp_path / "M")]
    )
    line = one_line_error(res)
    assert "do not overlap enough" in line and str(sim_halves[0]) in line
    with pytest.raises(MergeError, match="do not overlap"):
        sa = as_graph(read_state(sim_halves[0] / "state.npz").estimator, "A")
        sb = as_graph(read_state(intel_halves[0] / "state.npz").estimator, "B")
        merge_graphs(sa, sb)


def test_bad_inputs_are_refused_with_one_line(sim_halves: tuple[Path, Path, Path], tmp_path: Path) -> None:
    a, _, _ = sim_halves
    out = str(tmp_path / "M")
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "not a run folder" in one_line_error(
        runner.invoke(app, ["merge", str(a), str(empty), "--out", out])
    )
    missing = tmp_path / "missing"
    assert "not a run folder" in one_line_error(
        runner.invoke(app, ["merge", str(missing), str(a), "--out", out])
    )
    corrupt = tmp_path / "corrupt"
    shutil.copytree(a, corrupt)
    data = (corrupt / "state.npz").read_bytes()
    (corrupt / "state.npz").write_bytes(data[: len(data) // 2])
    assert "state.npz" in one_line_error(runner.invoke(app, ["merge", str(a), str(corrupt), "--out", out]))
    log = a.parent / "sim" / "log.clf"
    pf = tmp_path / "pf"
    _run(str(log), "--estimator", "pf", "--max-scans", "30", "--out", str(pf))
    line = one_line_error(runner.invoke(app, ["merge", str(pf), str(a), "--out", out]))
    assert "not a graph estimator's" in line and str(pf) in line
