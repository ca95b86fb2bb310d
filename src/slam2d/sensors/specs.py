"""Catalogue of range/bearing sensors in Beevers and Huang's sensor model ("Mapping with limited sensing").

Beevers and Huang model every mapping sensor by a few numbers (slide "Model"):

- ``beams`` (rho): beams per firing; Beevers and Huang's ring puts beam ``i`` at ``i * 2 pi / rho``
  plus uniform angular noise ``U[-sigma_beta, sigma_beta]``;
- ``rate_hz`` (F): firings (scans) per second;
- ``angle_noise`` (sigma_beta, rad): half-width of that uniform bearing noise;
- ``beam_width`` (Delta_beta, rad): the *half*-angle of one beam's cone: a beam covers bearings
  ``axis +- Delta_beta`` (Beevers and Huang's formulas count ``2 Delta_beta tau`` cells at distance ``tau``
  and ``Delta_beta tau^2`` cells within it: the areas of a sector of half-angle ``Delta_beta``);
- ``max_range`` (r+, m) and ``range_noise`` (sigma_r, m): the reported range lies within
  ``sigma_r`` of the distance to the detected cell (Beevers and Huang's beam regions are ``+- sigma_r``
  wide, so ``sigma_r`` is a bound on the range error; the simulator draws ``U[-sigma_r, sigma_r]``);
- ``eps_empty`` (epsilon_E): probability that an empty cell in a beam registers as occupied;
- ``eps_full`` (epsilon_F): probability that an occupied cell in a beam registers as empty
  (Beevers and Huang's E_E = (1-d)(1-eps_E) + d eps_F and E_F = d(1-eps_F) + (1-d) eps_E fix this meaning).

Both rates are per cell of :data:`RATE_CELL` m (0.1 m).

A beam runs outwards until some cell in it *registers* as occupied. The catalogue also gives
each sensor's physical beam angles (``angles``, sensor frame, rad, +x forward, counter-clockwise)
for the simulator; the bound only uses ``beams``.

Values come from the manufacturers' datasheets and the literature; ``sources`` names the source
of every number (the slides name its three real sensors but prints no parameter values). Values
marked "assumed" have no published figure: they are round numbers consistent with the sensor's
known behaviour, stated so that nobody mistakes them for measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from slam2d.config.sim import SENSOR_NAMES
from slam2d.errors import ConfigError

FloatArray = NDArray[np.float64]

__all__ = [
    "LASER_REFERENCE",
    "RATE_CELL",
    "SEED_REAL_SENSORS",
    "SENSOR_NAMES",
    "SensorSpec",
    "all_sensors",
    "ring_angles",
    "sensor_spec",
]


@dataclass(frozen=True)
class SensorSpec:
    """One sensor in Beevers and Huang's model (symbols of the slides in brackets).

    Attributes:
        name: catalogue key (``sensor_spec(name)``).
        label: human-readable model name.
        beams: rho, beams per firing.
        rate_hz: F, firings per second (Hz).
        angle_noise: sigma_beta, half-width (rad) of the uniform bearing noise of each beam.
        beam_width: Delta_beta, half-angle (rad) of a beam's cone (full opening ``2 Delta_beta``);
            ``pi`` for a range-only sensor.
        max_range: r+, maximum range (m).
        range_noise: sigma_r, bound (m) on the range error (half-width of the uniform noise).
        eps_empty: epsilon_E, probability an empty cell in the beam registers as occupied.
        eps_full: epsilon_F, probability an occupied cell in the beam registers as empty.
        angles: ``(beams,)`` beam directions (rad) in the sensor frame, as mounted.
        min_range: smallest reportable range (m); informative, Beevers and Huang's model has none.
        sources: ``(field, source)`` pairs: where each number comes from.
    """

    name: str
    label: str
    beams: int
    rate_hz: float
    angle_noise: float
    beam_width: float
    max_range: float
    range_noise: float
    eps_empty: float
    eps_full: float
    angles: tuple[float, ...]
    min_range: float = 0.0
    sources: tuple[tuple[str, str], ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        if self.beams < 1 or len(self.angles) != self.beams:
            n = len(self.angles)
            raise ConfigError(f"sensor.{self.name}.angles", f"{n} angles for {self.beams} beams")
        for f_name in ("rate_hz", "max_range"):
            if not getattr(self, f_name) > 0.0:
                raise ConfigError(f"sensor.{self.name}.{f_name}", "must be > 0")
        if not 0.0 <= self.beam_width <= math.pi:
            raise ConfigError(f"sensor.{self.name}.beam_width", "must be a half-angle in [0, pi]")
        for f_name in ("angle_noise", "range_noise", "min_range"):
            if not getattr(self, f_name) >= 0.0:
                raise ConfigError(f"sensor.{self.name}.{f_name}", "must be >= 0")
        for f_name in ("eps_empty", "eps_full"):
            if not 0.0 <= getattr(self, f_name) < 0.5:
                raise ConfigError(f"sensor.{self.name}.{f_name}", "must be in [0, 0.5)")

    @property
    def opening(self) -> float:
        """Full opening angle ``2 Delta_beta`` (rad) of a beam."""
        return 2.0 * self.beam_width

    @property
    def beam_angles(self) -> FloatArray:
        """``(beams,)`` float64 beam directions (rad, sensor frame)."""
        return np.asarray(self.angles, dtype=np.float64)

    def source(self, field_name: str) -> str:
        """Where the value of ``field_name`` comes from (empty string if not recorded)."""
        return dict(self.sources).get(field_name, "")


def ring_angles(beams: int) -> FloatArray:
    """Beevers and Huang's ring: ``(beams,)`` angles ``i * 2 pi / beams`` (rad), wrapped to [-pi, pi)."""
    a = np.arange(beams, dtype=np.float64) * (2.0 * math.pi / beams)
    return np.asarray((a + math.pi) % (2.0 * math.pi) - math.pi, dtype=np.float64)


