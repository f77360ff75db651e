r"""Machine parameters: typed, frozen dataclasses loaded from a versioned TOML file.

The defaults ship as ``model/data/shearer-default.toml`` (values and sources in
``shared/design/physics.md``). Every value is SI. A parameter set is valid once built:
each dataclass checks its own fields in ``__post_init__`` and :func:`load_params`
reports the file, the key and the line of anything wrong.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np

from .errors import ParamsError

__all__ = [
    "FORMAT_VERSION",
    "MAX_SETTINGS_FILE_BYTES",
    "AccelerometerParams",
    "ArmParams",
    "ChassisParams",
    "CutterMotorParams",
    "CuttingParams",
    "DrivesParams",
    "DrumParams",
    "EnvironmentParams",
    "FaultParams",
    "GeologyParams",
    "HaulageParams",
    "HydraulicsParams",
    "SeamParams",
    "SensorParams",
    "SensorToleranceParams",
    "ShearerParams",
    "ShiftParams",
    "SimulationParams",
    "SkidParams",
    "StrainParams",
    "TemperatureParams",
    "ToleranceParams",
    "Transducer",
    "default_params_path",
    "load_params",
    "read_settings_file",
]

#: The parameter-file layout this code writes and reads.
FORMAT_VERSION = 3
#: Older layouts it still reads: version 2 has no [tolerance], [sensor_tolerance] or
#: [temperature] (the built-in ones stand in for them, see :func:`load_params`).
READABLE_VERSIONS = (2, 3)
#: The sections version 3 added.
_V3_SECTIONS = ("tolerance", "sensor_tolerance", "temperature")

Constraint = Literal["positive", "nonnegative", "fraction", "any", "count"]

#: Largest parameter or calibration file read [bytes]: the shipped parameter file is
#: about 10 kB; a file a hundred times that is not one, and reading stops there rather
#: than filling memory.
MAX_SETTINGS_FILE_BYTES = 1 << 20

# Physical ranges (lo, hi, why) of the values whose absurd settings would otherwise
# exhaust memory or time, or turn the physics meaningless, before any check saw them.
GRAVITY_RANGE = (9.7, 9.9, "gravity at the Earth's surface or in a mine")
FRICTION_RANGE = (0.0, 1.0, "skid friction on conveyor pans is 0.1 to 0.6")
DRUM_DIAMETER_RANGE = (0.5, 4.0, "shearer drums are 0.9 to 2.7 m")
WEB_RANGE = (0.2, 2.0, "shearer webs are 0.5 to 1.2 m")
LINES_RANGE = (1, 64, "a drum carries a few dozen cutting lines; its picks are modelled "
                      "one by one")
DRUM_SPEED_RANGE = (0.5, 20.0, "drums turn at 20 to 60 rpm, 2 to 6 rad/s")
SEAM_HEIGHT_RANGE = (0.5, 8.0, "longwall seams are 1 to 6 m high")
FACE_LENGTH_RANGE = (10.0, 1000.0, "longwall faces are 100 to 450 m; the simulated face "
                                   "is a grid along it")
SIM_STEP_RANGE = (1e-5, 1e-2, "the simulator's cost grows as 1/step; above 10 ms its RK4 "
                              "step is longer than the skid contact's period")
SIM_BLOCK_RANGE = (0.1, 600.0, "the samples of a block are held in memory")
RATE_RANGE = (0.1, 10_000.0, "no sensor of the machine samples above 10 kHz; logs grow "
                             "with the rate")
GRID_STEP_RANGE = (1e-3, 1.0, "the geology grid holds face_length / grid_step points")
SHIFT_RANGE = (1.0, 86_400.0, "a shift is up to 12 h; an 8-hour log is 3.7 GB")


def _p(constraint: Constraint = "positive", doc: str = "", *,
       within: tuple[float, float, str] | None = None) -> Any:
    """A dataclass field carrying its validity constraint and description.

    ``within`` is ``(lo, hi, why)``: the physical range of the value, inclusive, and
    the reason for it. A value outside is refused (a unit error, a typo, or a size
    that would exhaust memory or time before any physics could be wrong).
    """
    return field(metadata={"constraint": constraint, "doc": doc, "within": within})


def _check(obj: object) -> None:
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        kind: Constraint = f.metadata.get("constraint", "any")
        if kind == "count" and (not isinstance(value, int) or isinstance(value, bool)
                                or value < 1):
            raise ValueError(f"{f.name} must be a whole number >= 1, got {value!r}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{f.name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{f.name} must be finite, got {value!r}")
        if kind == "positive" and value <= 0:
            raise ValueError(f"{f.name} must be > 0, got {value!r}")
        if kind == "nonnegative" and value < 0:
            raise ValueError(f"{f.name} must be >= 0, got {value!r}")
        if kind == "fraction" and not 0 <= value <= 1:
            raise ValueError(f"{f.name} must lie in [0, 1], got {value!r}")
        within = f.metadata.get("within")
        if within is not None and not within[0] <= value <= within[1]:
            lo, hi, why = within
            raise ValueError(f"{f.name} must lie in [{lo:g}, {hi:g}] ({why}), got {value!r}")


class _Section:
    def __post_init__(self) -> None:
        _check(self)


@dataclass(frozen=True, slots=True)
class ChassisParams(_Section):
    """Chassis rigid body and geometry (paper Table 1, Fig. 2)."""

    M_c: float = _p(doc="chassis mass [kg]")
    J_c: float = _p(doc="chassis inertia about its CM [kg m^2]")
    M_h: float = _p("nonnegative", "haulage drive inertia reflected to the sprocket [kg]")
    P: float = _p(doc="CM to arm pivots, horizontal [m]")
    Q: float = _p("any", "CM to arm pivots, vertical [m]")
    S_s: float = _p(doc="CM to skids, horizontal [m]")
    R_s: float = _p("any", "CM to skids, vertical [m]")
    R_h: float = _p("any", "CM to sprocket pitch line, vertical [m]")


@dataclass(frozen=True, slots=True)
class ArmParams(_Section):
    """Ranging arm and cutter drive (paper Table 1)."""

    M_a: float = _p(doc="arm + drum mass [kg]")
    J_a: float = _p(doc="arm inertia about its CM [kg m^2]")
    J_d: float = _p(doc="cutter drive inertia reflected to the drum [kg m^2]")
    K_r: float = _p("any", "pivot to arm CM, radial [m]")
    K_theta: float = _p("any", "pivot to arm CM, tangential [m]")
    L_r: float = _p(doc="pivot to drum axis, radial [m]")
    L_theta: float = _p("any", "pivot to drum axis, tangential [m]")


@dataclass(frozen=True, slots=True)
class EnvironmentParams(_Section):
    g: float = _p(doc="gravity [m/s^2]", within=GRAVITY_RANGE)
    mu: float = _p("nonnegative", "skid friction coefficient [-]", within=FRICTION_RANGE)


@dataclass(frozen=True, slots=True)
class AccelerometerParams(_Section):
    """Chassis accelerometer positions (Eq. 32, errata)."""

    S_a: float = _p(doc="horizontal offset from the CM [m]")
    R_al: float = _p("any", "left accelerometer height [m]")
    R_ar: float = _p("any", "right accelerometer height [m]")


@dataclass(frozen=True, slots=True)
class StrainParams(_Section):
    """Nominal strain gains, Eq. (23) [N per unit strain]."""

    K_eps_c: float = _p()
    K_eps_l: float = _p()
    K_eps_r: float = _p()

    def as_array(self) -> np.ndarray:
        return np.array([self.K_eps_c, self.K_eps_l, self.K_eps_r])

    def gains(self) -> tuple[float, float, float]:
        """``(K_eps_c, K_eps_l, K_eps_r)``."""
        return (self.K_eps_c, self.K_eps_l, self.K_eps_r)


@dataclass(frozen=True, slots=True)
class DrumParams(_Section):
    diameter: float = _p(doc="pick-tip diameter [m]", within=DRUM_DIAMETER_RANGE)
    web: float = _p(doc="web depth [m]", within=WEB_RANGE)
    vane_lines: int = _p("count", "vane cutting lines", within=LINES_RANGE)
    ring_lines: int = _p("count", "end-ring cutting lines", within=LINES_RANGE)
    ring_fraction: float = _p("fraction", "share of the web cut by the end ring")
    vane_wrap: float = _p("nonnegative", "vane wrap angle over the web [rad]")
    speed: float = _p(doc="nominal drum speed under load [rad/s]", within=DRUM_SPEED_RANGE)

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter


@dataclass(frozen=True, slots=True)
class CuttingParams(_Section):
    K_c_coal: float = _p(doc="specific cutting coefficient of coal [J/m^3]")
    ratio_shale: float = _p()
    ratio_sandstone: float = _p()
    r_n_coal: float = _p("nonnegative")
    r_n_rock: float = _p("nonnegative")
    r_n_worn: float = _p("nonnegative")
    F_edge: float = _p("nonnegative", "edge force per engaged pick [N]")
    hardness_cov: float = _p("nonnegative")
    hardness_length: float = _p()
    chip_cov: float = _p("nonnegative")


@dataclass(frozen=True, slots=True)
class SeamParams(_Section):
    height: float = _p(doc="seam height [m]", within=SEAM_HEIGHT_RANGE)
    face_length: float = _p(doc="face length [m]", within=FACE_LENGTH_RANGE)
    shield_pitch: float = _p(doc="shield (roof support) pitch along the face [m]")
    shields: int = _p("count", "shields on the face, numbered from the maingate")


@dataclass(frozen=True, slots=True)
class CutterMotorParams(_Section):
    rated_power: float = _p(doc="[W]")
    sync_speed: float = _p(doc="synchronous motor speed [rad/s]")
    gear_ratio: float = _p()
    rated_slip: float = _p("fraction")
    breakdown_ratio: float = _p()
    torque_lag: float = _p(doc="[s]")

    @property
    def rated_torque_drum(self) -> float:
        """Rated torque at the drum [N m]."""
        rated_speed = self.sync_speed * (1.0 - self.rated_slip) / self.gear_ratio
        return self.rated_power / rated_speed


@dataclass(frozen=True, slots=True)
class HaulageParams(_Section):
    cut_speed: float = _p(doc="[m/s]")
    flit_speed: float = _p(doc="[m/s]")
    sump_speed_ratio: float = _p("fraction")
    speed_gain: float = _p(doc="[N s/m]")
    speed_integral: float = _p("nonnegative", "[N/m]")
    force_lag: float = _p(doc="[s]")
    max_force: float = _p(doc="[N]")
    load_control_start: float = _p()
    load_control_gain: float = _p("nonnegative")
    load_control_band: float = _p("fraction")


@dataclass(frozen=True, slots=True)
class HydraulicsParams(_Section):
    stiffness: float = _p(doc="[N m/rad]")
    damping: float = _p("nonnegative", "[N m s/rad]")
    ram_rate: float = _p(doc="[rad/s]")


@dataclass(frozen=True, slots=True)
class SkidParams(_Section):
    stiffness: float = _p(doc="[N/m]")
    damping: float = _p("nonnegative", "[N s/m]")
    stiction_speed: float = _p(doc="[m/s]")


@dataclass(frozen=True, slots=True)
class SensorParams(_Section):
    gyro_density: float = _p()
    gyro_rate: float = _p(doc="[Hz]", within=RATE_RANGE)
    accel_density: float = _p()
    accel_rate: float = _p(doc="[Hz]", within=RATE_RANGE)
    ins_velocity_sd: float = _p()
    ins_rate: float = _p(doc="[Hz]", within=RATE_RANGE)
    haulage_speed_sd: float = _p()
    haulage_force_sd: float = _p()
    haulage_rate: float = _p(doc="[Hz]", within=RATE_RANGE)
    drum_speed_sd: float = _p()
    drum_angle_sd: float = _p()
    drive_torque_sd: float = _p()
    cutter_rate: float = _p(doc="[Hz]", within=RATE_RANGE)
    cylinder_moment_sd: float = _p()
    arm_angle_sd: float = _p()
    hydraulics_rate: float = _p(doc="[Hz]", within=RATE_RANGE)
    inclinometer_density: float = _p()
    inclinometer_rate: float = _p(doc="[Hz]", within=RATE_RANGE)
    strain_sd: float = _p(doc="[microstrain]")
    strain_rate: float = _p(doc="[Hz]", within=RATE_RANGE)
    position_rate: float = _p(doc="shearer position system (maingate distance, shield) [Hz]",
                              within=RATE_RANGE)

    @property
    def gyro_sd(self) -> float:
        return self.gyro_density * math.sqrt(self.gyro_rate)

    @property
    def accel_sd(self) -> float:
        return self.accel_density * math.sqrt(self.accel_rate)

    @property
    def inclinometer_sd(self) -> float:
        return self.inclinometer_density * math.sqrt(self.inclinometer_rate)


def _tol(scale: Literal["relative", "absolute"], doc: str) -> Any:
    """A tolerance field: a 1-sigma relative to the nominal value, or in SI units."""
    return field(metadata={"constraint": "nonnegative", "doc": doc, "scale": scale})


@dataclass(frozen=True, slots=True)
class ToleranceParams(_Section):
    """How far a real machine is from its catalogue figures: one standard deviation each.

    physics.md "The machine as it is, not as the catalogue says". A ``relative`` field
    is a fraction of the nominal value, an ``absolute`` one is in metres. The skid
    friction is a range, not a sigma: along the face and over a shift it takes values in
    ``[mu_min, mu_max]`` with its median at ``[environment].mu`` (see :meth:`mu_sd`).
    """

    M_c: float = _tol("relative", "chassis mass [-]")
    M_a: float = _tol("relative", "arm + drum mass [-]")
    J_c: float = _tol("relative", "chassis inertia [-]")
    J_a: float = _tol("relative", "arm inertia [-]")
    J_d: float = _tol("relative", "cutter drive inertia [-]")
    M_h: float = _tol("relative", "haulage drive reflected mass [-]")
    P: float = _tol("absolute", "pivot offset [m]")
    Q: float = _tol("absolute", "pivot offset [m]")
    L_r: float = _tol("absolute", "pivot to drum axis [m]")
    S_s: float = _tol("absolute", "CM to skids [m]")
    R_s: float = _tol("absolute", "CM to skids [m]")
    R_h: float = _tol("absolute", "CM to sprocket [m]")
    L_theta: float = _tol("relative", "pivot to drum axis, tangential [-]")
    K_r: float = _tol("relative", "pivot to arm CM, radial [-]")
    K_theta: float = _tol("relative", "pivot to arm CM, tangential [-]")
    mu_min: float = _p("nonnegative", "least skid friction along the face [-]")
    mu_max: float = _p("positive", "largest skid friction along the face [-]")
    mu_length: float = _p("positive", "correlation length of the friction along the face [m]")
    mu_drift_share: float = _p("fraction", "share of the friction's variation that drifts "
                                           "over time rather than along the face [-]")
    mu_drift_time: float = _p("positive", "correlation time of the drift [s]")

    def __post_init__(self) -> None:
        _check(self)
        if not self.mu_min < self.mu_max:
            raise ValueError(f"mu_max must exceed mu_min ({self.mu_min!r}), got "
                             f"{self.mu_max!r}")

    @staticmethod
    def parameter_names() -> tuple[str, ...]:
        """The rigid-body parameters that carry a tolerance (``mu`` aside)."""
        return tuple(f.name for f in fields(ToleranceParams) if "scale" in f.metadata)

    def sd(self, name: str, nominal: float) -> float:
        """1-sigma of parameter ``name`` in SI units, given its nominal value."""
        f = next(f for f in fields(self) if f.name == name and "scale" in f.metadata)
        value = float(getattr(self, name))
        return value * abs(nominal) if f.metadata["scale"] == "relative" else value

    def mu_latent_mean(self, mu_nominal: float) -> float:
        r"""The mean ``m`` of the unit Gaussian ``Z`` behind the friction field.

        The friction is :math:`\mu = \mu_{min} + (\mu_{max} - \mu_{min}) \Phi(Z)`,
        :math:`Z \sim N(m, 1)`, so it stays inside the range and its median is the
        nominal value: :math:`m = \Phi^{-1}((\mu - \mu_{min}) / (\mu_{max} - \mu_{min}))`.
        """
        from statistics import NormalDist

        share = (mu_nominal - self.mu_min) / (self.mu_max - self.mu_min)
        return NormalDist().inv_cdf(share)

    def mu_sd(self, mu_nominal: float) -> float:
        """Standard deviation of the friction about the field's distribution (quadrature)."""
        m = self.mu_latent_mean(mu_nominal)
        z, w = np.polynomial.hermite_e.hermegauss(64)
        w = w / w.sum()
        phi = np.array([0.5 * (1.0 + math.erf((m + zi) / math.sqrt(2.0))) for zi in z])
        mu = self.mu_min + (self.mu_max - self.mu_min) * phi
        mean = float(w @ mu)
        return float(math.sqrt(w @ (mu - mean) ** 2))


