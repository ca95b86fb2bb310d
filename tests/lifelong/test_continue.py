"""Continue mapping: MIT CSAIL's first half mapped, then its second half as a new session that
places itself in the old map by global localization and extends the same graph; the continued
map scores within 10 % of the single whole-log run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.geometry import between, compose, wrap_angle
from slam2d.io.trajectory import read_tum

# the module's fixtures are whole-log runs: keep its tests on one worker (pytest --dist loadgroup)
pytestmark = pytest.mark.xdist_group("continue")

HALF = 994  # MIT CSAIL has 1,988 scans


def _run(*args: str) -> dict:
    res = CliRunner().invoke(app, ["run", *args])
    assert res.exit_code == 0, res.output
    out = Path(args[args.index("--out") + 1])
    return json.loads((out / "report.json").read_text())


@pytest.fixture(scope="module")
def mit(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("continue")
    log, rel = data_dir / "mit-csail.clf", data_dir / "mit-csail.relations"
    _run(str(log), "--out", str(d / "whole"), "--relations", str(rel))
    _run(str(log), "--scans", f":{HALF}", "--out", str(d / "first"), "--relations", str(rel))
    return {"log": log, "rel": rel, "dir": d}


def one_line_error(res: object) -> str:
    """The error line of a clean failure (exit 2, no traceback; the log reader's notes may
    come before it)."""
    assert res.exit_code == 2, res.output  # type: ignore[attr-defined]
    out = res.output  # type: ignore[attr-defined]
    assert "Traceback" not in out
    errors = [ln for ln in out.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, out
    return errors[0]


def _relations(report: dict) -> float:
    return float(report["metrics"]["relations"]["trans_mean_m"])


def test_the_second_half_continues_the_first_halfs_map(mit: dict[str, Path]) -> None:
    d = mit["dir"]
    whole = json.loads((d / "whole" / "report.json").read_text())
    args = [str(mit["log"]), "--scans", f"{HALF}:", "--continue", str(d / "first"), "--out", str(d / "cont")]
    report = _run(*args, "--relations", str(mit["rel"]))
    start = report["session_start"]
    assert start["found_by"] == "global localization"
    # where the second half's first scan lies in the first half's map: the first half's last
    # pose moved by the whole run's step between the two scans
    w = read_tum(d / "whole" / "trajectory.tum").poses
    expected = compose(read_tum(d / "first" / "trajectory.tum").poses[-1], between(w[HALF - 1], w[HALF]))
    assert np.hypot(*(np.array(start["pose"][:2]) - expected[:2])) < 0.2
    assert abs(wrap_angle(start["pose"][2] - expected[2])) < np.deg2rad(3.0)
    traj = read_tum(d / "cont" / "trajectory.tum")
    assert len(traj) == 1988  # both sessions
    assert _relations(report) <= 1.10 * _relations(whole), (_relations(report), _relations(whole))
    state = json.loads(np.load(d / "cont" / "state.npz")["meta"].tobytes())
    assert [s["scans"] for s in state["sessions"]] == [HALF, 1988 - HALF]


def test_the_same_log_mapped_again_keeps_the_map_size_with_pruning(mit: dict[str, Path]) -> None:
    """The first half continued over itself (placed by --initial-pose): the local maps of the
    first pass that the second covers are retired, so the kept maps grow by at most 10 %, and
    the second pass scores as well as the first within 15 %."""
    d = mit["dir"]
    once = json.loads((d / "first" / "report.json").read_text())
    p = read_tum(d / "first" / "trajectory.tum").poses[0]
    args = [str(mit["log"]), "--scans", f":{HALF}", "--continue", str(d / "first"), "--out", str(d / "again")]
    report = _run(*args, f"--initial-pose={p[0]},{p[1]},{p[2]}", "--relations", str(mit["rel"]))
    assert report["session_start"]["found_by"] == "initial pose"
    assert report["trajectory_holds"] == "this session"
    first = read_tum(d / "again" / "trajectory.tum").poses[0]
    assert np.hypot(*(first[:2] - p[:2])) < 0.1
    stats, before = report["estimator_stats"], once["estimator_stats"]
    assert stats["local_maps"] > 1.8 * before["local_maps"]  # the second pass made its own maps
    assert stats["local_maps_kept"] <= 1.10 * before["local_maps_kept"]
    assert _relations(report) <= 1.15 * _relations(once), (_relations(report), _relations(once))


def test_bad_continues_are_one_line(mit: dict[str, Path], tmp_path: Path) -> None:
    d = mit["dir"]
    log = str(mit["log"])
    base = ["run", log, "--continue", str(d / "first"), "--out", str(tmp_path / "x")]
    line = one_line_error(CliRunner().invoke(app, [*base, "--scans", f"{HALF}:", "--initial-pose", "1,2"]))
    assert "--initial-pose" in line
    line = one_line_error(CliRunner().invoke(app, [*base, "--resume"]))
    assert "--continue" in line
    line = one_line_error(CliRunner().invoke(app, [*base, "--set", "seed=2"]))
    assert "--continue" in line
    pf = tmp_path / "pf"
    _run(log, "--out", str(pf), "--estimator", "pf", "--max-scans", "20")
    line = one_line_error(
        CliRunner().invoke(
            app, ["run", log, "--scans", "30:", "--continue", str(pf), "--out", str(tmp_path / "y")]
        )
    )
    assert "only graph maps can be continued" in line
    line = one_line_error(
        CliRunner().invoke(
            app, ["run", log, "--continue", str(tmp_path / "nothing"), "--out", str(tmp_path / "z")]
        )
    )
    assert "no such run folder" in line
