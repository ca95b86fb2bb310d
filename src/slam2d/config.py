"""Configuration: one pydantic model per component, :class:`SlamConfig` at the root.

Every value has a default that works on any log; ``slam2d config`` prints them all as YAML,
``--config FILE`` loads a (partial) YAML file over the defaults and ``--set key=value`` overrides
single dotted fields, e.g. ``--set pf.n_particles=100``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from slam2d.errors import ConfigError


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class GridConfig(_Model):
    """Log-odds occupancy grid. Units: metres, log-odds."""

    resolution: float = Field(0.05, gt=0.0, le=10.0, description="cell size in metres")
    l_occ: float = Field(0.85, gt=0.0, description="log-odds added to a cell a beam ends in")
    l_free: float = Field(-0.4, lt=0.0, description="log-odds added to cells a beam passes through")
    l_min: float = Field(-5.0, lt=0.0, description="lower clamp of the log-odds")
    l_max: float = Field(5.0, gt=0.0, description="upper clamp of the log-odds")
    chunk_cells: int = Field(64, ge=8, le=4096, description="the grid grows in blocks of this many cells")
    score_radius_cells: int = Field(
        2, ge=0, le=8, description="reach of the smoothed evidence used for scan scoring, in cells"
    )
    score_sigma_cells: float = Field(
        1.0, gt=0.0, description="width of the smoothing of the scan-scoring evidence, in cells"
    )


class LaserConfig(_Model):
    """Beam preprocessing applied to every scan before estimation."""

    min_range: float = Field(0.05, ge=0.0, description="beams shorter than this (m) are ignored")
    max_range: float | None = Field(
        None, gt=0.0, description="cap on usable range in metres (None: the sensor's own maximum)"
    )
    free_max_range: bool = Field(
        False, description="clear free space along max-range (no-return) beams, without an occupied end"
    )
    free_range_cap: float = Field(
        15.0, gt=0.0, description="how far (m) free space is cleared along a no-return beam"
    )


class MotionConfig(_Model):
    """Odometry sample motion model (Thrun et al., Probabilistic Robotics, Table 5.6).

    alpha1: rotation noise from rotation, alpha2: rotation noise from translation (rad/m),
    alpha3: translation noise from translation, alpha4: translation noise from rotation (m/rad).
    """

    alpha1: float = Field(0.2, ge=0.0)
    alpha2: float = Field(0.005, ge=0.0)
    alpha3: float = Field(0.01, ge=0.0)
    alpha4: float = Field(0.005, ge=0.0)
    min_std_xy: float = Field(0.002, ge=0.0, description="floor on the translational noise (m) per step")
    min_std_theta: float = Field(0.001, ge=0.0, description="floor on the rotational noise (rad) per step")

    @property
    def alphas(self) -> tuple[float, float, float, float]:
        return (self.alpha1, self.alpha2, self.alpha3, self.alpha4)


class PFConfig(_Model):
    """Particle-filter SLAM with map-correlation weights (seeds 001/002)."""

    n_particles: int = Field(30, ge=1, le=100000)
    resampler: Literal["stratified", "systematic", "multinomial"] = "stratified"
    neff_threshold: float = Field(0.5, gt=0.0, le=1.0, description="resample when N_eff < neff_threshold * N")
    predict_update_ratio: int = Field(
        1, ge=1, description="prediction steps per measurement update (seed 002's 'ratio')"
    )
    search_xy_cells: int = Field(3, ge=0, le=50, description="half-width of the x/y search window, cells")
    search_yaw_deg: float = Field(3.0, ge=0.0, le=45.0, description="half-width of the yaw search, degrees")
    search_yaw_step_deg: float = Field(0.5, gt=0.0, le=10.0, description="yaw search step, degrees")
    prior_xy: float = Field(
        0.03,
        gt=0.0,
        description="floor (m) of the std of the prior on a particle's search displacement; "
        "the motion model's spread for the step is added in quadrature",
    )
    prior_yaw_deg: float = Field(
        1.0, gt=0.0, description="floor (deg) of the std of the prior on a particle's search rotation"
    )
    refine: bool = Field(True, description="refine each particle's best window pose to sub-cell accuracy")
    refine_prior: bool = Field(
        True,
        description="keep the search's motion prior in the sub-cell refinement (MAP polish); without "
        "it the polish slides along corridors towards the mapped frontier (issue 12, docs/pf_slam.md)",
    )
    refine_prior_yaw: bool = Field(
        False,
        description="with refine_prior: the polish keeps the yaw prior too (False: x/y prior only; the "
        "yaw prior held Intel's rotations: 0.165 -> 0.36 m)",
    )
    refine_prior_ratio: float = Field(
        0.1,
        ge=0.0,
        le=1.0,
        description="with refine_prior: the polish's x/y prior acts only along directions whose scan "
        "information is below this fraction of the strongest direction's (a corridor's axis; "
        "1: along every direction)",
    )
    temperature: float = Field(
        10.0, gt=0.0, description="softmax temperature on the correlation, in units of beams"
    )
    recovery_ratio: float = Field(
        0.6,
        ge=0.0,
        le=1.0,
        description="a best correlation below this fraction of the recent ones triggers a wide search",
    )
    recovery_xy: float = Field(0.5, ge=0.0, description="half-width (m) of the wide recovery search")
    recovery_yaw_deg: float = Field(30.0, ge=0.0, le=180.0, description="half-width of its yaw search, deg")
    accept_ratio: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="scans whose best correlation stays below this fraction of the recent ones "
        "are not written into the map",
    )
    max_beams: int = Field(180, ge=4, description="beams used for the correlation (evenly subsampled)")
    min_valid_beams: int = Field(
        10, ge=1, description="scans with fewer valid beams are predicted only, not matched"
    )

    @model_validator(mode="after")
    def _check(self) -> PFConfig:
        if self.search_yaw_deg > 0 and self.search_yaw_step_deg > 2 * self.search_yaw_deg + 1e-12:
            raise ValueError("search_yaw_step_deg must not exceed twice search_yaw_deg")
        return self


class RBPFConfig(_Model):
    """GMapping-class Rao-Blackwellized particle filter (seed 003, Grisetti et al. 2007)."""

    n_particles: int = Field(30, ge=1, le=10000)
    motion_model: Literal["thrun", "gmapping"] = Field(
        "thrun", description="odometry sample motion model: alpha1-alpha4 (motion.*) or srr/srt/str/stt"
    )
    srr: float = Field(0.1, ge=0.0, description="GMapping model: translation noise from translation")
    srt: float = Field(0.2, ge=0.0, description="GMapping model: rotation noise from translation")
    str_: float = Field(
        0.1, ge=0.0, description="GMapping model (its 'str'): translation noise from rotation"
    )
    stt: float = Field(0.2, ge=0.0, description="GMapping model: rotation noise from rotation")
    linear_update: float = Field(0.5, ge=0.0, description="process a scan after moving this far (m)")
    angular_update: float = Field(0.25, ge=0.0, description="... or after turning this much (rad)")
    neff_threshold: float = Field(0.5, gt=0.0, le=1.0, description="resample when N_eff < this * N")
    resampler: Literal["stratified", "systematic", "multinomial"] = "systematic"
    sigma: float = Field(0.05, gt=0.0, description="end-point likelihood std (m)")
    gain: float = Field(1.0, gt=0.0, description="scale on the scan log-likelihood (beams are correlated)")
    weight_gain: float = Field(
        1.0,
        gt=0.0,
        description="scale on each processed scan's log weight factor only (the proposal keeps gain): "
        "flatter weights resample less often and keep more ancestries through a loop, as GMapping's "
        "1 / (obsSigmaGain * N) weight normalisation does",
    )
    occ_threshold: float = Field(0.0, description="log-odds above which a cell counts as occupied")
    linear_step: float = Field(0.05, gt=0.0, description="hill-climbing initial x/y step (m)")
    angular_step: float = Field(0.05, gt=0.0, description="hill-climbing initial yaw step (rad)")
    refinements: int = Field(5, ge=1, le=20, description="hill-climbing step halvings")
    max_beams: int = Field(180, ge=4, description="beams used for matching (evenly subsampled)")
    min_match_fraction: float = Field(
        0.3, ge=0.0, le=1.0, description="below this fraction of matched beams the motion model is used"
    )
    min_std_xy: float = Field(0.01, gt=0.0, description="floor of the proposal's x/y std (m)")
    min_std_theta: float = Field(0.002, gt=0.0, description="floor of the proposal's yaw std (rad)")
    proposal_floor: float = Field(
        0.01,
        gt=0.0,
        description="covariance added to each particle's fitted proposal before sampling, as a "
        "fraction of diag(min_std_xy, min_std_xy, min_std_theta)^2 (1: those stds)",
    )
    deskew: bool = Field(True, description="undo motion distortion when scans carry per-beam times")
    relocalize: bool = Field(
        True, description="polish every scan's output pose against the final (best particle's) map"
    )
    tsdf_project_normals: bool = Field(
        False,
        description="with maps.map_type=tsdf: project the particles' TSDF distances onto the scan normals"
        " (Cartographer's project_sdf_distance_to_scan_normal)",
    )
    tsdf_free_space: bool = Field(
        True,
        description="with maps.map_type=tsdf: also update the cells in front of each return's band"
        " as free (+1)"
        " (Cartographer's update_free_space)",
    )


class GraphConfig(_Model):
    """Graph SLAM from local maps registered by Kd-ICP (seed 004). Distances in metres."""

    node_distance: float = Field(0.25, gt=0.0, description="start a new local map after moving this far (m)")
    node_angle_deg: float = Field(10.0, gt=0.0, description="... or after turning this much (deg)")
    cell_size: float = Field(0.05, gt=0.0, description="hash-table cell of the local maps (m)")
    map_radius: float = Field(
        20.0,
        gt=0.0,
        description="a local map keeps cells this close to its origin (m); farther returns are not tracked",
    )
    min_hits: int = Field(1, ge=1, description="cells hit fewer times are left out of a local map's cloud")
    register_radius: float = Field(
        2.0, gt=0.0, description="a new local map is registered against stored ones this close (m)"
    )
    max_neighbours: int = Field(4, ge=1, description="at most this many recent maps to register against")
    track_radius: float = Field(
        4.0, gt=0.0, description="scans are tracked against recent maps this close (m)"
    )
    track_maps: int = Field(20, ge=1, description="... at most this many of them, nearest first")
    track_gap: int = Field(60, ge=1, description="... made within this many nodes")
    track_distance: float = Field(0.3, gt=0.0, description="ICP pair distance for scan tracking (m)")
    track_cell: float = Field(0.05, gt=0.0, description="scan points are fused to one per cell this size (m)")
    track_point_std: float = Field(
        0.05,
        ge=0.0,
        description="scan tracking weighs the odometry's prediction (motion.* noise) against the scan "
        "as if each scan point had this residual std (m); it holds what the scan does not constrain, "
        "e.g. a corridor's axis. 0 turns the motion prior off",
    )
    track_prior_min_std_xy: float = Field(
        0.05, gt=0.0, description="floor of the prediction's x/y std in that prior (m): odometry glitches"
    )
    track_prior_min_std_deg: float = Field(2.0, gt=0.0, description="... and of its yaw std (deg)")
    track_prior_ratio: float = Field(
        0.1,
        ge=0.0,
        lt=1.0,
        description="the prior acts only along translation directions whose ICP information is below "
        "this fraction of the strongest direction's (0: along every direction)",
    )
    track_search_xy: float = Field(
        0.3,
        ge=0.0,
        description="when ICP from the prediction fails, a correlative search at least this wide (m; "
        "3 sigma of the prediction if wider; 0: no search)",
    )
    track_search_deg: float = Field(10.0, ge=0.0, description="... and at least this wide in yaw (deg)")
    track_second_start: bool = Field(
        False,
        description="a scan that corrects its prediction by more than track_recheck_xy / _deg is tracked "
        "again from the prediction corrected as the last scan was, and the better fit kept (off: "
        "measured in docs/graph_slam.md)",
    )
    track_recheck_xy: float = Field(0.1, gt=0.0, description="... (m)")
    track_recheck_deg: float = Field(3.0, gt=0.0, description="... (deg)")
    track_edges: bool = Field(
        True, description="a map that does not register is joined by its first scan's tracking, not odometry"
    )
    track_turn_search: bool = Field(
        True, description="when that fails too, search every heading (the odometry missed a turn)"
    )
    track_turn_ambiguity: float = Field(
        0.75,
        gt=0.0,
        le=1.0,
        description="... accepted only if no heading 10 deg away scores this fraction of the best",
    )
    track_turn_min_inliers: float = Field(
        0.8,
        ge=0.0,
        le=1.0,
        description="... and at least this fraction of the scan's points pair (a missed turn is rare: "
        "a half-fitting flip in a symmetric hall is not one)",
    )
    max_points: int = Field(
        600, ge=10, description="map registrations use at most this many source points (loop closures twice)"
    )
    icp_iterations: int = Field(30, ge=1, le=500, description="ICP iteration cap")
    min_inlier_ratio: float = Field(
        0.5, ge=0.0, le=1.0, description="registrations with fewer paired points are rejected"
    )
    max_residual: float = Field(
        0.05, gt=0.0, description="registrations with a larger RMS residual are rejected (m)"
    )
    track_max_residual: float = Field(
        0.08,
        gt=0.0,
        description="a tracked scan with a larger RMS residual keeps the prediction (m; returns up to "
        "map_radius away fit looser than a local map's)",
    )
    max_correction: float = Field(
        0.5, gt=0.0, description="scan tracking may correct the odometry by at most this much (m)"
    )
    max_correction_deg: float = Field(30.0, gt=0.0, description="... and at most this much (deg)")
    local_max_correction: float = Field(
        0.1, gt=0.0, description="a map registered against a recent one may move at most this far (m)"
    )
    local_max_correction_deg: float = Field(3.0, gt=0.0, description="... and turn at most this much (deg)")
    loop_radius: float = Field(3.0, gt=0.0, description="loop-closure candidates lie this close (m)")
    loop_gap: int = Field(
        30, ge=1, description="a map at least this many nodes older than the new one is a loop candidate"
    )
    loop_candidates: int = Field(2, ge=0, description="loop-closure registrations tried per new map")
    loop_min_inlier_ratio: float = Field(
        0.35, ge=0.0, le=1.0, description="loop closures with fewer paired points are rejected"
    )
    loop_window: int = Field(
        8, ge=0, description="loop closures register runs of 2 * this + 1 maps around the candidate"
    )
    loop_every: int = Field(3, ge=1, description="look for loop closures at every this-many-th new map")
    loop_prune_xy: float = Field(
        0.0,
        ge=0.0,
        description="a loop edge still this far (m) from the relaxed graph loop_prune_age maps after it "
        "was added is taken out again (0: never, the default: see docs/graph_slam.md)",
    )
    loop_prune_deg: float = Field(5.0, gt=0.0, description="... or this far in yaw (deg)")
    loop_prune_age: int = Field(30, ge=1, description="... (maps after the edge's newer node)")
    loop_search_xy: float = Field(
        1.5, gt=0.0, description="loop closures are searched this far (m) around the current estimate"
    )
    loop_search_deg: float = Field(20.0, gt=0.0, description="... and this many degrees")
    loop_drift: float = Field(
        0.02,
        ge=0.0,
        description="the window grows by this many metres per metre driven since the last closure",
    )
    loop_drift_deg: float = Field(0.2, ge=0.0, description="... and by this many degrees per metre")
    loop_search_max: float = Field(4.0, gt=0.0, description="... up to this half-width (m)")
    loop_window_sigma: float = Field(
        0.0,
        ge=0.0,
        description="the window is this many standard deviations of the pose uncertainty propagated "
        "along the graph since the last closure, when that is wider than the distance rule above (0, "
        "the default: distance rule only; 3 measured in docs/graph_slam.md)",
    )
    loop_cross_check: bool = Field(
        False,
        description="a closure must also hold against the maps before and after the old one, each "
        "registered on its own (verification against independent local maps)",
    )
    loop_cross_xy: float = Field(0.1, gt=0.0, description="... each within this much of the closure (m)")
    loop_cross_deg: float = Field(1.0, gt=0.0, description="... and this much in yaw (deg)")
    loop_group: bool = Field(
        False,
        description="a closure that moves the graph more than loop_accept_xy / loop_accept_deg waits "
        "until another closure of the same loop agrees with it (pairwise consistency; off: measured "
        "worse where a building repeats itself, docs/graph_slam.md)",
    )
    loop_check_every: int = Field(
        0,
        ge=0,
        description="after a closure that moves the graph more than loop_accept_xy / _deg, at most every "
        "this many maps: graduated non-convexity over the loop edges so far, and the closures it "
        "rejects are taken out (0, the default: only the final pass; 10 measured in docs/graph_slam.md)",
    )
    loop_accept_xy: float = Field(
        0.25, gt=0.0, description="a closure this close (m) to the graph's estimate is accepted alone"
    )
    loop_accept_deg: float = Field(3.0, gt=0.0, description="... and this close in yaw (deg)")
    loop_group_gap: int = Field(
        15, ge=1, description="two closures are of the same loop when both ends lie within this many maps"
    )
    loop_group_xy: float = Field(
        0.2, gt=0.0, description="... and they agree when the cycle they close is off by at most this (m)"
    )
    loop_group_deg: float = Field(2.0, gt=0.0, description="... and this much in yaw (deg)")
    loop_min_score: float = Field(
        0.5, ge=0.0, le=1.0, description="fraction of points that must fall on the old map's surfaces"
    )
    loop_max_ambiguity: float = Field(
        1.0,
        gt=0.0,
        le=1.0,
        description="reject a closure when an alignment 0.5 m / 5 deg away scores this fraction of the best "
        "(1: off; 0.9 rejects most closures in long corridors: MIT then ends at 0.10 m, not 0.034 m)",
    )
    loop_distance: float = Field(
        0.5, gt=0.0, description="ICP pair distance of the first refinement pass (m)"
    )
    odometry_edges: bool = Field(
        False,
        description="odometry edges between all consecutive maps (default: only where registration fails)",
    )
    edge_min_std_xy: float = Field(0.01, gt=0.0, description="floor of a registration edge's x/y std (m)")
    edge_min_std_theta_deg: float = Field(0.3, gt=0.0, description="floor of its yaw std (deg)")
    edge_cov_scale: float = Field(
        1.0, gt=0.0, description="scale on the ICP covariance (the inverse-Hessian is optimistic)"
    )
    kernel: Literal["none", "huber", "cauchy", "dcs", "geman_mcclure"] = Field(
        "huber", description="robust kernel on loop-closure edges (and all edges with robust_all)"
    )
    kernel_k: float = Field(1.0, gt=0.0, description="robust kernel parameter (standard deviations)")
    robust_all: bool = Field(
        False, description="the kernel on odometry and local edges too (odometry glitches)"
    )
    final_batch: bool = Field(True, description="one batch Levenberg-Marquardt pass after the last map")
    final_loops: bool = Field(
        True, description="then one more ICP loop-closure pass over the relaxed graph, and relax again"
    )
    loop_gnc: float = Field(
        0.9999,
        gt=0.0,
        le=1.0,
        description="final pass: graduated non-convexity drops loop edges whose error exceeds the "
        "chi-square quantile of this probability (1: off)",
    )
    relocalize: bool = Field(
        False,
        description="polish every scan's pose against the final map (a correlative match; ICP is finer)",
    )
    polish: bool = Field(
        True,
        description="register every scan once more by ICP against the relaxed local maps around it "
        "(its own left out), after the last relaxation",
    )
    polish_radius: float = Field(4.0, gt=0.0, description="... against the maps this close (m)")
    polish_maps: int = Field(20, ge=1, description="... at most this many of them, nearest first")
    polish_max_xy: float = Field(
        0.5, gt=0.0, description="... keeping results that move it at most this far (m)"
    )
    polish_max_deg: float = Field(10.0, gt=0.0, description="... and turn it at most this much (deg)")
    odometry_check: bool = Field(
        True,
        description="check the odometry against the scan matching (graph/odometry_faults.py): a suspected "
        "jump or frozen odometry is tracked from the tracked velocity's prediction as well and kept where "
        "the scan supports it better; then, or on a disagreement, both predictions are tried for a window "
        "of scans (measured in docs/graph_slam.md)",
    )
    fault_gate: float = Field(
        25.0, gt=0.0, description="squared Mahalanobis distance (3 dof) beyond which the odometry disagrees"
    )
    fault_window: int = Field(
        20, ge=1, description="the odometry is not used until it has agreed for this many scans again"
    )
    fault_max_window: int = Field(
        100, ge=1, description="... and a fault window closes after this many scans in any case"
    )
    fault_test_scans: int = Field(
        10, ge=1, description="the odometry and the tracking are also compared over this many scans"
    )
    fault_cv_scans: int = Field(
        5, ge=1, description="the constant-velocity prediction averages the last this many tracked steps"
    )
    fault_cv_std_xy: float = Field(
        0.1, gt=0.0, description="std (m) of a step of the constant-velocity prediction, one scan ahead"
    )
    fault_cv_std_deg: float = Field(10.0, gt=0.0, description="... and of its yaw (deg)")
    fault_cv_accel: float = Field(
        1.0, ge=0.0, description="... growing by this acceleration (m/s^2, and rad/s^2 for yaw) times dt^2"
    )
    fault_min_std_xy: float = Field(
        0.15,
        gt=0.0,
        description="floor of the x/y std when the tracking is compared with the odometry (m): real "
        "odometry glitches beyond its model (MIT CSAIL: 0.56 m in one scan) are not faults to act on",
    )
    fault_min_std_deg: float = Field(3.5, gt=0.0, description="... and of its yaw std (deg)")
    fault_stale_speed: float = Field(
        0.05,
        gt=0.0,
        description="odometry that does not change at all while the tracked speed is above this "
        "(m/s) is frozen",
    )
    fault_stale_turn_deg: float = Field(5.0, gt=0.0, description="... or its turn rate above this (deg/s)")
    fault_agree_xy: float = Field(
        0.01,
        gt=0.0,
        description="a suspected scan is tracked from the odometry's and the constant-velocity prediction: "
        "results this close (m) are the same pose (the odometry's is kept)",
    )
    fault_agree_deg: float = Field(0.25, gt=0.0, description="... and this close in yaw (deg)")
    fault_fit_margin: float = Field(
        0.02,
        ge=0.0,
        description="... else the odometry's result is kept only if it fits this fraction more of the "
        "scan's points (within track_cell of the target)",
    )


class SimConfig(_Model):
    """Simulated world, robot and sensor for ``slam2d simulate`` and ``slam2d demo``."""

    world: Literal["office", "random", "corridor"] = "office"
    seed: int = 0
    world_resolution: float = Field(0.05, gt=0.0, le=1.0, description="truth-grid cell size, metres")
    density: float = Field(0.1, ge=0.0, le=0.9, description="occupied fraction for the random world")
    steps: int = Field(2400, ge=2, description="number of scans to simulate")
    rate_hz: float = Field(10.0, gt=0.0, description="scan (and odometry) rate")
    speed: float = Field(0.5, gt=0.0, le=5.0, description="cruise speed, m/s")
    turn_rate: float = Field(0.8, gt=0.0, le=10.0, description="maximum yaw rate, rad/s")
    odom_alpha1: float = Field(0.05, ge=0.0)
    odom_alpha2: float = Field(0.02, ge=0.0)
    odom_alpha3: float = Field(0.05, ge=0.0)
    odom_alpha4: float = Field(0.01, ge=0.0)
    odom_trans_bias: float = Field(
        0.0, ge=-0.5, le=0.5, description="systematic odometry scale error (0.01: reports 1% too far)"
    )
    odom_rot_bias: float = Field(0.0, ge=-1.0, le=1.0, description="systematic yaw drift, rad per metre")
    laser_offset_x: float = Field(0.0, ge=-2.0, le=2.0, description="laser mount ahead of the base, metres")
    laser_offset_y: float = Field(0.0, ge=-2.0, le=2.0, description="laser mount left of the base, metres")
    laser_yaw_deg: float = Field(
        0.0, ge=-180.0, le=180.0, description="laser mount yaw on the base (its 0-degree beam), degrees"
    )
    laser_upside_down: bool = Field(
        False,
        description="laser mounted flipped (roll 180 degrees): it reports its beams in mirrored order "
        "(angles increasing clockwise); only a ROS bag can express it (slam2d simulate --format rosbag)",
    )
    odom_fault: Literal["none", "freeze_turn", "jump", "wheel_scale"] = Field(
        "none",
        description="an injected odometry fault (sim/simulate.inject_odometry_fault): freeze_turn: the "
        "odometry holds its value for odom_fault_duration scans over a turn of odom_fault_turn_deg; jump: "
        "the odometry pose jumps by odom_fault_jump m at scan odom_fault_start; wheel_scale: one wheel's "
        "travel is scaled by odom_fault_wheel_scale (differential drive, odom_wheel_base) from that scan",
    )
    odom_fault_start: int = Field(
        300, ge=1, description="scan index the fault starts at (freeze_turn: the first turn at or after it)"
    )
    odom_fault_duration: int = Field(
        30, ge=0, description="freeze_turn / wheel_scale: scans the fault lasts (wheel_scale 0: to the end)"
    )
    odom_fault_turn_deg: float = Field(
        20.0, gt=0.0, le=180.0, description="freeze_turn: the frozen stretch holds a turn of this much (deg)"
    )
    odom_fault_jump: float = Field(1.0, ge=0.0, le=100.0, description="jump: its size (m)")
    odom_fault_jump_deg: float = Field(
        0.0, description="jump: its direction in the odometry frame (deg from the odometry frame's +x)"
    )
    odom_fault_wheel_scale: float = Field(
        1.1, gt=0.0, le=2.0, description="wheel_scale: the faulty wheel reports this times its travel"
    )
    odom_fault_wheel: Literal["left", "right"] = Field("right", description="wheel_scale: the faulty wheel")
    odom_wheel_base: float = Field(
        0.5, gt=0.0, le=5.0, description="wheel_scale: distance between the wheels (m)"
    )
    beams: int = Field(181, ge=1)
    fov_deg: float = Field(180.0, gt=0.0, le=360.0)
    max_range: float = Field(12.0, gt=0.0)
    range_noise: float = Field(0.01, ge=0.0, description="range noise standard deviation, metres")
    trajectory: Literal["explore", "wall_follow"] = Field(
        "explore",
        description="explore: plan paths to unseen places, keeping ~1 m from walls; wall_follow: follow"
        " walls at wall_distance (a short-range sensor's trajectory, e.g. sim.sensor=ir_ring5)",
    )
    wall_distance: float = Field(
        0.4, ge=0.35, le=2.0, description="wall_follow: distance (m) kept from the followed wall"
    )
    wall_side: Literal["right", "left", "either"] = Field(
        "either", description="wall_follow: the followed wall's side ('either': drawn from sim.seed)"
    )
    sensor: str = Field(
        "lidar",
        description="'lidar' (the beams/fov_deg/max_range/range_noise above) or a sensor of "
        "slam2d.sensors.specs (e.g. ir_ring5): its beams, range, noise and misclassifications",
    )

    @field_validator("sensor")
    @classmethod
    def _check_sensor(cls, name: str) -> str:
        from slam2d.sensors.specs import SENSOR_NAMES

        if name != "lidar" and name not in SENSOR_NAMES:
            raise ValueError(f"unknown sensor '{name}' (valid: lidar, {', '.join(SENSOR_NAMES)})")
        return name

    @property
    def odom_alphas(self) -> tuple[float, float, float, float]:
        return (self.odom_alpha1, self.odom_alpha2, self.odom_alpha3, self.odom_alpha4)


class MapsConfig(_Model):
    """Map representations beside the log-odds grid (seed 003 §3.3, §4.3): TSDF, MAP grid, hit counts.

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