@dataclass(frozen=True, slots=True)
class SensorToleranceParams(_Section):
    """Transducer errors beyond white noise: gains, zeros, biases, drift (1-sigma each).

    physics.md "The machine as it is" and domain-facts.md section 6. Zeros of the drive
    torques, haulage forces and cylinder moments are fractions of their full scale; the
    rest is SI (rad, m/s^2, rad/s) or microstrain as named. The strain gains' tolerance
    is ``[faults].strain_gain_sd`` (it predates this section).
    """

    drive_torque_fs: float = _p(doc="drive torque full scale at the drum [N m]")
    drive_torque_gain: float = _p("nonnegative", "gain error [-]")
    drive_torque_zero: float = _p("nonnegative", "zero error [of full scale]")
    haulage_force_fs: float = _p(doc="haulage force full scale per drive [N]")
    haulage_force_gain: float = _p("nonnegative", "gain error [-]")
    haulage_force_zero: float = _p("nonnegative", "zero error [of full scale]")
    cylinder_moment_fs: float = _p(doc="cylinder moment full scale [N m]")
    cylinder_moment_gain: float = _p("nonnegative", "gain error [-]")
    cylinder_moment_zero: float = _p("nonnegative", "zero error [of full scale]")
    cylinder_seal: float = _p("nonnegative", "seal friction against the ram motion "
                                             "[of full scale]")
    seal_speed: float = _p(doc="ram speed over which the seal friction reverses [rad/s]")
    arm_angle_zero: float = _p("nonnegative", "arm angle zero error [rad]")
    inclinometer_zero: float = _p("nonnegative", "inclinometer zero error [rad]")
    accel_bias: float = _p("nonnegative", "accelerometer bias at the ambient "
                                          "temperature [m/s^2]")
    accel_scale: float = _p("nonnegative", "accelerometer scale error [-]")
    accel_tempco: float = _p("nonnegative", "accelerometer offset tempco [m/s^2/K]")
    gyro_bias: float = _p("nonnegative", "gyro bias [rad/s]")
    strain_zero: float = _p("nonnegative", "strain zero after installation [microstrain]")
    strain_tempco_min: float = _p("nonnegative", "least thermal drift of a strain zero "
                                                 "[microstrain/K]")
    strain_tempco_max: float = _p("nonnegative", "largest thermal drift [microstrain/K]")

    def __post_init__(self) -> None:
        _check(self)
        if self.strain_tempco_max < self.strain_tempco_min:
            raise ValueError(f"strain_tempco_max must be >= strain_tempco_min "
                             f"({self.strain_tempco_min!r}), got {self.strain_tempco_max!r}")


