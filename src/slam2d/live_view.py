"""The live view of ``slam2d run LOG --view``: a matplotlib window with the current map, the
trajectory and the latest scan, drawn in the run's own process between scans.

Drawing is throttled by wall time so the estimator is slowed by a bounded share: the next frame
is drawn no sooner than ``1 / fps`` seconds after the last and no sooner than the last drawing's
cost divided by ``draw_share``; the map (the estimator's ``snapshot()``, whose cost grows with the
map) is refreshed no more often than its cost divided by ``map_share`` allows. Between map
refreshes the trajectory grows from the estimator's per-scan poses. With no display (no
``DISPLAY``/``WAYLAND_DISPLAY``, or no interactive backend that starts) :func:`open_view` says so in
one line and the run goes on without the view. Coordinates: the map frame, metres, +y up.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from slam2d import geometry
from slam2d.estimator import Estimate
from slam2d.types import Frame

__all__ = ["LiveView", "open_view", "scan_points_world"]


def scan_points_world(frame: Frame, T_map_base: Any) -> Any:
    """The scan's valid returns ``(M, 2)`` in the map frame (m), with the base at ``T_map_base``."""
    s = frame.scan
    r = np.asarray(s.ranges, dtype=np.float64)
    ok = np.isfinite(r) & (r > s.range_min) & (r < s.range_max)
    a = np.asarray(s.angles, dtype=np.float64)[ok]
    pts = np.column_stack([r[ok] * np.cos(a), r[ok] * np.sin(a)])
    T_map_laser = geometry.compose(np.asarray(T_map_base, dtype=np.float64), s.T_robot_laser)
    return geometry.transform_points(T_map_laser, pts)


def open_view(say: Callable[[str], None], fps: float = 4.0) -> LiveView | None:
    """The live view, or None (after one line through ``say``) where no window can be opened."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        say("--view: no display (DISPLAY is not set): running without the live view")
        return None
    try:
        import matplotlib

        matplotlib.use("TkAgg", force=True)
        import matplotlib.pyplot as plt

        fig = plt.figure("slam2d", figsize=(7.0, 7.0))
        plt.show(block=False)
        fig.canvas.flush_events()
    except Exception as exc:  # no X server behind DISPLAY, no Tk: the run goes on
        why = " ".join(str(exc).split())
        where = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        say(f"--view: cannot open a window on display {where} ({why}): running without the live view")
        return None
    return LiveView(fig, fps)


class LiveView:
    """The window's figure and what it shows; call :meth:`update` after every scan."""

    def __init__(self, fig: Any, fps: float = 4.0, draw_share: float = 0.03, map_share: float = 0.03) -> None:
        self.fig = fig
        self.ax = fig.add_subplot(1, 1, 1)
        self.ax.set_aspect("equal")
        self.ax.set_xlabel("x (m)")
        self.ax.set_ylabel("y (m)")
        self.min_dt, self.draw_share, self.map_share = 1.0 / fps, draw_share, map_share
        self.poses: list[Any] = []
        self.base: Any = np.zeros((0, 3))  # the trajectory of the last map snapshot
        self.next_draw = 0.0
        self.next_map = 0.0
        self.image: Any = None
        (self.path_line,) = self.ax.plot([], [], "-", color="red", lw=1.0)
        (self.scan_dots,) = self.ax.plot([], [], ".", color="tab:green", ms=2.0)
        self.frames_drawn = 0
        self.maps_drawn = 0

    def update(self, frame: Frame, est: Estimate, estimator: Any = None) -> None:
        """Take the scan's pose; draw when the throttle allows (see the module doc)."""
        self.poses.append(est.pose)
        now = time.perf_counter()
        if now < self.next_draw:
            return
        if estimator is not None and now >= self.next_map:
            self._refresh_map(estimator)
        started = time.perf_counter()
        self._draw(frame, est)
        done = time.perf_counter()
        self.next_draw = done + max(self.min_dt, (done - started) / self.draw_share)

    def _refresh_map(self, estimator: Any) -> None:
        from slam2d.report_html import map_rgb, pool_map

        started = time.perf_counter()
        try:
            snap = estimator.snapshot()
        except Exception:  # an estimator with nothing to show yet
            self.next_map = time.perf_counter() + 1.0
            return
        from slam2d.maps.grid import to_three_state

        spec = snap.grid.spec
        pooled, b = pool_map(to_three_state(snap.grid.probability_with_unknown()))
        rgb = map_rgb(pooled)
        x0, y0, size = spec.origin_x, spec.origin_y, b * spec.resolution
        extent = (x0, x0 + pooled.shape[1] * size, y0, y0 + pooled.shape[0] * size)
        if self.image is None:
            self.image = self.ax.imshow(rgb, origin="lower", extent=extent, interpolation="nearest", zorder=0)
        else:
            self.image.set_data(rgb)
            self.image.set_extent(extent)
        self.base = snap.trajectory.poses
        self.poses = []
        self.maps_drawn += 1
        self.next_map = time.perf_counter() + (time.perf_counter() - started) / self.map_share

    def _draw(self, frame: Frame, est: Estimate) -> None:
        recent = np.asarray(self.poses, dtype=np.float64).reshape(-1, 3)
        path = np.vstack([self.base, recent]) if len(self.base) else recent
        self.path_line.set_data(path[:, 0], path[:, 1])
        pts = scan_points_world(frame, est.pose)
        self.scan_dots.set_data(pts[:, 0], pts[:, 1])
        xy = np.vstack([path[:, :2], pts]) if len(pts) else path[:, :2]
        if self.image is not None:
            x0, x1, y0, y1 = self.image.get_extent()
            xy = np.vstack([xy, [[x0, y0], [x1, y1]]])
        if len(xy):
            lo, hi = xy.min(axis=0) - 1.0, xy.max(axis=0) + 1.0
            self.ax.set_xlim(lo[0], hi[0])
            self.ax.set_ylim(lo[1], hi[1])
        self.ax.set_title(f"scan {frame.index}  t = {frame.stamp:.1f} s")
        self.fig.canvas.draw_idle()
        self.fig.canvas.flush_events()
        self.frames_drawn += 1

    def close(self) -> dict[str, int]:
        """Close the window; returns how many frames and maps were drawn."""
        import matplotlib.pyplot as plt

        plt.close(self.fig)
        return {"frames_drawn": self.frames_drawn, "maps_drawn": self.maps_drawn}