class CameraConfig(_Model):
    """Pinhole camera of the texture maps (seeds 001/002): the RGB-D camera, or the left camera of a
    stereo pair. Intrinsics in pixels; the mounting pose of the camera body frame (x forward,
    y left, z up) in the robot base frame (z up from the floor) in metres and degrees
    (roll about x, pitch about y: positive looks down, yaw about z). Logs that carry their own
    intrinsics (ROS CameraInfo, tabular ``camera_K``) override fx, fy, cx, cy, width, height.
    """

    width: int = Field(640, ge=2, le=10000, description="image width, pixels")
    height: int = Field(480, ge=2, le=10000, description="image height, pixels")
    fx: float = Field(525.0, gt=0.0, description="focal length f*s_u, pixels")
    fy: float = Field(525.0, gt=0.0, description="focal length f*s_v, pixels")
    cx: float | None = Field(None, description="principal point u, pixels (None: the image centre)")
    cy: float | None = Field(None, description="principal point v, pixels (None: the image centre)")
    baseline: float = Field(0.12, gt=0.0, le=5.0, description="stereo baseline b (m): d = f s_u b / z")
    x: float = Field(0.15, ge=-5.0, le=5.0, description="camera position in the robot frame, m")
    y: float = Field(0.0, ge=-5.0, le=5.0)
    z: float = Field(0.6, gt=0.0, le=5.0, description="height of the camera above the floor, m")
    roll_deg: float = Field(0.0, ge=-180.0, le=180.0)
    pitch_deg: float = Field(25.0, ge=-90.0, le=90.0, description="tilt, positive looks down")
    yaw_deg: float = Field(0.0, ge=-180.0, le=180.0)