@dataclass(frozen=True, slots=True)
class TemperatureParams(_Section):
    """The machine's temperature over a shift: a first-order thermal model.

    physics.md: 15 deg C rising to 35 deg C while cutting, falling in stops. The
    temperature relaxes with ``time_constant`` towards ``cutting`` while a cutter drive
    runs and towards ``ambient`` otherwise; a log starts at ``ambient``.
    """

    ambient: float = _p("any", "ambient (and start) temperature [deg C]")
    cutting: float = _p("any", "temperature the machine approaches while cutting [deg C]")
    time_constant: float = _p(doc="heating and cooling time constant [s]")


@dataclass(frozen=True, slots=True)
class ParameterTolerance:
    """A physical parameter as the estimator knows it: nominal value and 1-sigma (SI)."""

    name: str
    nominal: float
    sd: float


@dataclass(frozen=True, slots=True)
class Transducer:
    """A logged transducer's error beyond its white noise, one standard deviation each.

    ``gain_sd`` is a fraction of the reading; ``zero_sd`` is in the channel's SI unit
    (``unit``; strain in microstrain as logged). ``drift_sd`` is the zero's drift per
    kelvin of machine temperature (same unit per K; 0 where none is modelled).
    """

    name: str
    unit: str
    gain_sd: float
    zero_sd: float
    drift_sd: float = 0.0


