"""Fail before work, keep work after failure: output folders, reference files, options and
config values are checked before the first scan; an error midway keeps what was done."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from slam2d import pipeline
from slam2d.cli import app
from slam2d.config import build_config
from slam2d.errors import EstimatorError
from slam2d.io.carmen import write_carmen
from slam2d.io.trajectory import read_tum, write_tum
from slam2d.sim.simulate import simulate
from slam2d.types import Frame, Trajectory
from tests.cli_helpers import failing_after, one_line_error

runner = CliRunner()


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("robust")
    res = runner.invoke(app, ["simulate", "--out", str(d), "--set", "sim.steps=200"])
    assert res.exit_code == 0, res.output
    return d / "log.clf"


def _run(*args: str) -> Any:
    return runner.invoke(app, ["run", *args])


def test_unusable_output_folders_fail_before_any_scan(log: Path, tmp_path: Path) -> None:
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert "is an existing file" in one_line_error(_run(str(log), "--out", str(a_file)))
    assert "inside a file" in one_line_error(_run(str(log), "--out", str(a_file / "sub")))
    assert "name is empty" in one_line_error(_run(str(log), "--out", ""))
    assert a_file.read_text() == "x"


def test_reference_files_of_another_log_fail_before_any_scan(log: Path, tmp_path: Path) -> None:
    rel = tmp_path / "other.relations"
    rel.write_text("5000.0 5001.0 0.1 0 0 0 0 0.01\n")
    line = one_line_error(_run(str(log), "--out", str(tmp_path / "o"), "--relations", str(rel)))
    assert str(rel) in line and "time span" in line
    truth = tmp_path / "one.tum"
    write_tum(
        truth,
        Trajectory(
            read_tum(log.parent / "truth.tum").stamps[:1], read_tum(log.parent / "truth.tum").poses[:1]
        ),
    )
    line = one_line_error(_run(str(log), "--out", str(tmp_path / "o"), "--truth", str(truth)))
    assert str(truth) in line
    assert not (tmp_path / "o" / "report.json").exists()


def test_an_error_midway_keeps_what_was_done(
    log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    broken = EstimatorError("scan 80: something broke")
    monkeypatch.setattr(pipeline, "make_estimator", failing_after(pipeline.make_estimator, 80, broken))
    out = tmp_path / "out"
    res = _run(str(log), "--out", str(out))
    assert res.exit_code == 2, res.output
    assert "something broke" in res.output and "Traceback" not in res.output
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "failed" and "something broke" in report["error"]
    assert report["processed_scans"] == 80 and len(read_tum(out / "trajectory.tum")) == 80


def test_config_values_are_strict(tmp_path: Path) -> None:
    line = one_line_error(runner.invoke(app, ["config", "--set", "grid.resolution=true"]))
    assert "grid.resolution" in line and "expected a number" in line
    latin = tmp_path / "latin1.yaml"
    latin.write_bytes("grid:\n  resolution: 0.05  # r\xe9solution\n".encode("latin-1"))
    line = one_line_error(runner.invoke(app, ["config", "--config", str(latin)]))
    assert str(latin) in line and "UTF-8" in line


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["evaluate", "x.tum"], "exactly one of --relations"),
        (["simulate", "--format", "xml"], "--format"),
        (["run", "LOG", "--beams", "0"], "--beams"),
        (["run", "LOG", "--max-scans", "0"], "--max-scans"),
        (["run", "LOG", "--max-scans", "-3"], "--max-scans"),
        (["run", "LOG", "--no-such-option"], "No such option"),
    ],
)
def test_usage_errors_are_one_line(log: Path, args: list[str], needle: str) -> None:
    argv = [str(log) if a == "LOG" else a for a in args]
    proc = subprocess.run(
        [sys.executable, "-m", "slam2d", *argv], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and lines[0].startswith("error:"), proc.stderr


def _filled(frame: Frame, value: float) -> Frame:
    """``frame`` with every range set to ``value`` (NaN, negative, max range: no usable beam)."""
    return Frame(
        frame.index,
        dataclasses.replace(frame.scan, ranges=np.full_like(frame.scan.ranges, value)),
        frame.odom,
    )


def _refused_after_progress(res: Any, needle: str) -> None:
    """Exit 2 with one line (besides the progress bar) that contains ``needle``."""
    assert res.exit_code == 2 and "Traceback" not in res.output, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip() and "━" not in ln]
    assert len(lines) == 1 and needle in lines[0], res.output


@pytest.mark.parametrize("estimator", ["graph", "rbpf", "pf", "multiscan"])
def test_scans_without_beams_are_skipped_and_a_log_of_them_refused(estimator: str, tmp_path: Path) -> None:
    sim = simulate(build_config(None, ["sim.steps=60"]).sim)
    late = tmp_path / "late.clf"
    write_carmen(late, [_filled(f, np.nan) if i < 5 else f for i, f in enumerate(sim.frames)])
    out = tmp_path / "out"
    extra = ["--beams", "5"] if estimator == "multiscan" else []
    res = _run(str(late), "--out", str(out), "--estimator", estimator, *extra)
    assert res.exit_code == 0, res.output
    report = json.loads((out / "report.json").read_text())
    if estimator != "multiscan":
        assert report["estimator_stats"]["skipped_scans"] == 5
        assert len(read_tum(out / "trajectory.tum")) == 55
    dark = tmp_path / "dark.clf"
    write_carmen(dark, [_filled(f, np.nan) for f in sim.frames])
    res = _run(str(dark), "--out", str(tmp_path / "o2"), "--estimator", estimator, *extra)
    _refused_after_progress(res, "no scan had a usable beam")


@pytest.mark.parametrize("fill", [-1.0, "max"])
def test_multiscan_refuses_logs_of_negative_or_max_range_readings(fill: float | str, tmp_path: Path) -> None:
    sim = simulate(build_config(None, ["sim.steps=40"]).sim)
    frames = [_filled(f, f.scan.range_max if fill == "max" else float(fill)) for f in sim.frames]
    log = tmp_path / "blind.clf"
    write_carmen(log, frames)
    res = _run(str(log), "--out", str(tmp_path / "o"), "--estimator", "multiscan", "--beams", "5")
    _refused_after_progress(res, "no scan had a usable beam")


def test_bad_thread_count_is_one_line(log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SLAM2D_THREADS", "many")
    res = _run(str(log), "--out", str(tmp_path / "o"), "--max-scans", "3")
    assert "SLAM2D_THREADS" in one_line_error(res)