class TextureConfig(_Model):
    """Texture (floor colour) map from RGB-D or stereo frames (seeds 001/002)."""

    resolution: float = Field(0.05, gt=0.0, le=10.0, description="texture cell size, metres")
    floor_height: float = Field(
        0.1, gt=0.0, le=2.0, description="points with |z| below this (m, world frame) count as floor"
    )
    min_depth: float = Field(0.3, ge=0.0, description="pixels closer than this (m, optical z) are ignored")
    max_depth: float = Field(4.0, gt=0.0, description="pixels farther than this (m) are ignored")
    depth_noise_k: float = Field(
        1.6e-3, ge=0.0, description="RGB-D depth noise: std k * z**2 (m), Kinect-class sensors 1.6e-3 / m"
    )
    disparity_std: float = Field(0.25, ge=0.0, description="stereo disparity noise std, pixels")
    matched_disparity_std: float = Field(
        0.5,
        ge=0.0,
        description="std (px) of the disparities slam2d's block matcher computes from stereo pairs",
    )
    max_position_std_cells: float = Field(
        1.0,
        gt=0.0,
        description="pixels whose depth noise moves their floor point by more than this many cells "
        "(1 std) are ignored: far stereo pixels",
    )
    source: Literal["auto", "depth", "disparity"] = Field(
        "auto", description="depth image (RGB-D) or disparity (stereo); auto: whichever a frame has"
    )
    max_sync_s: float = Field(
        0.1, gt=0.0, description="camera frames farther than this (s) from any scan are skipped"
    )

    @model_validator(mode="after")
    def _check(self) -> TextureConfig:
        if self.max_depth <= self.min_depth:
            raise ValueError("max_depth must exceed min_depth")
        return self


