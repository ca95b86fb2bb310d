"""``report.html`` of a run folder: one self-contained page (no network; every image inline as
base64 PNG) with the map and trajectory, odometry and loop closures, the error against the
reference over time and its histogram, per-phase timing, the reader notes, the resolved config
and the command line.

:func:`write_run_visuals` is called at the end of ``slam2d run`` (it also writes
``odometry.tum`` and, for the graph estimator, ``graph.json`` beside the other outputs, so that
``slam2d report DIR`` can rebuild the page from the folder alone); :func:`build_report` rebuilds
report.html from a run folder. Plots are matplotlib (Agg); units: metres, seconds, degrees where
labelled.
"""

from __future__ import annotations

import base64
import html
import io
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slam2d.errors import InputError, Slam2dError
from slam2d.io.atomic import atomic_write_text
from slam2d.io.maps import read_ros_map
from slam2d.io.run_output import RunFolder, read_run
from slam2d.io.trajectory import read_tum, write_tum
from slam2d.maps.grid import GridSpec
from slam2d.types import Trajectory

__all__ = ["build_report", "figure_png", "reference_errors", "render_page", "write_run_visuals"]

FloatArray = NDArray[np.float64]
REPORT_FILE = "report.html"
ODOMETRY_FILE = "odometry.tum"
GRAPH_FILE = "graph.json"