# --- simulator-only sections (sim/); the estimator and calibration never read them ---


@dataclass(frozen=True, slots=True)
class SimulationParams(_Section):
    """Integration and recording (sim/: step justified in :mod:`sim._kernels`)."""

    step: float = _p(doc="fixed integration step [s]", within=SIM_STEP_RANGE)
    block: float = _p(doc="simulated time integrated per compiled call, then logged [s]",
                      within=SIM_BLOCK_RANGE)
    truth_rate: float = _p(doc="rate of the /truth/forces and /truth/state channels [Hz]",
                           within=RATE_RANGE)
    start_epoch_s: float = _p("nonnegative", "log time of t = 0, UTC seconds since 1970")


@dataclass(frozen=True, slots=True)
class GeologyParams(_Section):
    """The face the simulator cuts: pans, horizons, out-of-seam bands (physics.md)."""

    grid_step: float = _p(doc="along-face resolution of horizons and hardness [m]",
                          within=GRID_STEP_RANGE)
    pan_height: float = _p(doc="skid contact (pan top) above the mining floor [m]")
    pan_length: float = _p(doc="conveyor pan length [m]")
    pan_step_sd: float = _p("nonnegative", "vertical misalignment at pan joints, sd [m]")
    floor_amplitude: float = _p("nonnegative", "floor undulation amplitude along the face [m]")
    floor_wavelength: float = _p(doc="floor undulation wavelength [m]")
    horizon_margin: float = _p("nonnegative", "coal left against roof and floor horizons [m]")
    band_fraction_min: float = _p("fraction", "least face share with rock contact [-]")
    band_fraction_max: float = _p("fraction", "largest face share with rock contact [-]")
    band_depth_min: float = _p(doc="thinnest rock band reached by a drum [m]")
    band_depth_max: float = _p(doc="thickest rock band reached by a drum [m]")
    band_length_min: float = _p(doc="shortest band along the face [m]")
    band_length_max: float = _p(doc="longest band along the face [m]")
    band_taper: float = _p(doc="length over which a band's depth ramps in and out [m]")
    sandstone_fraction: float = _p("fraction", "share of bands in sandstone (rest shale) [-]")
    ply_thickness: float = _p(doc="vertical correlation length of the coal's plies [m]")
    ply_share: float = _p("fraction", "share of the hardness log-variance across the plies [-]")


