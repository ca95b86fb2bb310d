"""Map settings shared by every estimator: the log-odds grid and the other map representations."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from slam2d.config.base import Section


class GridConfig(Section):
    """Log-odds occupancy grid. Units: metres, log-odds."""

    resolution: float = Field(0.05, gt=0.0, le=10.0, description="cell size in metres")
    l_occ: float = Field(0.85, gt=0.0, description="log-odds added to a cell a beam ends in")
    l_free: float = Field(-0.4, lt=0.0, description="log-odds added to cells a beam passes through")
    l_min: float = Field(-5.0, lt=0.0, description="lower clamp of the log-odds")
    l_max: float = Field(5.0, gt=0.0, description="upper clamp of the log-odds")
    chunk_cells: int = Field(64, ge=8, le=4096, description="the grid grows in blocks of this many cells")
    max_cells: int = Field(
        100_000_000,
        ge=10_000,
        description="a map may hold at most this many cells (400 MB of float32); beyond it the run "
        "stops with an error naming the extent",
    )
    score_radius_cells: int = Field(
        2, ge=0, le=8, description="reach of the smoothed evidence used for scan scoring, in cells"
    )
    score_sigma_cells: float = Field(
        1.0, gt=0.0, description="width of the smoothing of the scan-scoring evidence, in cells"
    )


class MapsConfig(Section):
    """Map representations beside the log-odds grid: a truncated signed distance field (TSDF,
    Curless and Levoy 1996), a MAP occupancy grid with a forward sensor model (Thrun 2003) and a
    hit/miss counting map.

    ``map_type: tsdf``: the rbpf's particles carry TSDF maps, which it integrates, scores and
    matches scans against (map.* and map_tsdf.* are the best particle's TSDF); the other
    estimators also build a TSDF from their final trajectory (written as map_tsdf.*) while their
    scan matching and map.* stay on the occupancy grid.
    The ``map_*`` fields are the forward sensor model of the MAP grid (ranges in metres).
    """

    map_type: Literal["occupancy", "tsdf"] = Field(
        "occupancy",
        description="occupancy: the log-odds map only; tsdf: the rbpf matches against per-particle TSDFs,"
        " the other estimators also build a TSDF from the trajectory",
    )
    tsdf_truncation: float = Field(0.1, gt=0.0, description="TSDF truncation distance t (m)")
    tsdf_max_weight: float = Field(
        1000.0, gt=0.0, description="cap on a TSDF cell's accumulated weight (observations)"
    )
    tsdf_min_weight: float = Field(
        1.0, gt=0.0, description="TSDF cells with less weight are unknown (no surface, no free space)"
    )
    map_sigma: float = Field(0.05, gt=0.0, description="MAP grid: std of a return around the expected range")
    map_w_hit: float = Field(0.8, gt=0.0, le=1.0, description="MAP grid: weight of the Gaussian hit term")
    map_w_short: float = Field(
        0.05, ge=0.0, le=1.0, description="MAP grid: weight of short (unexpected) returns"
    )
    map_lambda_short: float = Field(0.2, gt=0.0, description="MAP grid: decay (1/m) of short returns")
    map_w_rand: float = Field(0.1, gt=0.0, le=1.0, description="MAP grid: weight of uniform random returns")
    map_w_max: float = Field(
        0.05,
        gt=0.0,
        lt=1.0,
        description="MAP grid: probability of no return although an obstacle is in range",
    )
    map_prior: float = Field(0.3, gt=0.0, lt=1.0, description="MAP grid: prior occupancy p(m_i) (l0 = logit)")
    map_min_support: int = Field(
        2, ge=1, description="MAP grid: cells fewer beams depend on are reported unknown"
    )
    map_max_sweeps: int = Field(200, ge=1, le=1000, description="MAP grid: hill-climbing sweeps at most")
    map_max_incidences: int = Field(
        60_000_000,
        ge=1000,
        le=2_000_000_000,
        description="MAP grid: refuse more beam-cell incidences than this (memory)",
    )
    counts_threshold: float = Field(
        0.3, gt=0.0, lt=1.0, description="hit/miss map: a cell hit in this fraction of its visits is occupied"
    )
    keyframe_distance: float = Field(
        0.1, ge=0.0, description="remap uses a scan after the robot moved this far (m) since the last used"
    )
    keyframe_angle_deg: float = Field(5.0, ge=0.0, description="... or turned this much (deg)")
