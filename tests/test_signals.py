"""Real signals to a real ``slam2d run`` process: every stop keeps valid outputs of what was done."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.io.trajectory import read_tum

STEPS = 6000


@pytest.fixture(scope="module")
def long_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("signals") / "sim"
    res = CliRunner().invoke(app, ["simulate", "--out", str(d), "--set", f"sim.steps={STEPS}"])
    assert res.exit_code == 0, res.output
    return d / "log.clf"


def _start(log: Path, out: Path) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "slam2d", "run", str(log), "--out", str(out), "--estimator", "pf"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_checkpoint(proc: subprocess.Popen[str], out: Path, timeout: float = 120.0) -> None:
    """Until the first checkpoint's report.json is there (it comes a few seconds into the run)."""
    t0 = time.monotonic()
    while not (out / "report.json").exists():
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() - t0 < timeout, "no checkpoint within the timeout"
        time.sleep(0.1)


def _valid_outputs(out: Path) -> dict[str, object]:
    report = json.loads((out / "report.json").read_text())
    assert isinstance(report, dict)
    assert len(read_tum(out / "trajectory.tum")) >= 1
    assert not list(out.glob(".*.tmp*")), "temporary files left behind"
    return report


@pytest.mark.parametrize(
    ("sig", "code", "name"),
    [(signal.SIGINT, 130, "SIGINT"), (signal.SIGTERM, 143, "SIGTERM"), (signal.SIGHUP, 129, "SIGHUP")],
)
def test_a_stop_signal_ends_the_run_with_its_outputs(
    long_log: Path, tmp_path: Path, sig: signal.Signals, code: int, name: str
) -> None:
    out = tmp_path / "out"
    proc = _start(long_log, out)
    _wait_for_checkpoint(proc, out)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    report = _valid_outputs(out)
    assert report["status"] == "interrupted" and report["stop_signal"] == name
    processed = report["processed_scans"]
    assert isinstance(processed, int) and 0 < processed < STEPS
    assert len(read_tum(out / "trajectory.tum")) == processed


def test_a_second_sigint_during_the_final_write_changes_nothing(long_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _start(long_log, out)
    _wait_for_checkpoint(proc, out)
    proc.send_signal(signal.SIGINT)
    for _ in range(5):
        time.sleep(0.05)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    report = _valid_outputs(out)
    assert report["status"] == "interrupted"
    assert len(read_tum(out / "trajectory.tum")) == report["processed_scans"]


def test_sigkill_keeps_the_last_checkpoint(long_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _start(long_log, out)
    _wait_for_checkpoint(proc, out)
    time.sleep(0.5)
    proc.kill()
    proc.communicate(timeout=60)
    report = json.loads((out / "report.json").read_text())
    assert report["status"] in ("running", "writing") and report["complete"] is False
    assert len(read_tum(out / "trajectory.tum")) >= 1


def test_sigint_at_start_up_is_one_line(long_log: Path, tmp_path: Path) -> None:
    proc = _start(long_log, tmp_path / "out")
    time.sleep(0.3)  # while Python imports slam2d
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert len([ln for ln in err.splitlines() if ln.strip() and "━" not in ln]) <= 1, err


def test_a_signal_recorded_before_a_run_loop_stops_the_loop_nested_in_it() -> None:
    """The CLI defers from before the run loop to the end of its final write; a signal in that
    span before the loop starts must still stop the loop (the nested deferral inherits it), and
    one after the loop must only be recorded (no gap in which it would raise)."""
    import os

    from slam2d import signals
    from slam2d.pipeline import run_estimator

    class Counting:
        def __init__(self) -> None:
            self.seen = 0

        def update(self, frame: object) -> object:
            self.seen += 1
            return None

        def result(self) -> object:
            return "result"

        def snapshot(self) -> object:
            return None

    signals.install()
    try:
        with signals.deferred() as outer:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            assert outer.signum == signal.SIGINT
            est = Counting()
            outcome = run_estimator(est, iter(range(10)))  # type: ignore[arg-type]
            assert outcome.interrupted and outcome.processed == 0 and est.seen == 0
        with signals.deferred() as outer:
            outcome = run_estimator(Counting(), iter(range(3)))  # type: ignore[arg-type]
            assert not outcome.interrupted and outcome.processed == 3
            os.kill(os.getpid(), signal.SIGINT)  # between the loop and the write: recorded only
            time.sleep(0.05)
            assert outer.signum == signal.SIGINT
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