PAGE_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;max-width:1100px;color:#222}
h1{font-size:1.4em}h2{font-size:1.15em;border-bottom:1px solid #ccc;padding-bottom:.2em}
table{border-collapse:collapse}td,th{border:1px solid #ddd;padding:.2em .6em;text-align:left}
pre{background:#f6f6f6;padding:.6em;overflow:auto;max-height:30em;font-size:.85em}
img{max-width:100%}.note{color:#8a5a00}
"""


@dataclass
class RunView:
    """What the page shows of one run folder: its trajectory (map frame, base poses), the
    odometry (odometry frame; None if the folder has no odometry.tum), the map (three-state
    ``[iy, ix]``, row 0 at the lowest y) and its spec, the graph's node scans and loop pairs, and
    report.json."""

    folder: RunFolder
    odometry: Trajectory | None
    state: NDArray[np.int8] | None
    spec: GridSpec | None
    graph: dict[str, Any] | None

    @property
    def report(self) -> dict[str, Any]:
        return self.folder.report


def write_run_visuals(
    out_dir: str | os.PathLike[str],
    odometry: Trajectory | None,
    estimator: Any = None,
) -> Path:
    """At the end of a run: write ``odometry.tum`` (the raw odometry at the processed scans,
    odometry frame), ``graph.json`` (the graph estimator's node scans and loop edges) and
    ``report.html`` into the run folder ``out_dir``; all atomically. Returns report.html's path."""
    d = Path(out_dir)
    if odometry is not None and len(odometry) and (d / "trajectory.tum").is_file():
        odo = odometry_at(odometry, read_tum(d / "trajectory.tum"))
        if len(odo):
            write_tum(d / ODOMETRY_FILE, odo)
    view = getattr(estimator, "graph_view", None)
    if callable(view):
        atomic_write_text(d / GRAPH_FILE, json.dumps(view()) + "\n")
    return build_report(d)


def odometry_at(odometry: Trajectory, traj: Trajectory) -> Trajectory:
    """The odometry poses at the trajectory's stamps (those it has within 0.1 ms)."""
    if not len(traj):
        return Trajectory(np.zeros(0), np.zeros((0, 3)))
    idx = np.clip(np.searchsorted(odometry.stamps, traj.stamps), 0, len(odometry) - 1)
    left = np.clip(idx - 1, 0, len(odometry) - 1)
    pick = np.where(
        np.abs(odometry.stamps[left] - traj.stamps) <= np.abs(odometry.stamps[idx] - traj.stamps), left, idx
    )
    ok = np.abs(odometry.stamps[pick] - traj.stamps) <= 1e-4
    return Trajectory(odometry.stamps[pick[ok]], odometry.poses[pick[ok]])


def read_view(run_dir: str | os.PathLike[str]) -> RunView:
    """The run folder ``run_dir`` as the page needs it; :class:`InputError` naming the missing
    file when it is not a run folder."""
    folder = read_run(run_dir)
    d = folder.path
    odo = read_tum(d / ODOMETRY_FILE) if (d / ODOMETRY_FILE).is_file() else None
    state, spec = read_ros_map(d / "map.yaml") if (d / "map.yaml").is_file() else (None, None)
    graph = None
    if (d / GRAPH_FILE).is_file():
        try:
            graph = json.loads((d / GRAPH_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(d / GRAPH_FILE, f"not readable JSON: {exc}") from None
    return RunView(folder, odo, state, spec, graph)


def build_report(run_dir: str | os.PathLike[str], out: str | os.PathLike[str] | None = None) -> Path:
    """(Re)build ``report.html`` of the run folder ``run_dir`` (or write it to ``out``)."""
    view = read_view(run_dir)
    target = Path(out) if out is not None else view.folder.path / REPORT_FILE
    atomic_write_text(target, render_page(view))
    return target


# --- figures --------------------------------------------------------------------------------


def figure_png(fig: Any) -> str:
    """The matplotlib figure (a ``matplotlib.figure.Figure``) as a ``data:image/png;base64,...`` URI."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi, bbox_inches="tight")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def new_figure(w: float, h: float, dpi: int = 100) -> tuple[Any, Any]:
    """A figure of ``w`` x ``h`` inches outside pyplot (no window, any backend) and its axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=dpi)
    return fig, fig.add_subplot(1, 1, 1)


MAP_COLOURS = {-1: (205, 205, 205), 0: (254, 254, 254), 1: (0, 0, 0)}
"""RGB of unknown, free and occupied cells in the page's map image (the PGM's grey levels)."""


def map_rgb(state: NDArray[np.int8]) -> NDArray[np.uint8]:
    """A three-state map ``[iy, ix]`` (-1 unknown, 0 free, 1 occupied) as RGB ``(H, W, 3)``."""
    rgb = np.empty((*state.shape, 3), dtype=np.uint8)
    for v, c in MAP_COLOURS.items():
        rgb[state == v] = c
    return rgb


MAP_PIXELS = 1600
"""The map image of a figure is at most this many cells along its longer side (more than the
figure shows): a larger map is pooled first, so that drawing it does not cost matplotlib's
float RGBA copy of every cell (an 80 m-range keyframe log's map has 11 million cells: 470 MB)."""


def pool_map(state: NDArray[np.int8], most: int = MAP_PIXELS) -> tuple[NDArray[np.int8], int]:
    """``state`` ``[iy, ix]`` (-1 unknown, 0 free, 1 occupied) pooled over blocks of ``b x b``
    cells so that no side exceeds ``most``: a block is occupied if any of its cells is, else
    free if any is, else unknown (a wall one cell thick stays visible). Returns it and ``b``."""
    h, w = state.shape
    b = max(1, -(-max(h, w) // most))
    if b == 1:
        return state, 1
    ph, pw = -(-h // b) * b, -(-w // b) * b
    padded = np.full((ph, pw), -1, dtype=np.int8)
    padded[:h, :w] = state
    blocks = padded.reshape(ph // b, b, pw // b, b)
    pooled = np.where(
        (blocks == 1).any(axis=(1, 3)),
        np.int8(1),
        np.where((blocks == 0).any(axis=(1, 3)), np.int8(0), np.int8(-1)),
    ).astype(np.int8)
    return pooled, b


def draw_map(ax: Any, state: NDArray[np.int8], spec: GridSpec) -> None:
    """The map in world coordinates (m, +y up) on ``ax`` (pooled to :data:`MAP_PIXELS`)."""
    pooled, b = pool_map(state)
    x0, y0 = spec.origin_x, spec.origin_y
    size = b * spec.resolution
    extent = (x0, x0 + pooled.shape[1] * size, y0, y0 + pooled.shape[0] * size)
    ax.imshow(map_rgb(pooled), origin="lower", extent=extent, interpolation="nearest")


def map_figure(view: RunView) -> str:
    """Left: the map with the trajectory (red) and, for a graph run, the graph's nodes and
    loop-closure edges (blue). Right: the trajectory beside the raw odometry (grey, dashed; the
    odometry frame, which the estimators start in)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13.0, 6.5), dpi=100)
    ax, ax_odo = fig.subplots(1, 2)
    p = view.folder.trajectory.poses
    if view.state is not None and view.spec is not None:
        draw_map(ax, view.state, view.spec)
    _draw_graph(ax, view.graph, p)
    ax.plot(p[:, 0], p[:, 1], "-", color="red", lw=0.8, label="trajectory", zorder=3)
    if view.spec is not None:
        sp = view.spec
        ax.set_xlim(sp.origin_x, sp.origin_x + sp.width * sp.resolution)
        ax.set_ylim(sp.origin_y, sp.origin_y + sp.height * sp.resolution)
    ax.set_title("map, trajectory and loop closures")
    if view.odometry is not None:
        o = view.odometry.poses
        ax_odo.plot(o[:, 0], o[:, 1], "--", color="0.45", lw=0.8, label="odometry")
    ax_odo.plot(p[:, 0], p[:, 1], "-", color="red", lw=0.8, label="trajectory")
    ax_odo.set_title("trajectory and raw odometry")
    for a in (ax, ax_odo):
        a.set_aspect("equal")
        a.set_xlabel("x (m)")
        a.set_ylabel("y (m)")
        a.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return figure_png(fig)


def _draw_graph(ax: Any, graph: dict[str, Any] | None, poses: FloatArray) -> None:
    """Loop-closure edges between the nodes' origin poses (the poses of their first scans)."""
    if not graph:
        return
    scans = np.asarray(graph.get("node_scans") or [], dtype=np.int64)
    scans = scans[(scans >= 0) & (scans < len(poses))]
    if len(scans):
        ax.plot(
            poses[scans, 0], poses[scans, 1], ".", color="tab:blue", ms=1.5, label="graph nodes", zorder=2
        )
    loops = np.asarray(graph.get("loops") or [], dtype=np.int64).reshape(-1, 2)
    all_scans = np.asarray(graph.get("node_scans") or [], dtype=np.int64)
    ok = (loops < len(all_scans)).all(axis=1) if len(loops) else np.zeros(0, dtype=bool)
    loops = loops[ok]
    if len(loops):
        a, b = all_scans[loops[:, 0]], all_scans[loops[:, 1]]
        keep = (a < len(poses)) & (b < len(poses))
        xs = np.stack([poses[a[keep], 0], poses[b[keep], 0]])
        ys = np.stack([poses[a[keep], 1], poses[b[keep], 1]])
        ax.plot(xs, ys, "-", color="tab:blue", lw=0.4, alpha=0.35, zorder=2)
        ax.plot([], [], "-", color="tab:blue", lw=0.6, label=f"loop closures ({int(keep.sum())})")


def reference_errors(view: RunView) -> dict[str, Any] | None:
    """The error over time against the run's reference: per relation (its first stamp, s from
    the trajectory's start; translational error, m) or per pose (aligned ATE, m). None when the
    run had no reference or the file is gone."""
    refs = view.report.get("references") or {}
    traj = view.folder.trajectory
    if not len(traj):
        return None
    t0 = float(traj.stamps[0])
    rel_path, truth_path = refs.get("relations"), refs.get("truth")
    if rel_path and Path(rel_path).is_file():
        from slam2d.analysis.metrics import relations_error
        from slam2d.io.relations import read_relations

        rel = read_relations(rel_path)
        lo, hi = traj.stamps[0] - 1e-4, traj.stamps[-1] + 1e-4
        keep = (np.minimum(rel.t1, rel.t2) >= lo) & (np.maximum(rel.t1, rel.t2) <= hi)
        if keep.any():
            r = type(rel)(rel.t1[keep], rel.t2[keep], rel.delta[keep])
            err = relations_error(traj, r)
            t = np.asarray(r.t1, dtype=np.float64) - t0
            return {"kind": "relations", "t": t, "e": np.asarray(err.trans), "path": rel_path}
    if truth_path and Path(truth_path).is_file():
        from slam2d import geometry
        from slam2d.analysis.metrics import align_se2

        truth = read_tum(truth_path)
        ref = truth.at(traj.stamps)
        moved = geometry.compose(align_se2(traj.poses, ref), traj.poses)
        e = np.hypot(*(moved[:, :2] - ref[:, :2]).T)
        return {"kind": "ate", "t": traj.stamps - t0, "e": e, "path": truth_path}
    return None


def error_figures(errors: dict[str, Any]) -> tuple[str, str]:
    """The error over time (m against s) and its histogram."""
    what = "relations translational error" if errors["kind"] == "relations" else "ATE (aligned)"
    fig, ax = new_figure(8.0, 2.8)
    ax.plot(errors["t"], errors["e"], ".", ms=2.0, color="tab:red")
    ax.set_xlabel("time since the first scan (s)")
    ax.set_ylabel(f"{what} (m)")
    ax.grid(alpha=0.3)
    over_time = figure_png(fig)
    fig, ax = new_figure(8.0, 2.8)
    e = np.asarray(errors["e"], dtype=np.float64)
    top = float(np.percentile(e, 99)) if len(e) else 1.0
    ax.hist(np.minimum(e, top), bins=60, color="tab:red")
    ax.set_xlabel(f"{what} (m; the last bin holds the 1 % above {top:.3f} m)")
    ax.set_ylabel("count")
    return over_time, figure_png(fig)


def phase_rows(report: dict[str, Any]) -> list[tuple[str, float]]:
    """(phase, seconds) of report.json's ``phase_s``: the pipeline's, with the estimator's own
    phases (``estimator.*``) after them."""
    phases = report.get("phase_s") or {}
    rows = [(k, float(v)) for k, v in phases.items() if isinstance(v, int | float)]
    own = phases.get("estimator") or {}
    rows += [(f"estimator.{k}", float(v)) for k, v in own.items() if isinstance(v, int | float)]
    return rows


def phase_figure(rows: list[tuple[str, float]]) -> str:
    fig, ax = new_figure(8.0, 0.35 * len(rows) + 0.8)
    names = [r[0] for r in rows][::-1]
    ax.barh(names, [r[1] for r in rows][::-1], color="tab:gray")
    ax.set_xlabel("wall time (s)")
    return figure_png(fig)


# --- the page -------------------------------------------------------------------------------


def _table(rows: list[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def img_tag(uri: str, alt: str) -> str:
    return f'<img src="{uri}" alt="{html.escape(alt)}">'


def summary_rows(report: dict[str, Any]) -> list[tuple[str, str]]:
    """The run's headline figures: log, estimator, status, scans, wall time and the metrics."""
    rows = [
        ("log", str(report.get("log", "?"))),
        ("status", str(report.get("status", "?"))),
        ("scans processed", f"{report.get('processed_scans', '?')} of {report.get('scans_in_log', '?')}"),
    ]
    if isinstance(report.get("wall_time_s"), int | float):
        rows.append(
            ("wall time", f"{report['wall_time_s']:.1f} s ({report.get('scans_per_s', 0):.1f} scans/s)")
        )
    m = report.get("metrics") or {}
    if "relations" in m:
        r, o = m["relations"], m.get("relations_odometry") or {}
        rows.append(
            (
                "relations error",
                f"{r['trans_mean_m']:.4f} m / {r['rot_mean_deg']:.3f} deg over {r['n']} relations "
                f"(odometry {o.get('trans_mean_m', float('nan')):.3f} m / "
                f"{o.get('rot_mean_deg', float('nan')):.2f} deg)",
            )
        )
    if "ate" in m:
        odo = (m.get("ate_odometry") or {}).get("trans_rmse_m", float("nan"))
        rows.append(("ATE RMSE", f"{m['ate']['trans_rmse_m']:.4f} m (odometry {odo:.3f} m)"))
    stats = report.get("estimator_stats") or {}
    if "loop_closures" in stats:
        rows.append(("loop closures", str(stats["loop_closures"])))
    return rows


def render_page(view: RunView) -> str:
    """The whole page as one HTML string: no external reference (images are data URIs)."""
    rep = view.report
    cfg_path = view.folder.path / "config.yaml"
    estimator = str(getattr(view.folder.config, "estimator", "?"))
    parts = [
        f"<h1>slam2d run: {html.escape(Path(str(rep.get('log', view.folder.path))).name)} ({estimator})</h1>",
        _table(summary_rows(rep)),
        "<h2>Map and trajectory</h2>",
        img_tag(map_figure(view), "map and trajectory"),
    ]
    try:
        errors = reference_errors(view)
    except Slam2dError as exc:
        errors = None
        parts.append(f'<p class="note">no error plot: {html.escape(str(exc))}</p>')
    if errors is not None:
        over_time, hist = error_figures(errors)
        parts += [
            f"<h2>Error against {html.escape(str(errors['path']))}</h2>",
            img_tag(over_time, "error over time"),
            img_tag(hist, "error histogram"),
        ]
    rows = phase_rows(rep)
    if rows:
        parts += ["<h2>Time per phase</h2>", img_tag(phase_figure(rows), "time per phase")]
        parts.append(_table([(k, f"{v:.3f} s") for k, v in rows]))
    notes = [str(n) for n in rep.get("reader_notes") or []]
    parts.append("<h2>Reader notes</h2>")
    parts.append(
        "<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes) + "</ul>" if notes else "<p>none</p>"
    )
    parts.append("<h2>Command line</h2>")
    parts.append(f"<pre>{html.escape(str(rep.get('command_line', 'not recorded')))}</pre>")
    parts.append("<h2>Resolved configuration (config.yaml)</h2>")
    cfg_text = cfg_path.read_text(encoding="utf-8") if cfg_path.is_file() else ""
    parts.append(f"<pre>{html.escape(cfg_text)}</pre>")
    title = html.escape(f"slam2d report {view.folder.path.name}")
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{title}</title>'
        f"<style>{PAGE_CSS}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n"
    )