class FusionSimConfig(_Model):
    """Multi-sensor simulation (``slam2d simulate --format tabular``): encoders, gyro, lidar and camera
    at their own rates, from the truth trajectory of ``sim``. Defaults are realistic for a small
    indoor robot with a MEMS gyro and a Kinect-class RGB-D camera."""

    encoder_hz: float = Field(50.0, gt=0.0, description="wheel encoder rate")
    gyro_hz: float = Field(200.0, gt=0.0, description="gyro rate")
    camera_hz: float = Field(0.5, ge=0.0, description="camera frame rate (0: no camera)")
    camera: Literal["rgbd", "stereo", "stereo_pair"] = Field(
        "rgbd",
        description="what the camera records: RGB-D, stereo disparity, or left + right images",
    )
    stamp_jitter: float = Field(0.001, ge=0.0, description="std (s) of the time-stamp jitter")
    still_s: float = Field(2.0, ge=0.0, description="the robot stands still this long (s) at the start")
    ticks_per_rev: int = Field(4096, ge=1, description="encoder ticks per wheel revolution")
    wheel_radius: float = Field(0.1, gt=0.0, description="true wheel radius, m")
    wheel_base: float = Field(0.4, gt=0.0, description="distance between the wheels, m")
    radius_error: float = Field(
        0.002, ge=-0.1, le=0.1, description="relative error of the wheel radii written in the log"
    )
    radius_asymmetry: float = Field(
        0.003,
        ge=-0.1,
        le=0.1,
        description="the true right wheel is this much (relative) larger than the left",
    )
    wheel_slip: float = Field(
        0.01, ge=0.0, description="relative std of each wheel's distance per encoder step"
    )
    gyro_noise: float = Field(
        0.0015, ge=0.0, description="white gyro noise std per sample, rad/s (0.009 deg/s/sqrt(Hz) at 200 Hz)"
    )
    gyro_bias: float = Field(0.01, description="gyro turn-on bias, rad/s")
    gyro_bias_walk: float = Field(2e-5, ge=0.0, description="gyro bias random walk, rad/s per sqrt(s)")
    depth_noise_k: float = Field(1.6e-3, ge=0.0, description="RGB-D depth noise std k * z**2, 1/m")
    disparity_noise: float = Field(0.25, ge=0.0, description="stereo disparity noise std, px")
    colour_noise: float = Field(3.0, ge=0.0, description="colour noise std, levels")


