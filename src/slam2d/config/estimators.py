"""One section per estimator: ``pf``, ``rbpf``, ``graph``, ``multiscan``; and ``relocalize``, the
final polish of every pose against the final map that the RBPF and the graph share."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from slam2d.config.base import Section


class RelocalizeConfig(Section):
    """The final polish of every scan's pose against the final map (``rbpf.relocalize``,
    ``graph.relocalize``): a correlative window search around the pose on the map's score field,
    then a Gauss-Newton refinement, with a Gaussian prior that keeps the pose where it was
    wherever the scan says little."""

    window_cells: int = Field(2, ge=0, le=20, description="half-width of the x/y search window, cells")
    yaw_steps: int = Field(4, ge=0, le=40, description="yaw offsets searched on each side of the pose")
    yaw_step_deg: float = Field(0.25, gt=0.0, le=5.0, description="spacing of those yaw offsets, degrees")
    prior_xy: float = Field(0.03, gt=0.0, description="std (m) of the prior that keeps x/y in place")
    prior_yaw_deg: float = Field(1.0, gt=0.0, description="std (degrees) of the prior that keeps the yaw")
    temperature: float = Field(
        10.0, gt=0.0, description="softmax temperature of the correlative match, in units of beams"
    )
    min_points: int = Field(10, ge=1, description="scans with fewer matching points keep their pose")


class PFConfig(Section):
    """Particle-filter SLAM with map-correlation weights: the particles share one log-odds grid (the
    best particle's); each is moved to its best pose of a correlative window search and weighted
    by the softmax of that pose's correlation with the map."""

    n_particles: int = Field(30, ge=1, le=100000)
    resampler: Literal["stratified", "systematic", "multinomial"] = "stratified"
    neff_threshold: float = Field(0.5, gt=0.0, le=1.0, description="resample when N_eff < neff_threshold * N")
    predict_update_ratio: int = Field(1, ge=1, description="prediction steps per measurement update")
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
        description="with refine_prior: the polish keeps the yaw prior too (False: x/y prior only)",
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


class RBPFConfig(Section):
    """GMapping-class Rao-Blackwellized particle filter (Grisetti, Stachniss, Burgard 2007): per-particle
    maps, a scan-matched improved proposal, selective resampling. Motion noise: ``motion.*``."""

    n_particles: int = Field(30, ge=1, le=10000)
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


class GraphConfig(Section):
    """Graph SLAM from local maps registered by Kd-ICP (Pomerleau 2009) in a pose graph. Distances in
    metres."""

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
    max_turn_rate_deg: float = Field(
        360.0,
        ge=0.0,
        description="... looking no further than the robot can turn at this rate (deg/s) in the time since "
        "the last tracked scan (0: every heading; stamps that do not advance: every heading)",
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
        "(1: off; 0.9 rejects most closures in long corridors)",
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
    prune_sessions: bool = Field(
        True,
        description="in a continued map (run --continue), retire a local map of an earlier session once "
        "a newer map registered on it covers it (prune_overlap of its points): its cloud and its scans' "
        "beams are freed, its node and edges stay, so mapping the same place again does not grow memory",
    )
    prune_overlap: float = Field(
        0.6, gt=0.0, le=1.0, description="... the fraction of the old map's points the new map must cover"
    )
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
        "odometry glitches beyond its model are not faults to act on",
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


class MultiscanConfig(Section):
    """Multiscan landmark SLAM for sparse range sensors (Beevers and Huang 2006): a FastSLAM particle
    filter with per-particle line landmarks extracted from multiscans of ``multiscan`` consecutive scans.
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