@dataclass(frozen=True, slots=True)
class DrivesParams(_Section):
    """Drive-controller details the simulator needs beyond [cutter_motor] and [haulage]."""

    haulage_accel: float = _p(doc="haulage speed reference ramp [m/s^2]")
    load_control_lag: float = _p(doc="filter on the cutter load seen by load control [s]")
    horizon_gain: float = _p(doc="horizon control: ram speed per arm angle error [1/s]")
    brake_torque: float = _p(doc="cutter drive brake torque at the drum, drive off [N m]")
    brake_speed: float = _p(doc="drum speed where the brake reaches full torque [rad/s]")


@dataclass(frozen=True, slots=True)
class FaultParams(_Section):
    """Machine variation and faults: lost picks, wear, strain gains, contact labels."""

    lost_pick_rate: float = _p("nonnegative", "lost picks per drum per 8 h shift [-]")
    wear_energy: float = _p(doc="cutting energy that wears a drum's picks fully [J]")
    strain_gain_sd: float = _p("nonnegative", "true over nominal strain gain, sd [-]")
    strain_gain_max: float = _p("fraction", "largest deviation of a true strain gain [-]")
    contact_min_depth: float = _p(doc="rock penetration that starts an out-of-seam event [m]")
    contact_gap: float = _p(doc="rock-free time that ends an out-of-seam event [s]")


