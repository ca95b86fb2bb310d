"""report.html of a run folder, ``slam2d report`` and ``slam2d compare``.

The page of an Intel graph run (a bounded slice: the first 300 scans, with the Intel relations)
is rendered by headless Chromium (the Debian package ``chromium``; the test skips with a loud
message only where none is installed) and the screenshot must show the map's own colours; the
HTML must hold no external reference.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.report_html import MAP_COLOURS
from tests.cli_helpers import one_line_error

runner = CliRunner()
pytestmark = pytest.mark.xdist_group("report_html")


@pytest.fixture(scope="module")
def intel_run(data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("intel_report") / "run"
    args = ["run", str(data_dir / "intel.bag"), "--out", str(out), "--max-scans", "300"]
    res = runner.invoke(app, [*args, "--relations", str(data_dir / "intel.relations")])
    assert res.exit_code == 0, res.output
    return out


class _Refs(HTMLParser):
    """Every tag and every URL-valued attribute of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.urls: list[tuple[str, str, str]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        for k, v in attrs:
            if k in ("src", "href", "srcset", "poster", "data", "action", "xlink:href") and v is not None:
                self.urls.append((tag, k, v))


def external_references(page: str) -> list[str]:
    """What in ``page`` would load something from outside the file."""
    p = _Refs()
    p.feed(page)
    bad = [f"<{t} {k}={v[:40]}>" for t, k, v in p.urls if not v.startswith("data:") and not v.startswith("#")]
    bad += [f"<{t}>" for t in p.tags if t in ("link", "iframe", "object", "embed", "base")]
    if "<script" in page:
        bad.append("<script>")
    lowered = page.lower()
    bad += [w for w in ("@import", "url(http", "url(//") if w in lowered]
    return bad


def test_the_page_holds_no_external_reference(intel_run: Path) -> None:
    page = (intel_run / "report.html").read_text(encoding="utf-8")
    assert external_references(page) == []
    assert page.count('src="data:image/png;base64,') >= 4  # map, errors over time, histogram, phases
    for words in ("Map and trajectory", "intel.relations", "Time per phase", "tracking", "loop_closure"):
        assert words in page, words
    for words in ("optimisation", "map_writing", "reading", "Reader notes", "Command line", "slam2d run"):
        assert words in page, words
    assert "grid:" in page and "resolution:" in page  # the resolved config


def test_the_checker_finds_external_references() -> None:
    page = '<link rel="stylesheet" href="https://x/y.css"><img src="http://x/a.png"><script src="a.js">'
    assert len(external_references(page)) == 5  # three URLs, the <link> and the <script>


def test_phase_times_are_in_report_json(intel_run: Path) -> None:
    rep = json.loads((intel_run / "report.json").read_text())
    phases = rep["phase_s"]
    assert {"reading", "updates", "final_result", "map_writing"} <= set(phases)
    assert {"tracking", "loop_closure", "optimisation", "map_rendering"} <= set(phases["estimator"])
    assert all(v >= 0 for v in phases["estimator"].values())
    assert rep["references"]["relations"].endswith("intel.relations")


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip(
        "!!! NO BROWSER: the report.html screenshot test needs headless Chromium; install the "
        "Debian package 'chromium' (scripts/test-deps.sh does) !!!"
    )


def _screenshot(page: Path, png: Path) -> np.ndarray:
    from PIL import Image

    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            _chromium(),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            f"--user-data-dir={profile}",
            f"--screenshot={png}",
            "--window-size=1000,1100",
            page.resolve().as_uri(),
        ]
        subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    return np.asarray(Image.open(png).convert("RGB")).astype(np.int16)


def _near(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 3) -> np.ndarray:
    return (np.abs(img - np.array(rgb, dtype=np.int16)) <= tol).all(axis=-1)