class MultiscanConfig(_Model):
    """Multiscan landmark SLAM for sparse range sensors (seed 000): a FastSLAM particle filter with
    per-particle line landmarks extracted from multiscans of ``multiscan`` consecutive scans.
    Motion noise: ``motion.*``. Distances in metres, angles as named."""

    n_particles: int = Field(100, ge=1, le=100000)
    multiscan: int = Field(30, ge=2, le=10000, description="scans grouped into one multiscan")
    max_turn_deg: float = Field(
        30.0,
        ge=0.0,
        le=3600.0,
        description="also end a multiscan once the odometry has turned this much within it (deg; 0: off):"
        " a turn's odometry error bends the multiscan's shape",
    )
    first_multiscan: int | None = Field(
        15,
        ge=2,
        le=10000,
        description="scans in the first multiscan (None: multiscan): a short first multiscan ties the "
        "map's heading to the known start pose",
    )
    split_dist: float = Field(
        0.06, gt=0.0, description="a beam trace splits where it leaves its chord by this (m)"
    )
    max_gap: float = Field(
        0.5, gt=0.0, description="consecutive points farther apart start a new segment (m)"
    )
    min_points: int = Field(8, ge=3, description="segments with fewer points give no line")
    min_length: float = Field(0.5, gt=0.0, description="segments shorter than this give no line (m)")
    max_rms: float = Field(0.05, gt=0.0, description="lines fitting worse than this RMS are dropped (m)")
    sigma_floor: float = Field(0.02, gt=0.0, description="floor of the per-point noise std of a line fit (m)")
    max_points_info: int = Field(
        10, ge=2, description="a line's covariance counts at most this many independent points"
    )
    alpha_floor_deg: float = Field(
        1.0, ge=0.0, le=20.0, description="std added to every line's angle (unmodelled fit biases), deg"
    )
    shape_noise: bool = Field(
        True, description="count the odometry's error within a multiscan (Brownian bridge) as line noise"
    )
    gate: float = Field(9.21, gt=0.0, description="association gate, Mahalanobis distance² (2 dof; 99 %)")
    one_sided: bool = Field(
        True,
        description="a line landmark is one face of a wall, associated only with lines seen from the same"
        " side (the two faces of a thin wall stay two landmarks)",
    )
    pose_gate: bool = Field(
        False, description="widen the association gate by the multiscan's odometry uncertainty"
    )
    neff_threshold: float = Field(0.5, gt=0.0, le=1.0, description="resample when N_eff < this * N")
    weight_power: float = Field(
        1.0, gt=0.0, le=1.0, description="tempering: each multiscan's log-weight increment is scaled by this"
    )
    resampler: Literal["stratified", "systematic", "multinomial"] = "stratified"
    proposal: Literal["plain", "roughening", "block"] = Field(
        "roughening", description="plain FastSLAM, fixed-lag roughening or the block proposal"
    )
    lag: int = Field(
        1, ge=1, le=50, description="multiscans moved by roughening / redrawn by the block proposal"
    )
    moves: int = Field(6, ge=1, le=100, description="roughening: Metropolis-Hastings moves per multiscan")
    reestimate: bool = Field(
        False,
        description="roughening: move the poses under the map before the multiscan, then re-estimate "
        "its landmark updates from the moved poses",
    )
    roughening_scale: float = Field(
        1.0, gt=0.0, description="roughening: random-walk step as a multiple of the block posterior's std"
    )
    rectilinear: bool = Field(False, description="infer and enforce parallel/orthogonal landmark constraints")
    rect_gate: float = Field(
        6.63, gt=0.0, description="rectilinearity test, Mahalanobis distance² (1 dof; 99 %)"
    )
    rect_max_std_deg: float = Field(
        3.0, gt=0.0, le=45.0, description="only landmarks with an angle std below this are tested (deg)"
    )
    seed: int | None = Field(None, description="seed of the filter's draws (None: the run's seed)")