def _fan(beams: int, fov_deg: float) -> tuple[float, ...]:
    """``beams`` angles evenly over ``fov_deg`` centred on +x, both ends included."""
    half = 0.5 * math.radians(fov_deg)
    return tuple(float(a) for a in np.linspace(-half, half, beams))


def _ring(beams: int) -> tuple[float, ...]:
    """A ring mounted as ``-pi + i 2 pi / beams``: evenly spaced and increasing (CARMEN-writable)."""
    return tuple(-math.pi + i * (2.0 * math.pi / beams) for i in range(beams))


_SICK_DS = "SICK LMS200 technical description: "
_POLAROID_DS = "Polaroid 6500 Series Sonar Ranging Module datasheet: "
_SHARP_DS = "Sharp GP2D12 datasheet: "
_HOKUYO_DS = "Hokuyo URG-04LX specification sheet: "
_NOMAD = "Nomadic Technologies Nomad 200 user's guide: ring of 16 sonars and 16 IR sensors"

_CATALOGUE: tuple[SensorSpec, ...] = (
    SensorSpec(
        name="sick_lms200",
        label="SICK LMS 200-30106 scanning laser rangefinder",
        beams=181,
        rate_hz=75.0,
        angle_noise=0.0,
        beam_width=0.0022,
        max_range=8.0,
        range_noise=0.015,
        eps_empty=0.001,
        eps_full=0.01,
        angles=_fan(181, 180.0),
        min_range=0.0,
        sources=(
            ("beams", _SICK_DS + "180 deg field of view at 1 deg angular resolution"),
            ("rate_hz", _SICK_DS + "75 Hz scan rate at 1 deg resolution (500 kBd interface)"),
            ("angle_noise", "assumed 0: encoder-timed beam angles, error far below the 1 deg spacing"),
            (
                "beam_width",
                _SICK_DS + "beam divergence 4.4 mrad (0.25 deg) full angle: Delta_beta = 2.2 mrad",
            ),
            ("max_range", _SICK_DS + "8 m measuring range in mm mode (80 m in cm mode)"),
            ("range_noise", _SICK_DS + "systematic error +-15 mm in mm mode (1 to 8 m)"),
            (
                "eps_empty",
                "assumed: spurious returns (dust, mixed pixels) are rare indoors, Ye & Borenstein, ICRA 2002",
            ),
            ("eps_full", "assumed: missed returns on dark or specular surfaces, Ye & Borenstein, ICRA 2002"),
        ),
    ),
    SensorSpec(
        name="polaroid_6500",
        label="Polaroid 6500 series SONAR ranging module (ring of 16)",
        beams=16,
        rate_hz=1.0,
        angle_noise=0.0,
        beam_width=math.radians(12.5),
        max_range=10.7,
        range_noise=0.03,
        eps_empty=0.01,
        eps_full=0.25,
        angles=_ring(16),
        min_range=0.15,
        sources=(
            ("beams", _NOMAD + " (the usual ring mounting of this module)"),
            ("rate_hz", "65 ms echo time at 10.7 m, 16 transducers fired in turn: about 1 ring per second"),
            ("angle_noise", "assumed 0: fixed transducers"),
            (
                "beam_width",
                _POLAROID_DS + "main lobe about 25 deg (-3 dB), 600-series transducer: Delta_beta = 12.5 deg",
            ),
            ("max_range", _POLAROID_DS + "range 6 in to 35 ft (0.15 to 10.7 m)"),
            (
                "range_noise",
                _POLAROID_DS + "accuracy +-1 % of the reading; the model has one sigma_r: "
                "taken at 3 m, a typical indoor range (+-0.1 m at 10 m)",
            ),
            ("eps_empty", "assumed: crosstalk and side-lobe echoes, Leonard & Durrant-Whyte 1992"),
            (
                "eps_full",
                "Leonard & Durrant-Whyte 1992: specular walls beyond about 15 deg incidence "
                "return no echo; 0.25 as a typical indoor rate",
            ),
        ),
    ),
    SensorSpec(
        name="sharp_gp2d12",
        label="Sharp GP2D12 infrared rangefinder (ring of 16)",
        beams=16,
        rate_hz=26.0,
        angle_noise=0.0,
        beam_width=math.radians(2.5),
        max_range=0.8,
        range_noise=0.02,
        eps_empty=0.005,
        eps_full=0.02,
        angles=_ring(16),
        min_range=0.1,
        sources=(
            ("beams", _NOMAD + " (ring of IR rangefinders)"),
            ("rate_hz", _SHARP_DS + "measurement period 38.3 +- 9.6 ms (26 Hz)"),
            ("angle_noise", "assumed 0: fixed sensors"),
            (
                "beam_width",
                "about 5 deg full angle (the emitter spot is ~7 cm wide at 80 cm): Delta_beta = 2.5 deg",
            ),
            ("max_range", _SHARP_DS + "measuring distance 10 to 80 cm"),
            ("range_noise", "about 2 cm at 80 cm from the output-voltage resolution of the datasheet curve"),
            ("eps_empty", "assumed: rare ambient-light spikes (the sensor modulates its emitter)"),
            (
                "eps_full",
                _SHARP_DS + "reflectivity-independent triangulation; assumed 0.02 for black or "
                "glancing surfaces",
            ),
        ),
    ),
    SensorSpec(
        name="hokuyo_urg04lx",
        label="Hokuyo URG-04LX scanning laser rangefinder",
        beams=683,
        rate_hz=10.0,
        angle_noise=0.0,
        beam_width=math.radians(0.18),
        max_range=4.0,
        range_noise=0.04,
        eps_empty=0.002,
        eps_full=0.02,
        angles=_fan(683, 240.0),
        min_range=0.02,
        sources=(
            ("beams", _HOKUYO_DS + "240 deg at 0.352 deg resolution: 683 steps"),
            ("rate_hz", _HOKUYO_DS + "100 ms per scan"),
            ("angle_noise", "assumed 0: encoder-timed beam angles"),
            (
                "beam_width",
                "assumed one angular step (0.36 deg) full angle, Delta_beta = 0.18 deg; spots of this order, "
                "Kneip et al. 2009 'Characterization of the compact Hokuyo URG-04LX'",
            ),
            ("max_range", _HOKUYO_DS + "detection range 0.02 to 4 m"),
            ("range_noise", _HOKUYO_DS + "+-10 mm to 1 m, +-1 % of the reading beyond (40 mm at 4 m)"),
            ("eps_empty", "assumed: occasional spurious points at edges (Kneip et al. 2009)"),
            ("eps_full", "Kneip et al. 2009: dropouts on dark surfaces; assumed 0.02"),
        ),
    ),
    SensorSpec(
        name="ir_ring5",
        label="Five Sharp GP2D12 IR rangefinders at -90, -45, 0, 45, 90 deg",
        beams=5,
        rate_hz=26.0,
        angle_noise=0.0,
        beam_width=math.radians(2.5),
        max_range=0.8,
        range_noise=0.02,
        eps_empty=0.005,
        eps_full=0.02,
        angles=tuple(math.radians(a) for a in (-90.0, -45.0, 0.0, 45.0, 90.0)),
        min_range=0.1,
        sources=(
            ("beams", "Beevers and Huang's sparse-sensing robot: 5 readings per scan instead of 180"),
            ("angles", "five IR sensors across the front half, 45 deg apart (slides: infrared array)"),
            ("rate_hz", _SHARP_DS + "measurement period 38.3 ms, all five fired together"),
            ("angle_noise", "as sharp_gp2d12"),
            ("beam_width", "as sharp_gp2d12"),
            ("max_range", _SHARP_DS + "measuring distance 10 to 80 cm"),
            ("range_noise", "as sharp_gp2d12"),
            ("eps_empty", "as sharp_gp2d12"),
            ("eps_full", "as sharp_gp2d12"),
        ),
    ),
    SensorSpec(
        name="laser_ring5",
        label="Five beams of a SICK LMS 200 at -90, -45, 0, 45, 90 deg, limited to 5 m",
        beams=5,
        rate_hz=10.0,
        angle_noise=0.0,
        beam_width=0.0022,
        max_range=5.0,
        range_noise=0.015,
        eps_empty=0.001,
        eps_full=0.01,
        angles=tuple(math.radians(a) for a in (-90.0, -45.0, 0.0, 45.0, 90.0)),
        min_range=0.0,
        sources=(
            (
                "beams",
                "Beevers and Huang's multiscan experiments: laser scans subsampled to 5 readings per scan "
                "(instead of 180), standing in for an IR array",
            ),
            ("angles", "as ir_ring5: across the front half, 45 deg apart"),
            ("rate_hz", "assumed: 10 scans per second (the simulator's and typical logs' rate)"),
            ("angle_noise", "as sick_lms200"),
            ("beam_width", "as sick_lms200"),
            (
                "max_range",
                "assumed 5 m: a longer-range IR array (e.g. Sharp GP2Y0A710K, 1-5.5 m); the 0.8 m "
                "GP2D12 of ir_ring5 sees a wall in under 10 % of the readings on the exploring trajectory",
            ),
            ("range_noise", "as sick_lms200"),
            ("eps_empty", "as sick_lms200"),
            ("eps_full", "as sick_lms200"),
        ),
    ),
    SensorSpec(
        name="bearing_only",
        label="Bearing-only sensor (monocular camera, 60 deg field of view)",
        beams=32,
        rate_hz=10.0,
        angle_noise=math.radians(0.25),
        beam_width=math.radians(0.25),
        max_range=8.0,
        range_noise=8.0,
        eps_empty=0.01,
        eps_full=0.05,
        angles=_fan(32, 60.0),
        min_range=0.0,
        sources=(
            ("beams", "assumed: 32 bearing columns over a 60 deg monocular field of view"),
            ("rate_hz", "assumed: 10 frames per second"),
            ("angle_noise", "assumed: half a degree of bearing uncertainty (feature localisation)"),
            ("beam_width", "assumed: 0.5 deg per column (Delta_beta = 0.25 deg)"),
            ("max_range", "assumed: features usable up to 8 m indoors"),
            (
                "range_noise",
                "no range information (slides: 'bearing only'): the range error bound is the "
                "whole range, sigma_r = r+",
            ),
            ("eps_empty", "assumed: spurious features"),
            ("eps_full", "assumed: untextured obstacles give no feature"),
        ),
    ),
    SensorSpec(
        name="range_only",
        label="Range-only sensor (RF signal strength)",
        beams=1,
        rate_hz=10.0,
        angle_noise=0.0,
        beam_width=math.pi,
        max_range=5.0,
        range_noise=0.5,
        eps_empty=0.001,
        eps_full=0.05,
        angles=(0.0,),
        min_range=0.0,
        sources=(
            ("beams", "one omnidirectional reading (slides: 'no bearing information (range only)')"),
            ("rate_hz", "assumed: 10 readings per second"),
            ("angle_noise", "0: no bearing is reported at all"),
            ("beam_width", "pi (half-angle): the beam covers every direction"),
            ("max_range", "assumed: 5 m (slides: mid-range)"),
            (
                "range_noise",
                "assumed: 0.5 m (slides: inaccurate); RSSI ranging errors of metres, Patwari et al. 2005",
            ),
            ("eps_empty", "assumed"),
            ("eps_full", "assumed: RF passes some obstacles"),
        ),
    ),
)