def test_headless_chromium_shows_the_map(intel_run: Path, tmp_path: Path) -> None:
    img = _screenshot(intel_run / "report.html", tmp_path / "shot.png")
    unknown = _near(img, MAP_COLOURS[-1])
    occupied = _near(img, MAP_COLOURS[1], tol=40)
    assert unknown.sum() > 20_000, unknown.sum()  # the map's unknown cells, drawn large
    rows, cols = np.nonzero(unknown)
    box = occupied[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]
    assert box.sum() > 300, box.sum()  # walls inside the map's area
    # the same page without its map image has none of the map's grey: the pixels are the map's
    page = (intel_run / "report.html").read_text(encoding="utf-8")
    start = page.index('<img src="data:image/png;base64,')
    no_map = page[:start] + page[page.index(">", start) + 1 :]
    (tmp_path / "no_map.html").write_text(no_map, encoding="utf-8")
    without = _near(_screenshot(tmp_path / "no_map.html", tmp_path / "no_map.png"), MAP_COLOURS[-1]).sum()
    assert without < unknown.sum() / 5, (without, unknown.sum())  # only anti-aliased text and lines


def test_slam2d_report_rebuilds_the_page(intel_run: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(intel_run, copy)
    (copy / "report.html").unlink()
    res = runner.invoke(app, ["report", str(copy)])
    assert res.exit_code == 0, res.output
    page = (copy / "report.html").read_text(encoding="utf-8")
    assert "Map and trajectory" in page and "loop closures" in page and external_references(page) == []


def test_slam2d_report_of_a_folder_that_is_no_run_is_one_line(tmp_path: Path) -> None:
    line = one_line_error(runner.invoke(app, ["report", str(tmp_path)]))
    assert "trajectory.tum" in line and "not the output folder" in line
    line = one_line_error(runner.invoke(app, ["report", str(tmp_path / "nope")]))
    assert "no such run folder" in line


def test_compare_runs_of_one_log_and_warns_about_another(intel_run: Path, tmp_path: Path) -> None:
    twin = tmp_path / "twin"
    shutil.copytree(intel_run, twin)
    res = runner.invoke(app, ["compare", str(intel_run), str(twin), "--out", str(tmp_path / "c.html")])
    assert res.exit_code == 0, res.output
    assert "warning" not in res.output
    page = (tmp_path / "c.html").read_text(encoding="utf-8")
    assert external_references(page) == [] and page.count("data:image/png;base64,") == 3
    assert "run (graph)" in page and "twin (graph)" in page
    sim = tmp_path / "sim"
    assert runner.invoke(app, ["simulate", "--out", str(sim), "--set", "sim.steps=60"]).exit_code == 0
    other = tmp_path / "other"
    assert runner.invoke(app, ["run", str(sim / "log.clf"), "--out", str(other)]).exit_code == 0
    res = runner.invoke(app, ["compare", str(intel_run), str(other), "--out", str(tmp_path / "d.html")])
    assert res.exit_code == 0, res.output
    assert "not of" in res.output and "not comparable" in res.output
    line = one_line_error(runner.invoke(app, ["compare", str(intel_run), str(tmp_path / "nope")]))
    assert "no such run folder" in line


def test_a_large_map_is_pooled_keeping_its_walls() -> None:
    """A map larger than the page shows is pooled before drawing (memory: matplotlib copies every
    drawn cell as float RGBA); a wall one cell thick survives, free beats unknown."""
    from slam2d.report_html import MAP_PIXELS, pool_map

    state = np.full((3000, 4001), -1, dtype=np.int8)
    state[100:2900, 100:3900] = 0
    state[1500, 100:3900] = 1  # a one-cell wall
    pooled, b = pool_map(state)
    assert b == 3 and max(pooled.shape) <= MAP_PIXELS and pooled.shape == (1000, 1334)
    assert (pooled[500] == 1).sum() >= 1260 and (pooled == 1).sum() == (pooled[500] == 1).sum()
    assert pooled[10, 10] == -1 and pooled[200, 200] == 0
    small = np.zeros((50, 60), dtype=np.int8)
    assert pool_map(small)[1] == 1 and pool_map(small)[0] is small
