"""``localize``: Monte Carlo localization in a fixed map (``slam2d localize``).

Units: metres, radians unless a name ends in ``_deg``. The filter is AMCL's (Thrun, Burgard,
Fox, Probabilistic Robotics ch. 6.4 and 8; Fox 2003 for KLD-sampling); the refinement is a
scan-to-map match of the converged pose, as slam_toolbox's localization mode does.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from slam2d.config.base import Section


class LocalizeConfig(Section):
    """Monte Carlo localization (MCL) with KLD-sampling, selective low-variance resampling,
    AMCL's kidnapped-robot recovery and a scan-to-map refinement of the converged pose."""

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
    refine: bool = Field(
        True, description="refine the converged pose by a scan-to-map match (correlative + Gauss-Newton)"
    )
    refine_window_cells: int = Field(2, ge=0, le=20, description="refinement: half-width of the x/y search")
    refine_yaw_steps: int = Field(4, ge=0, le=40, description="refinement: yaw offsets on each side")
    refine_yaw_step_deg: float = Field(0.25, gt=0.0, le=5.0, description="refinement: their spacing (deg)")
    refine_prior_xy: float = Field(0.05, gt=0.0, le=10.0, description="refinement: std of its x/y prior (m)")
    refine_prior_yaw_deg: float = Field(
        1.0, gt=0.0, le=90.0, description="refinement: std of its yaw prior (deg)"
    )
    refine_weak_ratio: float = Field(
        0.1,
        ge=0.0,
        le=1.0,
        description="refinement: its Gauss-Newton polish keeps the x/y prior only along directions the "
        "scan constrains below this fraction of the strongest (a corridor's axis; 1: everywhere)",
    )
    refine_temperature: float = Field(
        10.0, gt=0.0, description="refinement: softmax temperature of the match, in units of beams"
    )
    refine_min_support: float = Field(
        0.4,
        ge=0.0,
        le=1.0,
        description="refinement: accept only when the mean evidence of the scan's points is at least this",
    )
    refine_gate_xy: float = Field(
        0.3, gt=0.0, le=10.0, description="refinement: tracking farther (m) from the filter is reset to it"
    )
    refine_gate_yaw_deg: float = Field(
        5.0, gt=0.0, le=180.0, description="refinement: tracking farther (deg) from the filter is reset"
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