@dataclass(frozen=True, slots=True)
class ShiftParams(_Section):
    """Structure of a production shift (physics.md "A shift", domain-facts 1.3)."""

    duration: float = _p(doc="shift length [s]", within=SHIFT_RANGE)
    snake_length: float = _p(doc="sump-in snake length [m]")
    turnaround_min: float = _p(doc="[s]")
    turnaround_max: float = _p(doc="[s]")
    stop_rate: float = _p("nonnegative", "unplanned stops per hour of cutting [1/h]")
    stop_min: float = _p(doc="[s]")
    stop_max: float = _p(doc="[s]")
    break_start: float = _p("nonnegative", "crib break start into the shift [s]")
    break_duration: float = _p("nonnegative", "[s]")
    end_margin: float = _p(doc="least distance of the chassis CM from either face end [m]")


_SECTIONS: dict[str, type[_Section]] = {
    "chassis": ChassisParams,
    "arm": ArmParams,
    "environment": EnvironmentParams,
    "accelerometers": AccelerometerParams,
    "strain": StrainParams,
    "drum": DrumParams,
    "cutting": CuttingParams,
    "seam": SeamParams,
    "cutter_motor": CutterMotorParams,
    "haulage": HaulageParams,
    "hydraulics": HydraulicsParams,
    "skids": SkidParams,
    "sensors": SensorParams,
    "tolerance": ToleranceParams,
    "sensor_tolerance": SensorToleranceParams,
    "temperature": TemperatureParams,
    "simulation": SimulationParams,
    "geology": GeologyParams,
    "drives": DrivesParams,
    "faults": FaultParams,
    "shift": ShiftParams,
}


