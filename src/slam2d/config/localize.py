"""``localize``: Monte Carlo localization in a fixed map (``slam2d localize``).

Units: metres, radians unless a name ends in ``_deg``. The filter is AMCL's (Thrun, Burgard,
Fox, Probabilistic Robotics ch. 6.4 and 8; Fox 2003 for KLD-sampling); once localized the pose
is tracked by ICP against the old map and a
rolling local map of the recent scans, as slam_toolbox's localization mode does, with the filter
as the watchdog's global search.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from slam2d.config.base import Section


class LocalizeConfig(Section):
    """Monte Carlo localization (MCL) with KLD-sampling and selective low-variance resampling for
    the global start; scan tracking against the old map and a rolling local map once localized;
    a watchdog that relocalizes (a global search) only when the tracking lost the old map."""

    min_particles: int = Field(300, ge=10, le=1_000_000, description="KLD-sampling: fewest particles")
    max_particles: int = Field(
        30_000, ge=10, le=1_000_000, description="KLD-sampling: most particles (also the global start)"
    )
    kld_err: float = Field(
        0.05, gt=0.0, lt=1.0, description="KLD-sampling: bound on the KL divergence to the true posterior"
    )
    kld_z: float = Field(
        2.33, gt=0.0, le=10.0, description="KLD-sampling: upper standard-normal quantile z_(1-delta)"
    )
    bin_xy: float = Field(0.5, gt=0.0, le=10.0, description="KLD-sampling: bin size in x and y (m)")
    bin_yaw_deg: float = Field(10.0, gt=0.0, le=180.0, description="KLD-sampling: bin size in yaw (deg)")
    neff_ratio: float = Field(
        0.5, gt=0.0, le=1.0, description="resample when the effective sample size < neff_ratio * N"
    )
    max_beams: int = Field(
        60, ge=1, le=10_000, description="beams of a scan (evenly spread) the filter scores"
    )
    sigma_hit: float = Field(0.15, gt=0.0, le=5.0, description="likelihood field: std of a hit (m)")
    z_hit: float = Field(0.9, gt=0.0, le=1.0, description="likelihood field: weight of the hit term")
    z_rand: float = Field(
        0.1, gt=0.0, le=1.0, description="likelihood field: weight of random returns (uniform over range)"
    )
    likelihood_power: float = Field(
        0.2,
        gt=0.0,
        le=1.0,
        description="exponent on a scan's likelihood: the beams of one scan are not independent, so "
        "max_beams beams carry the information of about max_beams * power (1: independent beams)",
    )
    global_power: float = Field(
        0.02,
        gt=0.0,
        le=1.0,
        description="the exponent while the filter is not localized (global start, recovery): a "
        "tempered likelihood (annealing) keeps the sparse early hypotheses alive over several scans",
    )
    max_dist: float = Field(
        2.0, gt=0.0, le=100.0, description="likelihood field: distances to a wall are capped at this (m)"
    )
    alpha1: float = Field(0.05, ge=0.0, le=10.0, description="motion: rotation noise from rotation")
    alpha2: float = Field(0.01, ge=0.0, le=10.0, description="motion: rotation noise from translation")
    alpha3: float = Field(0.05, ge=0.0, le=10.0, description="motion: translation noise from translation")
    alpha4: float = Field(0.01, ge=0.0, le=10.0, description="motion: translation noise from rotation")
    min_std_xy: float = Field(0.01, ge=0.0, le=1.0, description="motion: floor of the translation noise (m)")
    min_std_yaw_deg: float = Field(
        0.5, ge=0.0, le=30.0, description="motion: floor of the rotation noise per update (deg)"
    )
    update_min_d: float = Field(
        0.05, ge=0.0, le=10.0, description="update the filter after the robot moved this far (m)"
    )
    update_min_a_deg: float = Field(
        3.0, ge=0.0, le=180.0, description="... or turned this much (deg) since the last update"
    )
    alpha_slow: float = Field(
        0.001, gt=0.0, lt=1.0, description="recovery: rate of the long-term average of the scan fit"
    )
    alpha_fast: float = Field(
        0.1, gt=0.0, lt=1.0, description="recovery: rate of the short-term average of the scan fit"
    )
    recovery_ratio: float = Field(
        0.15,
        gt=0.0,
        le=1.0,
        description="recovery: inject random particles (fraction 1 - w_fast / (ratio * w_slow)) once "
        "the short-term fit falls below this fraction of the long-term one",
    )
    initial_std_xy: float = Field(
        0.1, gt=0.0, le=100.0, description="spread (m) of the particles around --initial-pose"
    )
    initial_std_yaw_deg: float = Field(
        3.0, gt=0.0, le=180.0, description="spread (deg) of the particles around --initial-pose"
    )
    converged_xy: float = Field(
        0.15, gt=0.0, le=10.0, description="converged: std of x and of y of the best cluster below this (m)"
    )
    converged_yaw_deg: float = Field(
        3.0, gt=0.0, le=180.0, description="converged: circular std of the yaw below this (deg)"
    )
    converged_mass: float = Field(
        0.8, gt=0.0, le=1.0, description="converged: the best cluster holds at least this weight"
    )
    cluster_radius: float = Field(
        1.0, gt=0.0, le=100.0, description="particles within this distance (m) of the mode form its cluster"
    )
    amcl_recovery: bool = Field(
        False,
        description="AMCL's random-particle injection inside the filter (w_fast < recovery_ratio w_slow); "
        "off: the watchdog re-seeds a global search instead, only when the tracking lost the old map",
    )
    track_cell: float = Field(
        0.05,
        gt=0.0,
        le=1.0,
        description="tracking: scan points and the rolling map fused to cells this size (m)",
    )
    track_distance: float = Field(0.3, gt=0.0, le=5.0, description="tracking: ICP pair distance (m)")
    track_iterations: int = Field(30, ge=1, le=500, description="tracking: ICP iteration cap")
    track_min_inliers: float = Field(
        0.5, ge=0.0, le=1.0, description="tracking: accept a match pairing at least this fraction of the scan"
    )
    track_max_residual: float = Field(
        0.08, gt=0.0, le=1.0, description="tracking: ... with an RMS point-to-line residual at most this (m)"
    )
    track_max_correction: float = Field(
        0.5, gt=0.0, le=10.0, description="tracking: ... correcting the odometry by at most this (m)"
    )
    track_max_correction_deg: float = Field(
        40.0, gt=0.0, le=180.0, description="tracking: ... and by at most this (deg)"
    )
    track_yaw_starts: int = Field(
        4,
        ge=0,
        le=90,
        description="tracking: when ICP from the prediction fails, it is tried from this many headings "
        "on each side of it (the odometry missed part of a turn; 0: none)",
    )
    track_yaw_step_deg: float = Field(8.0, gt=0.0, le=90.0, description="tracking: ... spaced this far (deg)")
    track_turn_min_inliers: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="tracking: such a turn is kept only if it pairs this fraction ... (0.8 measured "
        "worse on Intel: the scans it refuses keep the odometry's heading)",
    )
    track_turn_ambiguity: float = Field(
        1.0,
        gt=0.0,
        le=1.0,
        description="... and no result 5 deg or more from it pairs this fraction of its pairs (1: off)",
    )
    track_point_std: float = Field(
        0.05,
        gt=0.0,
        le=1.0,
        description="tracking: the odometry prior weighs as if each scan point had this residual std (m)",
    )
    track_prior_xy: float = Field(
        0.05, gt=0.0, le=10.0, description="tracking: x/y std of the odometry prior (m)"
    )
    track_prior_yaw_deg: float = Field(
        2.0, gt=0.0, le=90.0, description="tracking: yaw std of the odometry prior (deg)"
    )
    track_prior_ratio: float = Field(
        0.1,
        ge=0.0,
        lt=1.0,
        description="tracking: the prior acts only along directions the scan constrains below this "
        "fraction of the strongest (a corridor's axis; 0: everywhere)",
    )
    track_map_radius: float = Field(
        20.0, gt=0.0, le=1000.0, description="tracking: the old map's cells this close (m) join the target"
    )
    track_keyframes: int = Field(
        20, ge=0, le=10_000, description="rolling local map: the last this many keyframe scans (0: none)"
    )
    keyframe_d: float = Field(0.1, gt=0.0, le=100.0, description="rolling local map: a keyframe every (m)")
    keyframe_a_deg: float = Field(5.0, gt=0.0, le=180.0, description="... or every (deg) of turn")
    fit_distance: float = Field(
        0.1,
        gt=0.0,
        le=2.0,
        description="watchdog: a scan point within this distance (m) of an occupied old-map cell fits",
    )
    fit_rate: float = Field(
        0.2, gt=0.0, le=1.0, description="watchdog: rate of the moving average of the tracked scans' fit"
    )
    lost_fit: float = Field(
        0.3, ge=0.0, le=1.0, description="watchdog: the tracking has lost the old map below this average fit"
    )
    lost_updates: int = Field(
        30, ge=1, le=100_000, description="watchdog: ... for this many filter updates: a global search starts"
    )
    relocalize_min_fit: float = Field(
        0.8,
        ge=0.0,
        le=1.0,
        description="watchdog: the search's hypothesis must fit at least this fraction of the scan ...",
    )
    relocalize_margin: float = Field(
        0.35, ge=0.0, le=1.0, description="... and this much more than the tracked pose ..."
    )
    relocalize_updates: int = Field(
        20, ge=1, le=10_000, description="... over this many consecutive updates to relocalize the tracking"
    )
    relocalize_min_distance: float = Field(
        0.5, ge=0.0, le=1000.0, description="... a hypothesis nearer than this (m) is the tracked pose"
    )
    search_restart: int = Field(
        300, ge=10, le=1_000_000, description="watchdog: a search that found nothing restarts after (updates)"
    )

    graph_tracking: bool = Field(
        True,
        description="a run folder whose state.npz holds a graph: after the global start, track with the "
        "graph estimator in a new session of the saved graph (off: the map image's tracker)",
    )
    freeze_map: bool = Field(
        True,
        description="graph tracking: a strong prior on every saved node, so the new session cannot bend it",
    )
    freeze_sigma_xy: float = Field(0.01, gt=0.0, le=10.0, description="graph tracking: ... its x/y std (m)")
    freeze_sigma_yaw_deg: float = Field(
        0.2, gt=0.0, le=90.0, description="graph tracking: ... its yaw std (deg)"
    )
    session_sigma_xy: float = Field(
        0.5, gt=0.0, le=100.0, description="graph tracking: std (m) of the session start's pose"
    )
    session_sigma_yaw_deg: float = Field(
        10.0, gt=0.0, le=180.0, description="graph tracking: ... and of its yaw (deg)"
    )
    initial_check_scans: int = Field(
        5, ge=1, le=1000, description="--initial-pose: the first this many scans are tracked from it ..."
    )
    initial_min_fit: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="... and must fit the old map this well on average (else the global start runs)",
    )
    converge_updates: int = Field(
        3,
        ge=1,
        le=1000,
        description="graph tracking: the global start has converged once the filter converged on this "
        "many updates in a row to one place (within cluster_radius)",
    )
    graph_watchdog: bool = Field(
        False,
        description="graph tracking: the watchdog may end the session and start one elsewhere (off: on "
        "MIT CSAIL it relocalized wrongly at scan 571, relations 0.069 m against 0.043 m without it)",
    )

    @model_validator(mode="after")
    def _particle_bounds(self) -> LocalizeConfig:
        if self.min_particles > self.max_particles:
            raise ValueError(
                f"min_particles ({self.min_particles}) must not exceed max_particles ({self.max_particles})"
            )
        if self.z_hit + self.z_rand > 1.0 + 1e-9:
            raise ValueError(f"z_hit + z_rand must be at most 1 (got {self.z_hit + self.z_rand:g})")
        return self

    @property
    def alphas(self) -> tuple[float, float, float, float]:
        return (self.alpha1, self.alpha2, self.alpha3, self.alpha4)
