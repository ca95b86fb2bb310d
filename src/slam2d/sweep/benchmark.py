"""``slam2d benchmark DATA_DIR``: every estimator on every log of a folder that has relations
(``X.relations`` beside ``X.clf``, ``X.bag``, ...) or a reference (``X.ref.tum`` beside
``X.log.gz``), as one sweep, and the markdown table of the results.

The table goes between the markers ``<!-- slam2d benchmark -->`` and ``<!-- end slam2d
benchmark -->`` of a docs file (appended with them when the file has none).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from slam2d.errors import SweepError
from slam2d.estimators import REGISTRY
from slam2d.io.atomic import atomic_write_text
from slam2d.sweep.results import error_of
from slam2d.sweep.spec import LogSpec, SweepSpec

__all__ = ["BEGIN", "END", "benchmark_spec", "benchmark_table", "discover_logs", "replace_block"]

BEGIN = "<!-- slam2d benchmark -->"
END = "<!-- end slam2d benchmark -->"
LOG_SUFFIXES = (".clf", ".log", ".gz", ".bag", ".db3", ".mcap", ".dat", ".npz")
REFERENCE_SUFFIXES = (".relations", ".ref.tum")


def _log_beside(ref: Path, stem: str) -> Path | None:
    """The log named ``stem.*`` beside ``ref`` (not a reference file itself)."""
    for cand in sorted(ref.parent.glob(f"{stem}.*")):
        if cand.name.endswith(REFERENCE_SUFFIXES) or not cand.is_file():
            continue
        if cand.name.split(".", 1)[0] == stem and cand.suffix in LOG_SUFFIXES:
            return cand
    return None


def discover_logs(data_dir: Path) -> list[LogSpec]:
    """The logs under ``data_dir`` (any depth) that have relations or a reference trajectory."""
    if not data_dir.is_dir():
        raise SweepError(f"{data_dir}: no such data folder")
    logs: list[LogSpec] = []
    for ref in sorted(data_dir.rglob("*")):
        if ref.name.endswith(".relations"):
            stem, kind = ref.name[: -len(".relations")], "relations"
        elif ref.name.endswith(".ref.tum"):
            stem, kind = ref.name[: -len(".ref.tum")], "truth"
        else:
            continue
        log = _log_beside(ref, stem)
        if log is not None:
            name = str(log.relative_to(data_dir))
            logs.append(LogSpec.model_validate({"path": log.resolve(), kind: ref.resolve(), "name": name}))
    if not logs:
        raise SweepError(f"{data_dir}: no log with X.relations or X.ref.tum beside it")
    return logs


def benchmark_spec(
    data_dir: Path, estimators: list[str] | None, max_scans: int | None, seeds: list[int]
) -> SweepSpec:
    """The sweep of every estimator (or ``estimators``) on every log of ``data_dir``."""
    try:
        return SweepSpec(
            logs=discover_logs(data_dir),
            estimators=estimators or list(REGISTRY),
            seeds=seeds,
            max_scans=max_scans,
        )
    except ValueError as exc:
        raise SweepError(str(exc).splitlines()[-1].strip()) from None


def _cell(rows: list[dict[str, Any]]) -> str:
    """A table cell: worst error over seeds (relations: trans m / rot deg; truth: ATE m) and the
    median wall time."""
    if not rows:
        return "-"
    if any(error_of(r) is None for r in rows):
        return "failed"
    worst = max(rows, key=lambda r: error_of(r) or 0.0)
    walls = sorted(float(r["wall_s"]) for r in rows)
    wall = walls[len(walls) // 2]
    if worst.get("trans_mean_m") not in (None, ""):
        text = f"{float(worst['trans_mean_m']):.4f} / {float(worst['rot_mean_deg']):.2f}"
    else:
        text = f"{float(worst['ate_rmse_m']):.4f}"
    return f"{text} ({wall:.0f} s)"


def benchmark_table(rows: list[dict[str, Any]], spec: SweepSpec, command: str) -> str:
    """The markdown table: one row per log, one column per estimator."""
    ests = spec.estimators
    scans = f", first {spec.max_scans} scans of each log" if spec.max_scans else ", whole logs"
    seeds = ", ".join(str(s) for s in spec.seeds)
    lines = [
        f"Made by `{command}`{scans}; seeds {seeds} (worst case shown). Relations logs: mean "
        "translation error (m) / mean rotation error (deg); reference logs: aligned ATE RMSE (m); "
        "in brackets the median wall time of a run.",
        "",
        "| log | metric | " + " | ".join(ests) + " |",
        "|" + "---|" * (len(ests) + 2),
    ]
    for log in spec.logs:
        metric = "relations" if log.relations else "ATE vs reference"
        cells = [_cell([r for r in rows if r["log"] == log.label and r["estimator"] == e]) for e in ests]
        lines.append(f"| {log.label} | {metric} | " + " | ".join(cells) + " |")
    failed = {(r["log"], r["estimator"]): r.get("error", "") for r in rows if r.get("status") != "ok"}
    if failed:
        lines += ["", "Failed runs (the one line `slam2d run` prints):", ""]
        lines += [f"- {log} `{est}`: {err}" for (log, est), err in sorted(failed.items())]
    return "\n".join(lines) + "\n"


def replace_block(path: Path, table: str) -> None:
    """Put ``table`` between the benchmark markers of ``path`` (appended when it has none)."""
    text = path.read_text(encoding="utf-8") if path.is_file() else ""
    block = f"{BEGIN}\n{table}{END}"
    if BEGIN in text and END in text.split(BEGIN, 1)[1]:
        head, rest = text.split(BEGIN, 1)
        text = head + block + rest.split(END, 1)[1]
    else:
        text = text + ("\n" if text and not text.endswith("\n") else "") + block + "\n"
    atomic_write_text(path, text)