@dataclass(frozen=True, slots=True)
class ShearerParams:
    """A complete, validated machine description."""

    name: str
    format_version: int
    chassis: ChassisParams
    arm: ArmParams
    environment: EnvironmentParams
    accelerometers: AccelerometerParams
    strain: StrainParams
    drum: DrumParams
    cutting: CuttingParams
    seam: SeamParams
    cutter_motor: CutterMotorParams
    haulage: HaulageParams
    hydraulics: HydraulicsParams
    skids: SkidParams
    sensors: SensorParams
    tolerance: ToleranceParams
    sensor_tolerance: SensorToleranceParams
    temperature: TemperatureParams
    simulation: SimulationParams
    geology: GeologyParams
    drives: DrivesParams
    faults: FaultParams
    shift: ShiftParams
    source: str = "<built-in>"
    digest: str = ""

    def replace(self, section: str, **changes: float) -> ShearerParams:
        """A copy with some keys of one section changed (validated again)."""
        new_section = dataclasses.replace(getattr(self, section), **changes)
        return dataclasses.replace(self, **{section: new_section})

    def to_dict(self) -> dict[str, Any]:
        """The parameter file content (for metadata records)."""
        out: dict[str, Any] = {"format_version": self.format_version, "name": self.name}
        for name in _SECTIONS:
            out[name] = dataclasses.asdict(getattr(self, name))
        return out

    def parameter_tolerances(self) -> dict[str, ParameterTolerance]:
        """Each uncertain physical parameter: nominal value and 1-sigma, SI.

        The rigid-body parameters of ``[tolerance]`` (chassis and arm) and the skid
        friction ``mu`` (its sd over the face's friction field, :meth:`ToleranceParams.mu_sd`).
        """
        tol = self.tolerance
        out: dict[str, ParameterTolerance] = {}
        for name in tol.parameter_names():
            section = self.chassis if hasattr(self.chassis, name) else self.arm
            nominal = float(getattr(section, name))
            out[name] = ParameterTolerance(name, nominal, tol.sd(name, nominal))
        mu = self.environment.mu
        out["mu"] = ParameterTolerance("mu", mu, tol.mu_sd(mu))
        return out

    def transducer_tolerances(self) -> dict[str, Transducer]:
        """Each kind of logged transducer: gain sd (fraction), zero sd and drift sd (SI).

        Kinds: ``drive_torque``, ``haulage_force``, ``cylinder_moment``, ``arm_angle``,
        ``inclinometer``, ``accelerometer``, ``gyro``, ``strain``. The cylinder moment's
        seal friction (a fixed ``[sensor_tolerance].cylinder_seal`` of full scale against
        the ram motion) and the accelerometers' drift (per K) are the named fields.
        """
        st = self.sensor_tolerance
        # a strain zero's drift magnitude is uniform in [min, max] with a random sign
        lo, hi = st.strain_tempco_min, st.strain_tempco_max
        strain_drift = math.sqrt((lo * lo + lo * hi + hi * hi) / 3.0)
        return {
            "drive_torque": Transducer("drive_torque", "N m", st.drive_torque_gain,
                                       st.drive_torque_zero * st.drive_torque_fs),
            "haulage_force": Transducer("haulage_force", "N", st.haulage_force_gain,
                                        st.haulage_force_zero * st.haulage_force_fs),
            "cylinder_moment": Transducer("cylinder_moment", "N m", st.cylinder_moment_gain,
                                          st.cylinder_moment_zero * st.cylinder_moment_fs),
            "arm_angle": Transducer("arm_angle", "rad", 0.0, st.arm_angle_zero),
            "inclinometer": Transducer("inclinometer", "rad", 0.0, st.inclinometer_zero),
            "accelerometer": Transducer("accelerometer", "m/s^2", st.accel_scale,
                                        st.accel_bias, st.accel_tempco),
            "gyro": Transducer("gyro", "rad/s", 0.0, st.gyro_bias),
            "strain": Transducer("strain", "microstrain", self.faults.strain_gain_sd,
                                 st.strain_zero, strain_drift),
        }

    def plant_vector(self) -> np.ndarray:
        """The rigid-body constants packed for compiled kernels (see :mod:`model.plant`)."""
        c, a, e, acc = self.chassis, self.arm, self.environment, self.accelerometers
        return np.array(
            [
                c.M_c, c.J_c, c.M_h, c.P, c.Q, c.S_s, c.R_s, c.R_h,
                a.M_a, a.J_a, a.J_d, a.K_r, a.K_theta, a.L_r, a.L_theta,
                e.g, e.mu, acc.S_a, acc.R_al, acc.R_ar,
            ],
            dtype=np.float64,
        )


def default_params_path() -> Path:
    """The parameter file shipped with the package."""
    return Path(str(resources.files("model") / "data" / "shearer-default.toml"))


def _line_of(text: str, section: str, key: str | None) -> int | None:
    """1-based line of ``key`` in ``[section]`` (or of the section header)."""
    current = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        header = re.match(r"^\[([^\]]+)\]", line)
        if header:
            current = header.group(1).strip()
            if key is None and current == section:
                return number
            continue
        if current == section and key is not None and re.match(rf"^{re.escape(key)}\s*=", line):
            return number
    return None


T = TypeVar("T", bound=_Section)


