"""``slam2d run LOG --view``: under Xvfb (the Debian package ``xvfb``) the window opens and draws
the map, trajectory and scan; with no display the run says so in one line and goes on. A short
simulated log; the view's overhead is measured by benchmarks/live_view.py, not here."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.estimator import Estimate
from slam2d.live_view import scan_points_world
from slam2d.types import Frame, LaserScan

runner = CliRunner()
pytestmark = pytest.mark.xdist_group("live_view")


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("view_sim")
    res = runner.invoke(app, ["simulate", "--out", str(d), "--set", "sim.steps=150"])
    assert res.exit_code == 0, res.output
    return d / "log.clf"


@pytest.fixture(scope="module")
def xvfb_display() -> Iterator[str]:
    """A private Xvfb server's DISPLAY (it picks a free display number itself)."""
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip(
            "!!! NO Xvfb: the --view test needs an X server; install the Debian packages "
            "'xvfb' and 'xauth' (scripts/test-deps.sh does) !!!"
        )
    r, w = os.pipe()
    proc = subprocess.Popen(
        [exe, "-displayfd", str(w), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        pass_fds=(w,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(w)
    with os.fdopen(r) as f:
        number = f.readline().strip()
    try:
        assert number.isdigit(), "Xvfb did not start"
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def _run(log: Path, out: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "slam2d.cli", "run", str(log), "--out", str(out), "--view"]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)


def test_view_under_xvfb_draws_the_map_and_the_scans(
    sim_log: Path, xvfb_display: str, tmp_path: Path
) -> None:
    env = {k: v for k, v in os.environ.items() if k != "WAYLAND_DISPLAY"}
    env["DISPLAY"] = xvfb_display
    res = _run(sim_log, tmp_path / "out", env)
    assert res.returncode == 0, res.stderr
    assert "running without the live view" not in res.stderr, res.stderr
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["complete"] and rep["processed_scans"] == 150
    assert rep["view"]["frames_drawn"] >= 1 and rep["view"]["maps_drawn"] >= 1
    assert rep["phase_s"]["view_and_record"] > 0
    assert (tmp_path / "out" / "report.html").stat().st_size > 10_000  # Agg pages after a Tk window


def test_without_a_display_the_run_says_so_in_one_line_and_goes_on(
    sim_log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    args = ["run", str(sim_log), "--out", str(tmp_path / "out"), "--view", "--max-scans", "40"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.output.splitlines() if "--view" in ln]
    assert lines == ["note: --view: no display (DISPLAY is not set): running without the live view"]
    assert "Traceback" not in res.output
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["complete"] and rep["processed_scans"] == 40 and "view" not in rep


def test_scan_points_are_placed_in_the_map_frame() -> None:
    scan = LaserScan(
        stamp=1.0,
        ranges=np.array([1.0, 2.0, np.nan, 50.0]),
        angles=np.array([0.0, np.pi / 2, 0.0, 0.0]),
        range_min=0.1,
        range_max=10.0,
        T_robot_laser=np.array([0.5, 0.0, 0.0]),
    )
    frame = Frame(0, scan, np.zeros(3))
    est = Estimate(1.0, np.array([1.0, 2.0, np.pi / 2]))
    pts = scan_points_world(frame, est.pose)  # the invalid beams are left out
    np.testing.assert_allclose(pts, [[1.0, 3.5], [-1.0, 2.5]], atol=1e-12)


class _Clock:
    """A stand-in for ``time.perf_counter``: ``step`` seconds pass at every reading."""

    def __init__(self, step: float) -> None:
        self.t, self.step = 0.0, step

    def __call__(self) -> float:
        self.t += self.step
        return self.t


def test_the_view_draws_at_most_fps_times_a_second_and_refreshes_the_map(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from matplotlib.figure import Figure

    from slam2d import live_view
    from slam2d.config import GridConfig
    from slam2d.estimator import SlamResult
    from slam2d.maps.occupancy import OccupancyGrid
    from slam2d.types import Trajectory

    clock = _Clock(0.005)  # every reading of the clock: 5 ms later
    monkeypatch.setattr(live_view.time, "perf_counter", clock)

    class Snap:
        def snapshot(self) -> SlamResult:
            return SlamResult(Trajectory(np.zeros(1), np.zeros((1, 3))), OccupancyGrid(GridConfig()))

    view = live_view.LiveView(Figure(), fps=4.0)
    scan = LaserScan(1.0, np.ones(8), np.linspace(-1, 1, 8), 0.1, 10.0)
    for k in range(1000):  # one clock reading a scan (a few when it draws): about 5 s
        view.update(Frame(k, scan, np.zeros(3)), Estimate(float(k), np.array([0.01 * k, 0.0, 0.0])), Snap())
    elapsed = clock.t
    assert 3.0 < elapsed < 10.0
    assert 1 <= view.frames_drawn <= 1 + 4.0 * elapsed  # never more than 4 a second
    assert view.frames_drawn >= 5 and view.maps_drawn >= 1  # and it does draw, map too
    x, _ = view.path_line.get_data()
    assert len(x) >= 2