class PerturbConfig(_Model):
    """Perturbations of the input for robustness checks (all off by default): a whole-log result
    must not depend on where the log starts or on the last bits of the ranges."""

    skip_scans: int = Field(0, ge=0, description="start the run this many scans into the log")
    range_jitter: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="std (m) of seeded Gaussian noise added to every valid range (0: none)",
    )
    seed: int | None = Field(None, description="seed of the jitter (None: the run's seed)")


class SlamConfig(_Model):
    """Root configuration of a run."""

    estimator: Literal["pf", "rbpf", "graph", "multiscan"] = "graph"
    seed: int = Field(0, description="seed of every random draw of the run")
    grid: GridConfig = GridConfig()
    laser: LaserConfig = LaserConfig()
    motion: MotionConfig = MotionConfig()
    pf: PFConfig = PFConfig()
    rbpf: RBPFConfig = RBPFConfig()
    graph: GraphConfig = GraphConfig()
    multiscan: MultiscanConfig = MultiscanConfig()
    sim: SimConfig = SimConfig()
    maps: MapsConfig = MapsConfig()
    camera: CameraConfig = CameraConfig()
    texture: TextureConfig = TextureConfig()
    fusion_sim: FusionSimConfig = FusionSimConfig()
    perturb: PerturbConfig = PerturbConfig()