def _build(cls: type[T], table: Any, section: str, path: str, text: str) -> T:
    where = f"{path}"
    if not isinstance(table, dict):
        line = _line_of(text, section, None)
        at = f" (line {line})" if line else ""
        raise ParamsError(f"{where}: [{section}] must be a table{at}")
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    missing = [n for n in names if n not in table]
    if missing:
        line = _line_of(text, section, None)
        at = f" (section at line {line})" if line else ""
        raise ParamsError(f"{where}: missing key [{section}].{missing[0]}{at}")
    unknown = [k for k in table if k not in names]
    if unknown:
        line = _line_of(text, section, unknown[0])
        at = f", line {line}" if line else ""
        raise ParamsError(f"{where}: unknown key [{section}].{unknown[0]}{at}")
    try:
        return cls(**{n: table[n] for n in names})
    except (ValueError, TypeError) as err:
        bad = str(err).split(" ", 1)[0]
        line = _line_of(text, section, bad)
        at = f", line {line}" if line else ""
        raise ParamsError(f"{where}: [{section}].{err}{at}") from err


@functools.cache
def _builtin() -> ShearerParams:
    return load_params(None)


def load_params(path: str | Path | None = None) -> ShearerParams:
    """Load and validate a parameter file (the shipped defaults when ``path`` is None).

    Raises
    ------
    ParamsError
        The file is missing or unreadable, is not TOML, has the wrong
        ``format_version``, misses a key, has an unknown key, or holds an invalid
        value. The message names the file, the key and the line.

    Notes
    -----
    A version-2 file (before the tolerances) still loads: its ``[tolerance]``,
    ``[sensor_tolerance]`` and ``[temperature]`` are the built-in file's.
    """
    file = Path(path) if path is not None else default_params_path()
    shown = str(file) if path is not None else "built-in parameters"
    text = read_settings_file(file, "parameter file", ParamsError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ParamsError(f"{file}: not valid TOML: {err}") from err
    version = data.get("format_version")
    if version not in READABLE_VERSIONS:
        readable = " or ".join(str(v) for v in READABLE_VERSIONS)
        raise ParamsError(f"{file}: format_version is {version!r}, this shearer reads {readable}")
    name = data.get("name")
    if not isinstance(name, str):
        raise ParamsError(f"{file}: missing key name (a string)")
    unknown = [k for k in data if k not in _SECTIONS and k not in ("format_version", "name")]
    if version < 3:
        unknown += [k for k in _V3_SECTIONS if k in data]
    if unknown:
        line = _line_of(text, unknown[0], None)
        newer = " (format_version 3 and later)" if unknown[0] in _V3_SECTIONS else ""
        raise ParamsError(
            f"{file}: unknown section [{unknown[0]}]{newer}" + (f" (line {line})" if line else "")
        )
    sections: dict[str, Any] = {}
    for section, cls in _SECTIONS.items():
        if section not in data and version < 3 and section in _V3_SECTIONS:
            # A version-2 file predates the tolerances: the built-in machine's stand in.
            sections[section] = getattr(_builtin(), section)
            continue
        if section not in data:
            raise ParamsError(f"{file}: missing section [{section}]")
        sections[section] = _build(cls, data[section], section, str(file), text)
    tol, mu = sections["tolerance"], sections["environment"].mu
    if not tol.mu_min < mu < tol.mu_max:
        line = _line_of(text, "environment", "mu")
        raise ParamsError(f"{file}: [environment].mu {mu!r} must lie inside [tolerance].mu_min.."
                          f"mu_max ({tol.mu_min!r}..{tol.mu_max!r})"
                          + (f", line {line}" if line else ""))
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    return ShearerParams(
        name=name, format_version=version, source=shown, digest=digest, **sections
    )


E = TypeVar("E", bound=Exception)


def read_settings_file(path: Path, what: str, error: type[E]) -> str:
    """The text of a small settings file (parameters, calibration), checked first.

    Refused with ``error`` (naming ``path``): a missing file, a directory, anything but
    a regular file (a FIFO or ``/dev/zero`` would block or never end, so they are
    refused before they are opened), a file larger than
    :data:`MAX_SETTINGS_FILE_BYTES`, and text that is not UTF-8.
    """
    import os
    import stat

    shown = os.fsdecode(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError as err:
        raise error(f"{shown}: {what} not found") from err
    except OSError as err:
        raise error(f"{shown}: cannot read {what} ({err.strerror or err})") from err
    if stat.S_ISDIR(mode):
        raise error(f"{shown}: is a directory, expected a {what}")
    if not stat.S_ISREG(mode):
        kind = ("a FIFO" if stat.S_ISFIFO(mode) else "a character device"
                if stat.S_ISCHR(mode) else "not a regular file")
        raise error(f"{shown}: {what} is {kind}, expected a regular file")
    limit = MAX_SETTINGS_FILE_BYTES
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except OSError as err:
        raise error(f"{shown}: cannot read {what} ({err.strerror or err})") from err
    if len(data) > limit:
        raise error(f"{shown}: larger than {limit} bytes, too large for a {what}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"{shown}: cannot read {what} (not UTF-8 text: {err})") from err
