"""``slam2d tune``: a seeded random search on the sweep machinery, ranked against the defaults."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.sweep.results import read_results
from slam2d.sweep.tune import draw_points, load_tune
from tests.cli_helpers import one_line_error

runner = CliRunner()


def _tune_file(office: Path, tmp_path: Path, extra: str = "") -> Path:
    f = tmp_path / "tune.yaml"
    f.write_text(
        f"logs:\n  - path: {office / 'log.clf'}\n    truth: {office / 'truth.tum'}\n"
        "space:\n  graph.node_distance: {low: 0.15, high: 0.35}\n  graph.track_maps: [10, 20]\n"
        f"trials: 2\nsearch_seed: 4\n{extra}"
    )
    return f


def test_tune_draws_seeded_points_and_ranks_them_against_the_defaults(office: Path, tmp_path: Path) -> None:
    f = _tune_file(office, tmp_path)
    points = draw_points(load_tune(f))
    assert points[0] == {} and len(points) == 3 and points == draw_points(load_tune(f))
    assert all(
        0.15 <= p["graph.node_distance"] <= 0.35 and p["graph.track_maps"] in (10, 20) for p in points[1:]
    )
    out = tmp_path / "out"
    res = runner.invoke(app, ["tune", str(f), "--out", str(out), "--local-processes", "2"])
    assert res.exit_code == 0, res.output
    assert "best: trial" in res.output
    rows = read_results(out)
    assert len(rows) == 3 and {r["status"] for r in rows} == {"ok"}
    table = (out / "tune.md").read_text()
    assert table.count("\n| ") == 4  # header + 3 trials
    assert "| 0 | 1.0000 | default | default |" in table


def test_a_tune_file_with_a_grid_is_one_line(office: Path, tmp_path: Path) -> None:
    f = _tune_file(office, tmp_path, "grid:\n  graph.node_distance: [0.2]\n")
    res = runner.invoke(app, ["tune", str(f), "--out", str(tmp_path / "o"), "--local-processes", "1"])
    assert "key 'grid'" in one_line_error(res)