_BY_NAME = {s.name: s for s in _CATALOGUE}

RATE_CELL = 0.1
"""Cell size (m) the misclassification rates refer to (Beevers and Huang's rates are per cell): the
analysis uses them as they are on cells of this size; the simulator rescales them to its grid."""

if tuple(_BY_NAME) != SENSOR_NAMES:  # the config validates sim.sensor against its copy of the keys
    raise RuntimeError(f"slam2d.config.sim.SENSOR_NAMES {SENSOR_NAMES} != the catalogue {tuple(_BY_NAME)}")

SEED_REAL_SENSORS: tuple[str, ...] = ("sick_lms200", "polaroid_6500", "sharp_gp2d12")
"""The three real sensors the slides compare (laser, sonar, IR)."""

LASER_REFERENCE = "sick_lms200"
"""The sensor Beevers and Huang's laser-normalized running time is measured against."""


def sensor_spec(name: str) -> SensorSpec:
    """The catalogue entry ``name``; :class:`ConfigError` naming the valid names otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ConfigError("sensor", f"unknown sensor '{name}' (valid: {', '.join(SENSOR_NAMES)})") from None


def all_sensors() -> tuple[SensorSpec, ...]:
    """Every catalogue entry, in catalogue order."""
    return _CATALOGUE
