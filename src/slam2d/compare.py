"""``slam2d compare DIR_A DIR_B ...``: several runs of one log in one self-contained page (their
trajectories on the first run's map, their errors against the reference over time and as
histograms, a table of their metrics and times), for choosing an estimator or a setting.

Runs of different logs are compared all the same, with a warning naming them (their
trajectories share no frame and their errors no reference).
"""

from __future__ import annotations

import html
import os
from pathlib import Path
from typing import Any

import numpy as np

from slam2d.errors import InputError, Slam2dError
from slam2d.io.atomic import atomic_write_text
from slam2d.report_html import (
    PAGE_CSS,
    RunView,
    draw_map,
    figure_png,
    img_tag,
    new_figure,
    read_view,
    reference_errors,
)

__all__ = ["compare_runs"]

_COLOURS = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink"]


def _label(view: RunView) -> str:
    est = str(getattr(view.folder.config, "estimator", "?"))
    return f"{view.folder.path.name} ({est})"


def log_warnings(views: list[RunView]) -> list[str]:
    """One line per run whose log differs from the first run's (by path and scan count)."""

    def key(v: RunView) -> tuple[str, Any]:
        r = v.report
        return (str(r.get("log_path") or r.get("log") or "?"), r.get("scans_in_log"))

    first = key(views[0])
    return [
        f"{v.folder.path} is a run of {key(v)[0]}, not of {first[0]} ({views[0].folder.path}): "
        "its trajectory and errors are not comparable"
        for v in views[1:]
        if key(v) != first
    ]


def _metric_row(view: RunView) -> list[str]:
    r = view.report
    m = r.get("metrics") or {}
    rel = m.get("relations") or {}
    ate = (m.get("ate") or {}).get("trans_rmse_m")
    wall = r.get("wall_time_s")
    return [
        _label(view),
        str(r.get("status", "?")),
        str(r.get("processed_scans", "?")),
        f"{rel['trans_mean_m']:.4f} / {rel['rot_mean_deg']:.3f}" if rel else "-",
        f"{ate:.4f}" if isinstance(ate, int | float) else "-",
        f"{wall:.1f}" if isinstance(wall, int | float) else "-",
        f"{r.get('scans_per_s', float('nan')):.1f}" if isinstance(r.get("scans_per_s"), int | float) else "-",
    ]


def _trajectories(views: list[RunView]) -> str:
    fig, ax = new_figure(8.0, 8.0)
    first = views[0]
    if first.state is not None and first.spec is not None:
        draw_map(ax, first.state, first.spec)
    for k, v in enumerate(views):
        p = v.folder.trajectory.poses
        ax.plot(p[:, 0], p[:, 1], "-", lw=1.0, color=_COLOURS[k % len(_COLOURS)], label=_label(v))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=8)
    return figure_png(fig)


def _errors(views: list[RunView]) -> tuple[str, str] | None:
    found = []
    for k, v in enumerate(views):
        try:
            e = reference_errors(v)
        except (Slam2dError, KeyError):
            e = None
        if e is not None:
            found.append((k, v, e))
    if not found:
        return None
    fig, ax = new_figure(8.0, 3.0)
    for k, v, e in found:
        ax.plot(e["t"], e["e"], ".", ms=2.0, color=_COLOURS[k % len(_COLOURS)], label=_label(v))
    ax.set_xlabel("time since the first scan (s)")
    ax.set_ylabel("error (m)")
    ax.legend(fontsize=8)
    over_time = figure_png(fig)
    fig, ax = new_figure(8.0, 3.0)
    top = max(float(np.max(e["e"])) for _, _, e in found if len(e["e"])) if found else 1.0
    bins = np.linspace(0.0, top, 60)
    for k, v, e in found:
        ax.hist(e["e"], bins=bins, histtype="step", color=_COLOURS[k % len(_COLOURS)], label=_label(v))
    ax.set_xlabel("error (m): relations translational error or aligned ATE")
    ax.set_ylabel("count")
    ax.legend(fontsize=8)
    return over_time, figure_png(fig)


def compare_runs(
    run_dirs: list[Path], out: str | os.PathLike[str] = "compare.html"
) -> tuple[Path, list[str]]:
    """Write the comparison page of ``run_dirs`` to ``out``; returns its path and the warnings
    (runs of other logs than the first's). :class:`InputError` names a folder that is not a run."""
    if len(run_dirs) < 2:
        raise InputError("compare", "give at least two run folders")
    views = [read_view(d) for d in run_dirs]
    warnings = log_warnings(views)
    head = ["run", "status", "scans", "relations error (m / deg)", "ATE RMSE (m)", "wall time (s)", "scans/s"]
    rows = [_metric_row(v) for v in views]
    table = "<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"
    table += "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    table += "</table>"
    parts = [f"<h1>slam2d compare: {len(views)} runs</h1>"]
    parts += [f'<p class="note">warning: {html.escape(w)}</p>' for w in warnings]
    parts += [table, "<h2>Trajectories</h2>", img_tag(_trajectories(views), "trajectories")]
    errs = _errors(views)
    if errs is not None:
        parts += [
            "<h2>Error against the reference</h2>",
            img_tag(errs[0], "errors"),
            img_tag(errs[1], "histograms"),
        ]
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>slam2d compare</title>'
        f"<style>{PAGE_CSS}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n"
    )
    target = Path(out)
    atomic_write_text(target, page)
    return target, warnings
