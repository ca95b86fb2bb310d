"""``slam2d benchmark DATA_DIR``: the logs with relations or a reference, every estimator on each
(one sweep, here on local processes over short slices), the markdown table and the docs block."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from slam2d.cli import app
from slam2d.estimators import REGISTRY
from slam2d.sweep.benchmark import BEGIN, END, benchmark_spec, discover_logs
from slam2d.sweep.results import read_results

runner = CliRunner()


@pytest.fixture
def small_data(data_dir: Path, office: Path, tmp_path: Path) -> Path:
    """The layout of ../shared/data in small: MIT CSAIL with its relations, and in a subfolder
    the simulated office as a keyframe-style log with its reference, plus a log with neither."""
    d = tmp_path / "data"
    (d / "radish").mkdir(parents=True)
    (d / "mit-csail.clf").symlink_to(data_dir / "mit-csail.clf")
    (d / "mit-csail.relations").symlink_to(data_dir / "mit-csail.relations")
    (d / "radish" / "office.log").symlink_to(office / "log.clf")
    (d / "radish" / "office.ref.tum").symlink_to(office / "truth.tum")
    (d / "breezy-exp2.dat").symlink_to(data_dir / "breezy-exp2.dat")
    return d


def test_discovery_follows_the_shared_data_layout(data_dir: Path) -> None:
    names = [log.label for log in discover_logs(data_dir)]
    assert names == [
        "intel.bag",
        "mit-csail.clf",
        "radish/acapulco.log.gz",
        "radish/fhw.log.gz",
        "radish/seattle.log.gz",
    ]
    spec = benchmark_spec(data_dir, None, None, [0])
    assert spec.estimators == list(REGISTRY)


def test_benchmark_runs_every_estimator_on_every_log_and_writes_the_docs_table(
    small_data: Path, tmp_path: Path
) -> None:
    docs = tmp_path / "benchmarks.md"
    docs.write_text(f"# Benchmarks\n\nbefore\n\n{BEGIN}\nold table\n{END}\n\nafter\n")
    out = tmp_path / "bench"
    args = ["benchmark", str(small_data), "--out", str(out), "--max-scans", "90", "--estimators", "graph,pf"]
    res = runner.invoke(app, [*args, "--local-processes", "2", "--write-docs", str(docs)])
    assert res.exit_code == 0, res.output
    rows = read_results(out)
    assert {(r["log"], r["estimator"]) for r in rows} == {
        (log, e) for log in ("mit-csail.clf", "radish/office.log") for e in ("graph", "pf")
    }
    assert {r["status"] for r in rows} == {"ok"}
    text = docs.read_text()
    assert (
        "old table" not in text and text.startswith("# Benchmarks\n\nbefore\n") and text.endswith("after\n")
    )
    table = text.split(BEGIN)[1].split(END)[0]
    assert "`slam2d benchmark " in table and "--max-scans 90" in table
    assert "| log | metric | graph | pf |" in table
    mit = next(r for r in rows if r["log"] == "mit-csail.clf" and r["estimator"] == "graph")
    assert f"| mit-csail.clf | relations | {float(mit['trans_mean_m']):.4f} / " in table
    assert table in res.stdout and (out / "benchmark.md").read_text() == table.lstrip("\n")


def test_a_folder_without_references_is_one_line(tmp_path: Path) -> None:
    res = runner.invoke(app, ["benchmark", str(tmp_path), "--local-processes", "1"])
    assert res.exit_code == 2 and "no log with X.relations or X.ref.tum" in res.output


def test_a_docs_file_without_the_markers_gets_the_block_appended(tmp_path: Path) -> None:
    from slam2d.sweep.benchmark import replace_block

    docs = tmp_path / "b.md"
    docs.write_text("# B\n\ntext")
    replace_block(docs, "| t |\n")
    assert docs.read_text() == f"# B\n\ntext\n{BEGIN}\n| t |\n{END}\n"
    replace_block(docs, "| u |\n")
    assert docs.read_text() == f"# B\n\ntext\n{BEGIN}\n| u |\n{END}\n"
