r"""Machine parameters: typed, frozen dataclasses loaded from a versioned TOML file.

The defaults ship as ``model/data/shearer-default.toml`` (values and sources in
``shared/design/physics.md``). Every value is SI. A parameter set is valid once built:
each dataclass checks its own fields in ``__post_init__`` and :func:`load_params`
reports the file, the key and the line of anything wrong.
"""

from __future__ import annotations

import dataclasses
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
    "ShearerParams",
    "ShiftParams",
    "SimulationParams",
    "SkidParams",
    "StrainParams",
    "default_params_path",
    "load_params",
]

#: The parameter-file layout this code reads.
FORMAT_VERSION = 2

Constraint = Literal["positive", "nonnegative", "fraction", "any", "count"]


def _p(constraint: Constraint = "positive", doc: str = "") -> Any:
    """A dataclass field carrying its validity constraint and description."""
    return field(metadata={"constraint": constraint, "doc": doc})


def _check(obj: object) -> None:
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        kind: Constraint = f.metadata.get("constraint", "any")
        if kind == "count":
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{f.name} must be a whole number >= 1, got {value!r}")
            continue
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
    g: float = _p(doc="gravity [m/s^2]")
    mu: float = _p("nonnegative", "skid friction coefficient [-]")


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


@dataclass(frozen=True, slots=True)
class DrumParams(_Section):
    diameter: float = _p(doc="pick-tip diameter [m]")
    web: float = _p(doc="web depth [m]")
    vane_lines: int = _p("count", "vane cutting lines")
    ring_lines: int = _p("count", "end-ring cutting lines")
    ring_fraction: float = _p("fraction", "share of the web cut by the end ring")
    vane_wrap: float = _p("nonnegative", "vane wrap angle over the web [rad]")
    speed: float = _p(doc="nominal drum speed under load [rad/s]")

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
    height: float = _p(doc="seam height [m]")
    face_length: float = _p(doc="face length [m]")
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
    gyro_rate: float = _p()
    accel_density: float = _p()
    accel_rate: float = _p()
    ins_velocity_sd: float = _p()
    ins_rate: float = _p()
    haulage_speed_sd: float = _p()
    haulage_force_sd: float = _p()
    haulage_rate: float = _p()
    drum_speed_sd: float = _p()
    drum_angle_sd: float = _p()
    drive_torque_sd: float = _p()
    cutter_rate: float = _p()
    cylinder_moment_sd: float = _p()
    arm_angle_sd: float = _p()
    hydraulics_rate: float = _p()
    inclinometer_density: float = _p()
    inclinometer_rate: float = _p()
    strain_sd: float = _p(doc="[microstrain]")
    strain_rate: float = _p()
    position_rate: float = _p(doc="shearer position system (maingate distance, shield) [Hz]")

    @property
    def gyro_sd(self) -> float:
        return self.gyro_density * math.sqrt(self.gyro_rate)

    @property
    def accel_sd(self) -> float:
        return self.accel_density * math.sqrt(self.accel_rate)

    @property
    def inclinometer_sd(self) -> float:
        return self.inclinometer_density * math.sqrt(self.inclinometer_rate)


# --- simulator-only sections (sim/); the estimator and calibration never read them ---


@dataclass(frozen=True, slots=True)
class SimulationParams(_Section):
    """Integration and recording (sim/: step justified in :mod:`sim._kernels`)."""

    step: float = _p(doc="fixed integration step [s]")
    block: float = _p(doc="simulated time integrated per compiled call, then logged [s]")
    truth_rate: float = _p(doc="rate of the /truth/forces and /truth/state channels [Hz]")
    start_epoch_s: float = _p("nonnegative", "log time of t = 0, UTC seconds since 1970")


@dataclass(frozen=True, slots=True)
class GeologyParams(_Section):
    """The face the simulator cuts: pans, horizons, out-of-seam bands (physics.md)."""

    grid_step: float = _p(doc="along-face resolution of horizons and hardness [m]")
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

    duration: float = _p(doc="shift length [s]")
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


def load_params(path: str | Path | None = None) -> ShearerParams:
    """Load and validate a parameter file (the shipped defaults when ``path`` is None).

    Raises
    ------
    ParamsError
        The file is missing or unreadable, is not TOML, has the wrong
        ``format_version``, misses a key, has an unknown key, or holds an invalid
        value. The message names the file, the key and the line.
    """
    file = Path(path) if path is not None else default_params_path()
    shown = str(file) if path is not None else "built-in parameters"
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise ParamsError(f"{file}: parameter file not found") from err
    except IsADirectoryError as err:
        raise ParamsError(f"{file}: is a directory, expected a parameter file") from err
    except (OSError, UnicodeDecodeError) as err:
        raise ParamsError(f"{file}: cannot read parameter file ({err})") from err
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ParamsError(f"{file}: not valid TOML: {err}") from err
    version = data.get("format_version")
    if version != FORMAT_VERSION:
        raise ParamsError(
            f"{file}: format_version is {version!r}, this shearer reads {FORMAT_VERSION}"
        )
    name = data.get("name")
    if not isinstance(name, str):
        raise ParamsError(f"{file}: missing key name (a string)")
    unknown = [k for k in data if k not in _SECTIONS and k not in ("format_version", "name")]
    if unknown:
        line = _line_of(text, unknown[0], None)
        raise ParamsError(
            f"{file}: unknown section [{unknown[0]}]" + (f" (line {line})" if line else "")
        )
    sections: dict[str, Any] = {}
    for section, cls in _SECTIONS.items():
        if section not in data:
            raise ParamsError(f"{file}: missing section [{section}]")
        sections[section] = _build(cls, data[section], section, str(file), text)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    return ShearerParams(
        name=name, format_version=version, source=shown, digest=digest, **sections
    )
