"""What the estimators assume about their inputs: beam preprocessing, odometry noise, perturbations."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from slam2d.config.base import Section


class LaserConfig(Section):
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


class MotionConfig(Section):
    """Odometry noise: the sample motion models of every estimator.

    Thrun's model (Thrun, Burgard, Fox, Probabilistic Robotics 2005, Table 5.6), used by pf, graph,
    multiscan and by default the rbpf: alpha1: rotation noise from rotation, alpha2: rotation noise
    from translation (rad/m), alpha3: translation noise from translation, alpha4: translation noise
    from rotation (m/rad). GMapping's model (Grisetti, Stachniss, Burgard 2007; srr/srt/str_/stt,
    standard deviation gains), which the rbpf uses instead with ``model: gmapping``.
    """

    alpha1: float = Field(0.2, ge=0.0)
    alpha2: float = Field(0.005, ge=0.0)
    alpha3: float = Field(0.01, ge=0.0)
    alpha4: float = Field(0.005, ge=0.0)
    min_std_xy: float = Field(0.002, ge=0.0, description="floor on the translational noise (m) per step")
    min_std_theta: float = Field(0.001, ge=0.0, description="floor on the rotational noise (rad) per step")
    model: Literal["thrun", "gmapping"] = Field(
        "thrun",
        description="the rbpf's sample motion model: thrun (alpha1-alpha4) or gmapping (srr/srt/str_/stt);"
        " pf, graph and multiscan always use thrun",
    )
    srr: float = Field(0.1, ge=0.0, description="GMapping model: translation noise from translation")
    srt: float = Field(0.2, ge=0.0, description="GMapping model: rotation noise from translation")
    str_: float = Field(
        0.1, ge=0.0, description="GMapping model (its 'str'): translation noise from rotation"
    )
    stt: float = Field(0.2, ge=0.0, description="GMapping model: rotation noise from rotation")

    @property
    def alphas(self) -> tuple[float, float, float, float]:
        return (self.alpha1, self.alpha2, self.alpha3, self.alpha4)


class PerturbConfig(Section):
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
