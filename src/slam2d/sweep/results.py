"""A sweep's result files: results.csv (one row a task), summary.md (best settings per log and
overall, worst case over seeds) and ``error_vs_<param>.png`` (one line per log and estimator).

Every file is written atomically, so a sweep stopped at any point leaves valid files. The error
of a row is its mean relations translation error (``trans_mean_m``) where the log has relations,
else its aligned ATE RMSE (``ate_rmse_m``).
"""

from __future__ import annotations

import csv
import io
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from slam2d.io.atomic import atomic_path, atomic_write_text

__all__ = [
    "RESULTS",
    "SUMMARY",
    "columns",
    "error_of",
    "read_results",
    "settings_table",
    "write_outputs",
    "write_results",
]

RESULTS = "results.csv"
SUMMARY = "summary.md"
HEAD = ["log", "estimator", "seed", "perturbation"]
TAIL = [
    "status",
    "trans_mean_m",
    "rot_mean_deg",
    "ate_rmse_m",
    "processed_scans",
    "wall_s",
    "peak_rss_mb",
    "run_dir",
    "worker",
    "key",
    "error",
]


def columns(grid_keys: list[str]) -> list[str]:
    """results.csv's columns: log, estimator, seed, perturbation, one per grid key, then the rest."""
    return [*HEAD, *grid_keys, *TAIL]


def _flat(row: dict[str, Any], grid_keys: list[str]) -> dict[str, Any]:
    params = row.get("params")
    flat = {k: v for k, v in row.items() if k != "params"}
    if isinstance(params, dict):
        for k in grid_keys:
            flat[k] = params.get(k)
    return {k: "" if flat.get(k) is None else flat[k] for k in columns(grid_keys)}


def write_results(out_root: Path, rows: list[dict[str, Any]], grid_keys: list[str]) -> Path:
    """Write ``OUT/results.csv`` (atomically) of ``rows``."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns(grid_keys), lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    for row in rows:
        w.writerow(_flat(row, grid_keys))
    path = out_root / RESULTS
    atomic_write_text(path, buf.getvalue())
    return path


def read_results(out_root: Path) -> list[dict[str, Any]]:
    """The rows of ``OUT/results.csv`` as written (strings); none when there is no file."""
    path = out_root / RESULTS
    if not path.is_file():
        return []
    with open(path, encoding="utf-8", newline="") as f:
        return [dict(r) for r in csv.DictReader(f) if r.get("key")]


def _num(value: Any) -> float | None:
    if value is None or value == "":
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def error_of(row: dict[str, Any]) -> float | None:
    """The row's error: relations translation mean (m), else ATE RMSE (m); None if failed."""
    if row.get("status") != "ok":
        return None
    rel = _num(row.get("trans_mean_m"))
    return rel if rel is not None else _num(row.get("ate_rmse_m"))


def _setting(row: dict[str, Any], grid_keys: list[str]) -> tuple[str, ...]:
    flat = _flat(row, grid_keys)
    return (str(flat["estimator"]), str(flat["perturbation"]), *(str(flat[k]) for k in grid_keys))


