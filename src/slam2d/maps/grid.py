"""Grid geometry: cell size, origin and shape, world <-> cell conversion, growth.

Convention: a grid array is indexed ``array[iy, ix]``; cell ``(ix, iy)`` covers
``[origin_x + ix*res, origin_x + (ix+1)*res) x [origin_y + iy*res, origin_y + (iy+1)*res)`` in
world metres, so row 0 is the lowest y (image writers flip it so that +y points up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slam2d.errors import MapError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_CELLS = 100_000_000
"""Default bound on the cells of one grid (``grid.max_cells``): 400 MB of float32 log-odds."""


def check_extent(
    xmin: float, xmax: float, ymin: float, ymax: float, resolution: float, max_cells: int
) -> None:
    """Raise :class:`MapError` when a grid of ``resolution`` m over the box (m, world frame)
    would hold more than ``max_cells`` cells, naming the size and the likely causes."""
    span = np.array([xmax - xmin, ymax - ymin], dtype=np.float64)
    if not np.all(np.isfinite(span)):
        raise MapError(f"the map would cover a non-finite extent ({xmin}..{xmax}, {ymin}..{ymax} m)")
    cells = float(np.prod(span / resolution + 1.0))
    if cells > max_cells:
        raise MapError(
            f"the map would be {span[0]:.0f} x {span[1]:.0f} m at {resolution} m cells ({cells:.3g} cells, "
            f"more than grid.max_cells = {max_cells}): grid.resolution too fine, or poses or ranges far "
            "apart (an odometry jump?)"
        )


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a 2D grid.

    Attributes:
        resolution: cell size in metres.
        origin_x, origin_y: world coordinates (m) of the lower-left corner of cell (0, 0).
        width, height: number of cells along x (columns) and y (rows).
    """

    resolution: float
    origin_x: float
    origin_y: float
    width: int
    height: int

    @classmethod
    def around(cls, points: ArrayLike, resolution: float, margin: float) -> GridSpec:
        """The grid of ``resolution`` m cells aligned to multiples of ``resolution`` whose edges
        lie ``margin`` m beyond the points ``(N, 2)`` (m), with one spare cell each way."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        lo = pts.min(axis=0) - margin
        hi = pts.max(axis=0) + margin
        ox = float(np.floor(lo[0] / resolution) * resolution)
        oy = float(np.floor(lo[1] / resolution) * resolution)
        w = int(np.ceil((hi[0] - ox) / resolution)) + 1
        h = int(np.ceil((hi[1] - oy) / resolution)) + 1
        return cls(float(resolution), ox, oy, w, h)

    @property
    def shape(self) -> tuple[int, int]:
        """Array shape ``(height, width)``."""
        return (self.height, self.width)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` in metres."""
        return (
            self.origin_x,
            self.origin_x + self.width * self.resolution,
            self.origin_y,
            self.origin_y + self.height * self.resolution,
        )

    def world_to_cell(self, points: ArrayLike) -> IntArray:
        """``(N, 2)`` world points (m) -> ``(N, 2)`` integer cells ``(ix, iy)`` (may be outside)."""
        p = np.asarray(points, dtype=np.float64)
        ix = np.floor((p[..., 0] - self.origin_x) / self.resolution).astype(np.int64)
        iy = np.floor((p[..., 1] - self.origin_y) / self.resolution).astype(np.int64)
        return np.stack([ix, iy], axis=-1)

    def cell_to_world(self, cells: ArrayLike) -> FloatArray:
        """``(N, 2)`` cells ``(ix, iy)`` -> ``(N, 2)`` world coordinates of the cell centres (m)."""
        c = np.asarray(cells, dtype=np.float64)
        x = self.origin_x + (c[..., 0] + 0.5) * self.resolution
        y = self.origin_y + (c[..., 1] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def contains(self, cells: ArrayLike) -> NDArray[np.bool_]:
        """Mask of the ``(N, 2)`` cells that lie inside the grid."""
        c = np.asarray(cells)
        return (c[..., 0] >= 0) & (c[..., 0] < self.width) & (c[..., 1] >= 0) & (c[..., 1] < self.height)

    def covering(
        self, xmin: float, xmax: float, ymin: float, ymax: float, chunk: int = 1, max_cells: int = MAX_CELLS
    ) -> GridSpec:
        """The smallest grid on the same lattice that covers this one and the given box.

        The lattice (resolution and cell boundaries) is kept, so existing cells map onto whole
        cells of the new grid; the size grows in multiples of ``chunk`` cells on each side. A grid
        of more than ``max_cells`` cells raises :class:`MapError` (``grid.max_cells``).
        """
        r = self.resolution
        check_extent(
            min(xmin, self.origin_x),
            max(xmax, self.origin_x + self.width * r),
            min(ymin, self.origin_y),
            max(ymax, self.origin_y + self.height * r),
            r,
            max_cells,
        )
        lo = self.world_to_cell(np.array([xmin, ymin]))
        hi = self.world_to_cell(np.array([xmax, ymax]))
        need_left = max(0, -int(lo[0]))
        need_down = max(0, -int(lo[1]))
        need_right = max(0, int(hi[0]) - (self.width - 1))
        need_up = max(0, int(hi[1]) - (self.height - 1))

        def up(n: int) -> int:
            return 0 if n == 0 else int(np.ceil(n / chunk)) * chunk

        left, right, down, top = up(need_left), up(need_right), up(need_down), up(need_up)
        return GridSpec(
            resolution=r,
            origin_x=self.origin_x - left * r,
            origin_y=self.origin_y - down * r,
            width=self.width + left + right,
            height=self.height + down + top,
        )

    def offset_in(self, other: GridSpec) -> tuple[int, int]:
        """Cell offset ``(dx, dy)`` of this grid's cell (0, 0) inside ``other`` (same lattice)."""
        dx = int(round((self.origin_x - other.origin_x) / self.resolution))
        dy = int(round((self.origin_y - other.origin_y) / self.resolution))
        return dx, dy


def grid_around(points: ArrayLike, resolution: float, margin: float = 0.0) -> GridSpec:
    """The grid on the lattice of multiples of ``resolution`` that covers ``(N, 2)`` points (m) plus
    ``margin`` metres on every side."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] == 0:
        raise ValueError("grid_around needs at least one point")
    lo = np.floor((p.min(axis=0) - margin) / resolution).astype(np.int64)
    hi = np.floor((p.max(axis=0) + margin) / resolution).astype(np.int64)
    w, h = (hi - lo + 1).tolist()
    check_extent(0.0, (w - 1) * resolution, 0.0, (h - 1) * resolution, resolution, MAX_CELLS)
    return GridSpec(resolution, float(lo[0] * resolution), float(lo[1] * resolution), int(w), int(h))


def grow_to_cover(
    spec: GridSpec,
    layers: list[NDArray[np.generic]],
    points: ArrayLike,
    margin: float,
    chunk: int,
    max_cells: int = MAX_CELLS,
) -> tuple[GridSpec, list[NDArray[np.generic]]]:
    """Grow ``spec`` (in blocks of ``chunk`` cells) and the ``(H, W)`` arrays ``layers`` on it so that
    ``(N, 2)`` world points (m) plus ``margin`` lie inside; new cells are zero. Returns the (possibly
    unchanged) spec and layers."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] == 0:
        return spec, layers
    xmin, ymin = p.min(axis=0) - margin
    xmax, ymax = p.max(axis=0) + margin
    corners = np.array([[xmin, ymin], [xmax, ymax]])
    if bool(np.all(spec.contains(spec.world_to_cell(corners)))):
        return spec, layers
    new = spec.covering(float(xmin), float(xmax), float(ymin), float(ymax), chunk, max_cells)
    dx, dy = spec.offset_in(new)
    out = []
    for a in layers:
        g = np.zeros(new.shape, dtype=a.dtype)
        g[dy : dy + spec.height, dx : dx + spec.width] = a
        out.append(g)
    return new, out


def to_three_state(
    prob: ArrayLike, occupied_thresh: float = 0.65, free_thresh: float = 0.196
) -> NDArray[np.int8]:
    """Classify probabilities: ``> occupied_thresh`` -> 1, ``< free_thresh`` -> 0, else/NaN -> -1.

    Integer input is taken to be three-state already and is returned as int8 (clipped to -1..1).
    """
    a = np.asarray(prob)
    if np.issubdtype(a.dtype, np.integer) or a.dtype == np.bool_:
        return np.clip(a.astype(np.int64), -1, 1).astype(np.int8)
    p = a.astype(np.float64)
    out = np.full(p.shape, -1, dtype=np.int8)
    with np.errstate(invalid="ignore"):
        out[p > occupied_thresh] = 1
        out[p < free_thresh] = 0
    return out