def _first_error(exc: ValidationError) -> ConfigError:
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"]) or "<root>"
    return ConfigError(loc, err["msg"])


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        child = node.get(p)
        if child is None:
            child = {}
            node[p] = child
        if not isinstance(child, dict):
            raise ConfigError(key, f"'{p}' is a value, not a section")
        node = child
    node[parts[-1]] = value


def build_config(
    base: dict[str, Any] | None = None, overrides: list[str] | tuple[str, ...] = ()
) -> SlamConfig:
    """Build a validated config from a nested dict and ``key=value`` overrides (values parsed as YAML)."""
    data: dict[str, Any] = {} if base is None else dict(base)
    data = yaml.safe_load(yaml.safe_dump(data)) or {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(item, "overrides are written key=value, e.g. pf.n_particles=100")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ConfigError(item, "empty key")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        _set_dotted(data, key, value)
    _check_finite(data, "")
    try:
        cfg = SlamConfig.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc) from None
    return cfg


def _check_finite(node: Any, prefix: str) -> None:
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(node, float) and not math.isfinite(node):
        raise ConfigError(prefix, "must be a finite number")


def load_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = ()) -> SlamConfig:
    """Load a YAML config file (may be partial) and apply overrides."""
    base: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise ConfigError(str(p), f"cannot read config file: {exc.strerror}") from None
        try:
            loaded = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" at line {mark.line + 1}" if mark is not None else ""
            raise ConfigError(str(p), f"not valid YAML{where}") from None
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(str(p), "the top level must be a mapping of sections")
        base = loaded
    return build_config(base, overrides)


def dump_config(cfg: SlamConfig) -> str:
    """The full resolved configuration as YAML."""
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)