def settings_table(rows: list[dict[str, Any]], grid_keys: list[str]) -> dict[tuple[str, ...], dict[str, Any]]:
    """Per setting (estimator, perturbation, grid values) and log: the worst error over seeds
    (None when a seed failed), the mean and the number of seeds."""
    errs: dict[tuple[str, ...], dict[str, list[float | None]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        errs[_setting(r, grid_keys)][str(r["log"])].append(error_of(r))
    out: dict[tuple[str, ...], dict[str, Any]] = {}
    for s, per_log in errs.items():
        out[s] = {}
        for log, vals in per_log.items():
            ok = [v for v in vals if v is not None]
            worst = max(ok) if ok and len(ok) == len(vals) else None
            out[s][log] = {"worst": worst, "mean": sum(ok) / len(ok) if ok else None, "n": len(vals)}
    return out


def _fmt(x: float | None) -> str:
    return "failed" if x is None else f"{x:.4f}"


def summary_markdown(rows: list[dict[str, Any]], grid_keys: list[str]) -> str:
    """summary.md: per log the best setting by worst case over seeds; overall the setting whose
    worst case relative to each log's best is lowest; the failures."""
    table = settings_table(rows, grid_keys)
    names = ["estimator", "perturbation", *grid_keys]
    logs = sorted({str(r["log"]) for r in rows})
    lines = [
        "# Sweep summary",
        "",
        f"{len(rows)} tasks, {sum(error_of(r) is None for r in rows)} failed.",
        "",
    ]
    lines += [
        "Error: mean relations translation error (m) where the log has relations, else ATE RMSE (m).",
        "",
    ]
    lines += ["## Best setting per log (lowest worst case over seeds)", ""]
    lines += ["| log | " + " | ".join(names) + " | worst (m) | mean (m) | seeds |"]
    lines += ["|" + "---|" * (len(names) + 4)]
    best: dict[str, float] = {}
    for log in logs:
        cands = [(v[log]["worst"], s) for s, v in table.items() if log in v and v[log]["worst"] is not None]
        if not cands:
            lines.append(f"| {log} | " + " | ".join("-" for _ in names) + " | failed | | |")
            continue
        worst, s = min(cands)
        best[log] = worst
        cell = table[s][log]
        lines.append(
            f"| {log} | " + " | ".join(s) + f" | {_fmt(worst)} | {_fmt(cell['mean'])} | {cell['n']} |"
        )
    lines += ["", "## Best setting overall", ""]
    lines += _overall(table, names, logs, best)
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        lines += ["", "## Failures", ""]
        lines += [f"- {r['log']} {r['estimator']} seed {r['seed']}: {r.get('error', '')}" for r in failed]
    return "\n".join(lines) + "\n"


def _overall(
    table: dict[tuple[str, ...], dict[str, Any]], names: list[str], logs: list[str], best: dict[str, float]
) -> list[str]:
    """The settings ranked by their worst ratio to each log's best (all logs, all seeds)."""
    ranked: list[tuple[float, tuple[str, ...]]] = []
    for s, per_log in table.items():
        ratios = [
            per_log[log]["worst"] / best[log] if best[log] > 0 else 1.0
            for log in logs
            if log in best and log in per_log and per_log[log]["worst"] is not None
        ]
        if len(ratios) == len(logs) and ratios:
            ranked.append((max(ratios), s))
    if not ranked:
        return ["No setting ran on every log without a failure."]
    ranked.sort()
    out = ["Worst ratio to each log's best error, over all logs and seeds (1.0: best everywhere).", ""]
    out += ["| " + " | ".join(names) + " | worst ratio |", "|" + "---|" * (len(names) + 1)]
    out += ["| " + " | ".join(s) + f" | {r:.3f} |" for r, s in ranked[:10]]
    return out


def _plot(out_root: Path, rows: list[dict[str, Any]], grid_keys: list[str], key: str) -> None:
    """error_vs_<key>.png: per log and estimator, the best worst-case error at each value of ``key``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = settings_table(rows, grid_keys)
    idx = 2 + grid_keys.index(key)
    lines: dict[tuple[str, str], dict[float, float]] = defaultdict(dict)
    for s, per_log in table.items():
        x = _num(s[idx])
        for log, cell in per_log.items():
            if x is None or cell["worst"] is None:
                continue
            cur = lines[(log, s[0])].get(x)
            lines[(log, s[0])][x] = cell["worst"] if cur is None else min(cur, cell["worst"])
    if not lines:
        return
    fig, ax = plt.subplots(figsize=(6, 4))
    for (log, est), pts in sorted(lines.items()):
        xs = sorted(pts)
        ax.plot(xs, [pts[v] for v in xs], marker="o", label=f"{log} ({est})")
    ax.set_xlabel(key)
    ax.set_ylabel("error, worst over seeds (m)")
    ax.legend(fontsize="small")
    fig.tight_layout()
    with atomic_path(out_root / f"error_vs_{key}.png") as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def write_outputs(out_root: Path, rows: list[dict[str, Any]], grid_keys: list[str]) -> None:
    """summary.md and the plots (numeric grid keys only)."""
    atomic_write_text(out_root / SUMMARY, summary_markdown(rows, grid_keys))
    for key in grid_keys:
        _plot(out_root, rows, grid_keys, key)
