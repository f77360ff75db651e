r"""The simulated machine: the one drawn from its tolerances, its kernel constants, its
start state.

A real machine is not its catalogue (physics.md "The machine as it is, not as the
catalogue says"). :func:`draw_machine` draws machine number ``N``: its true rigid-body
parameters within ``[tolerance]``, every transducer's gain, zero, bias, scale, seal
friction and thermal drift within ``[sensor_tolerance]``, and its strain gains, from a
random stream of ``N`` alone (so the machine does not change with the run's seed).
:func:`ideal_machine` is the paper's matched testbed: the file's parameters, no
transducer errors, constant friction (only the strain gains differ from nominal, drawn
from the run's seed, since calibrating them is the premise of the method).

:func:`pack_constants` turns the parameter dataclasses into the flat vector the compiled
kernels read (indices ``C_*`` in :mod:`sim._kernels`); nothing else feeds numbers to
the physics. :func:`rest_state` puts the machine at rest on the pans in static
equilibrium (Eq. 7 with :math:`x_p = 0`), so a run starts without a settling transient.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from model import plant
from model.cutting import BREAKOUT_CHIPS, EDGE_FULL_CHIP_M
from model.params import ShearerParams

from . import _kernels as kern
from .geology import Face, gaussian_ar1

__all__ = [
    "DEFAULT_MACHINE",
    "IMU_NAMES",
    "Machine",
    "SensorErrors",
    "breakdown_slip",
    "draw_machine",
    "friction_drift",
    "friction_field",
    "ideal_machine",
    "pack_constants",
    "rest_state",
    "true_strain_gains",
]

#: The machine ``shearer simulate`` draws without ``--machine``.
DEFAULT_MACHINE = 1
#: Every draw is clipped at this many standard deviations: a catalogue figure or a
#: transducer is never off by more (it also keeps masses and gains positive).
CLIP_SIGMA = 3.0
#: Tags the machine streams apart from the run streams of a seed.
_MACHINE_STREAM = 0x6D616368  # "mach"
#: The IMUs in their order in :class:`SensorErrors` (each has axes x, y).
IMU_NAMES = ("chassis_left", "chassis_right", "arm_left", "arm_right")
_SIDES = ("left", "right")
_STRAIN = ("chassis", "arm_left", "arm_right")


@dataclass(frozen=True, slots=True)
class SensorErrors:
    """Every transducer's error on one machine beyond its white noise (SI units).

    A logged value is ``(1 + gain) * true + zero`` (drive torques, haulage forces,
    cylinder moments, per ``[left, right]``); the cylinder moments also read the seal
    friction ``cylinder_seal`` [N m] in the sense of the ram motion (the pressure carries
    the arm's moment plus the friction of the seals); arm angles and the inclinometer
    read ``true + zero`` [rad]; each accelerometer axis (``[imu][x, y]``, :data:`IMU_NAMES`)
    reads ``(1 + accel_scale) a + accel_bias + accel_tempco (T - T_ambient)``; each gyro
    ``true + gyro_bias`` [rad/s]; the strain gauges ``[chassis, arm_left, arm_right]``
    ``true + strain_zero + strain_tempco (T - T_ambient)`` [microstrain] with ``T`` the
    machine temperature ([temperature]).
    """

    drive_torque_gain: tuple[float, float] = (0.0, 0.0)
    drive_torque_zero: tuple[float, float] = (0.0, 0.0)
    haulage_force_gain: tuple[float, float] = (0.0, 0.0)
    haulage_force_zero: tuple[float, float] = (0.0, 0.0)
    cylinder_moment_gain: tuple[float, float] = (0.0, 0.0)
    cylinder_moment_zero: tuple[float, float] = (0.0, 0.0)
    cylinder_seal: tuple[float, float] = (0.0, 0.0)
    arm_angle_zero: tuple[float, float] = (0.0, 0.0)
    inclinometer_zero: float = 0.0
    accel_bias: tuple[tuple[float, float], ...] = ((0.0, 0.0),) * 4
    accel_scale: tuple[tuple[float, float], ...] = ((0.0, 0.0),) * 4
    accel_tempco: tuple[tuple[float, float], ...] = ((0.0, 0.0),) * 4
    gyro_bias: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    strain_zero: tuple[float, float, float] = (0.0, 0.0, 0.0)
    strain_tempco: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def is_zero(self) -> bool:
        """True when no transducer carries an error (the ideal machine)."""
        return all(not np.any(np.asarray(getattr(self, f.name)))
                   for f in dataclasses.fields(self))

    def to_json(self) -> dict[str, Any]:
        """Named per transducer (``left``/``right``, IMU names, strain gauge names)."""
        out: dict[str, Any] = {}
        for name in ("drive_torque_gain", "drive_torque_zero", "haulage_force_gain",
                     "haulage_force_zero", "cylinder_moment_gain", "cylinder_moment_zero",
                     "cylinder_seal", "arm_angle_zero"):
            out[name] = dict(zip(_SIDES, getattr(self, name), strict=True))
        out["inclinometer_zero"] = self.inclinometer_zero
        for name in ("accel_bias", "accel_scale", "accel_tempco"):
            out[name] = {imu: {"x": v[0], "y": v[1]}
                         for imu, v in zip(IMU_NAMES, getattr(self, name), strict=True)}
        out["gyro_bias"] = dict(zip(IMU_NAMES, self.gyro_bias, strict=True))
        out["strain_zero"] = dict(zip(_STRAIN, self.strain_zero, strict=True))
        out["strain_tempco"] = dict(zip(_STRAIN, self.strain_tempco, strict=True))
        return out


@dataclass(frozen=True, slots=True)
class Machine:
    """One simulated machine: its true parameters and its transducers' errors.

    ``params`` is the parameter file with the true chassis and arm figures; the
    simulator integrates it while the log's ``shearer.params`` keeps the file's.
    ``strain_gains`` is None for the ideal machine (drawn from the run's seed).
    ``friction_varies``: the skid friction follows the face's friction field and drifts
    (:func:`friction_field`); otherwise it is ``[environment].mu`` everywhere.
    """

    number: int | None
    params: ShearerParams
    errors: SensorErrors
    strain_gains: tuple[float, float, float] | None
    friction_varies: bool

    @property
    def ideal(self) -> bool:
        return self.number is None

    def to_json(self, strain_gains: np.ndarray) -> dict[str, Any]:
        """The truth record: machine number, ideal flag, true parameters, sensor errors."""
        true = {name: float(getattr(self.params.chassis if hasattr(self.params.chassis, name)
                                    else self.params.arm, name))
                for name in self.params.tolerance.parameter_names()}
        tol, mu = self.params.tolerance, self.params.environment.mu
        friction: dict[str, Any] = {"varies": self.friction_varies, "median": mu}
        if self.friction_varies:
            friction.update(min=tol.mu_min, max=tol.mu_max, length_m=tol.mu_length,
                            drift_share=tol.mu_drift_share, drift_time_s=tol.mu_drift_time)
        return {
            "number": self.number,
            "ideal": self.ideal,
            "parameters": true,
            "friction": friction,
            "strain_gains": dict(zip(("K_eps_c", "K_eps_l", "K_eps_r"),
                                     (float(g) for g in strain_gains), strict=True)),
            "sensor_errors": self.errors.to_json(),
            "temperature": dataclasses.asdict(self.params.temperature),
        }


def _machine_rng(number: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([_MACHINE_STREAM, number]))


def _normal(rng: np.random.Generator, sd: float, shape: int | tuple[int, ...]) -> np.ndarray:
    return np.asarray(np.clip(rng.normal(0.0, 1.0, shape), -CLIP_SIGMA, CLIP_SIGMA) * sd)


def _pair(a: np.ndarray) -> tuple[float, float]:
    return (float(a[0]), float(a[1]))


def draw_machine(params: ShearerParams, number: int) -> Machine:
    """Machine ``number`` built to the catalogue ``params`` (physics.md "The machine as it is").

    Each rigid-body parameter of ``[tolerance]`` is its nominal value plus a normal
    error of the stated sd (relative or absolute), independent, clipped at
    :data:`CLIP_SIGMA`; each transducer's gain and zero likewise
    (``[sensor_tolerance]``; zeros of force and moment channels in fractions of full
    scale); each strain zero's thermal drift is uniform in ``[strain_tempco_min, max]``
    with a random sign; the seal friction is ``cylinder_seal`` of full scale on both
    cylinders; the strain gains as :func:`true_strain_gains`. The draws come from a
    stream of ``number`` only, in a fixed order, so a machine is the same in every run.
    """
    if isinstance(number, bool) or not isinstance(number, int) or number < 0:
        raise ValueError(f"machine number must be a whole number >= 0, got {number!r}")
    rng = _machine_rng(number)
    tol = params.tolerance
    changes: dict[str, dict[str, float]] = {"chassis": {}, "arm": {}}
    for name in tol.parameter_names():
        section = "chassis" if hasattr(params.chassis, name) else "arm"
        nominal = float(getattr(getattr(params, section), name))
        changes[section][name] = nominal + float(_normal(rng, tol.sd(name, nominal), 1)[0])
    true = params.replace("chassis", **changes["chassis"]).replace("arm", **changes["arm"])
    st = params.sensor_tolerance
    tempco = rng.uniform(st.strain_tempco_min, st.strain_tempco_max, 3)
    sign = np.where(rng.uniform(size=3) < 0.5, -1.0, 1.0)
    seal = st.cylinder_seal * st.cylinder_moment_fs
    errors = SensorErrors(
        drive_torque_gain=_pair(_normal(rng, st.drive_torque_gain, 2)),
        drive_torque_zero=_pair(_normal(rng, st.drive_torque_zero * st.drive_torque_fs, 2)),
        haulage_force_gain=_pair(_normal(rng, st.haulage_force_gain, 2)),
        haulage_force_zero=_pair(_normal(rng, st.haulage_force_zero * st.haulage_force_fs, 2)),
        cylinder_moment_gain=_pair(_normal(rng, st.cylinder_moment_gain, 2)),
        cylinder_moment_zero=_pair(_normal(rng, st.cylinder_moment_zero
                                           * st.cylinder_moment_fs, 2)),
        cylinder_seal=(seal, seal),
        arm_angle_zero=_pair(_normal(rng, st.arm_angle_zero, 2)),
        inclinometer_zero=float(_normal(rng, st.inclinometer_zero, 1)[0]),
        accel_bias=tuple(_pair(r) for r in _normal(rng, st.accel_bias, (4, 2))),
        accel_scale=tuple(_pair(r) for r in _normal(rng, st.accel_scale, (4, 2))),
        accel_tempco=tuple(_pair(r) for r in _normal(rng, st.accel_tempco, (4, 2))),
        gyro_bias=tuple(float(v) for v in _normal(rng, st.gyro_bias, 4)),  # type: ignore[arg-type]
        strain_zero=tuple(float(v) for v in _normal(rng, st.strain_zero, 3)),  # type: ignore[arg-type]
        strain_tempco=tuple(float(v) for v in sign * tempco),  # type: ignore[arg-type]
    )
    g = true_strain_gains(params, rng)
    return Machine(number, true, errors, (float(g[0]), float(g[1]), float(g[2])), True)


def ideal_machine(params: ShearerParams) -> Machine:
    """The matched world of the paper's testbed: the file's machine, perfect transducers,
    constant friction; the strain gains come from the run's seed (:func:`true_strain_gains`)."""
    return Machine(None, params, SensorErrors(), None, False)


def friction_field(n: int, params: ShearerParams, rng: np.random.Generator) -> np.ndarray:
    r"""The latent friction field along the face grid (``n`` cells of ``[geology].grid_step``).

    The skid friction is :math:`\mu = \mu_{min} + (\mu_{max} - \mu_{min})\,\Phi(Z)`
    with :math:`Z(x, t) = m + \sqrt{1 - w}\,g(x) + \sqrt{w}\,d(t)`: ``g`` a unit Gaussian
    field with exponential correlation of length ``mu_length`` averaged over a pan
    (``[geology].pan_length``: the friction is the condition of the pan a skid rides on),
    ``d`` the slow drift (:func:`friction_drift`), ``w = mu_drift_share`` and ``m``
    putting the median at ``[environment].mu`` (:meth:`ToleranceParams.mu_latent_mean`).
    So :math:`\mu` always lies in the range and its distribution does not change over
    the shift. Returns :math:`m + \sqrt{1 - w}\,g`.
    """
    tol = params.tolerance
    g = gaussian_ar1(n, params.geology.grid_step, tol.mu_length, rng, params.geology.pan_length)
    m = tol.mu_latent_mean(params.environment.mu)
    return np.asarray(m + math.sqrt(1.0 - tol.mu_drift_share) * g)


def friction_drift(d_prev: float | None, dt_s: float, params: ShearerParams,
                   rng: np.random.Generator) -> float:
    r"""The drift term :math:`\sqrt{w}\,d(t)` of :func:`friction_field` ``dt_s`` later.

    ``d`` is a unit Ornstein-Uhlenbeck process with correlation time ``mu_drift_time``
    (stationary from the start: ``d_prev`` None draws ``d(0) ~ N(0, 1)``); the argument
    and the result include the factor :math:`\sqrt{w}`.
    """
    tol = params.tolerance
    k = math.sqrt(tol.mu_drift_share)
    if d_prev is None:
        return k * float(rng.standard_normal())
    if k == 0.0:
        return 0.0
    a = math.exp(-dt_s / tol.mu_drift_time)
    return a * d_prev + k * math.sqrt(1.0 - a * a) * float(rng.standard_normal())

def breakdown_slip(rated_slip: float, breakdown_ratio: float) -> float:
    r"""Kloss breakdown slip from the rated point.

    With :math:`T/T_b = 2/(s/s_b + s_b/s)` and :math:`T_b = k T_{rated}`, the rated slip
    :math:`s_r` gives :math:`s_b = s_r (k + \sqrt{k^2 - 1})`.
    """
    k = breakdown_ratio
    if k <= 1.0:
        raise ValueError(f"breakdown_ratio must exceed 1, got {k}")
    return rated_slip * (k + math.sqrt(k * k - 1.0))


def pack_constants(params: ShearerParams) -> np.ndarray:
    """The constant vector ``cv`` of the kernels (see the ``C_*`` indices)."""
    cm, h, d, cut = params.cutter_motor, params.haulage, params.drives, params.cutting
    cv = np.zeros(kern.N_CV)
    cv[kern.C_DT] = params.simulation.step
    cv[kern.C_R] = params.drum.radius
    cv[kern.C_WEB] = params.drum.web
    cv[kern.C_KC] = cut.K_c_coal
    cv[kern.C_RN_COAL] = cut.r_n_coal
    cv[kern.C_RN_ROCK] = cut.r_n_rock
    cv[kern.C_RN_WORN] = cut.r_n_worn
    cv[kern.C_FEDGE] = cut.F_edge
    cv[kern.C_CHIP_SIG] = math.sqrt(math.log1p(cut.chip_cov**2))
    cv[kern.C_WEAR_E] = params.faults.wear_energy
    cv[kern.C_SYNC] = cm.sync_speed / cm.gear_ratio
    cv[kern.C_TB] = cm.breakdown_ratio * cm.rated_torque_drum
    cv[kern.C_SB] = breakdown_slip(cm.rated_slip, cm.breakdown_ratio)
    cv[kern.C_TLAG] = cm.torque_lag
    cv[kern.C_TRATED] = cm.rated_torque_drum
    cv[kern.C_BRAKE_T] = d.brake_torque
    cv[kern.C_BRAKE_W] = d.brake_speed
    cv[kern.C_KP] = h.speed_gain
    cv[kern.C_KI] = h.speed_integral
    cv[kern.C_FLAG] = h.force_lag
    cv[kern.C_FMAX] = h.max_force
    cv[kern.C_ACC] = d.haulage_accel
    cv[kern.C_LC_START] = h.load_control_start
    cv[kern.C_LC_GAIN] = h.load_control_gain
    cv[kern.C_LC_BAND] = h.load_control_band
    cv[kern.C_LC_LAG] = d.load_control_lag
    cv[kern.C_KH] = params.hydraulics.stiffness
    cv[kern.C_CH] = params.hydraulics.damping
    cv[kern.C_RAM] = params.hydraulics.ram_rate
    cv[kern.C_HGAIN] = d.horizon_gain
    cv[kern.C_KS] = params.skids.stiffness
    cv[kern.C_CS] = params.skids.damping
    cv[kern.C_VS] = params.skids.stiction_speed
    cv[kern.C_RATIO1] = cut.ratio_shale
    cv[kern.C_RATIO2] = cut.ratio_sandstone
    cv[kern.C_EDGE_H] = EDGE_FULL_CHIP_M
    cv[kern.C_BREAKOUT] = BREAKOUT_CHIPS
    tol, temp = params.tolerance, params.temperature
    cv[kern.C_MU_MIN] = tol.mu_min
    cv[kern.C_MU_SPAN] = tol.mu_max - tol.mu_min
    cv[kern.C_T_AMB] = temp.ambient
    cv[kern.C_T_CUT] = temp.cutting
    cv[kern.C_T_TAU] = temp.time_constant
    return cv


def _arm_angle_for_height(dy: float, params: ShearerParams) -> float:
    """Chassis-local arm angle whose drum axis sits ``dy`` above the pivot (Eq. 11)."""
    L_r, L_t = params.arm.L_r, params.arm.L_theta
    L = math.hypot(L_r, L_t)
    return math.atan2(L_t, L_r) + math.asin(max(-1.0, min(1.0, dy / L)))


def rest_state(params: ShearerParams, face: Face, x0_m: float, direction: float,
               theta_d0: tuple[float, float]) -> np.ndarray:
    r"""The state ``z`` of the machine at rest at ``x0_m`` with its arms on the horizons.

    The leading drum (right for ``direction > 0``) is ranged with its top at the planned
    roof, the trailing one with its bottom on the planned floor. Solves the static
    balance of Eq. (7) (:math:`x_p = 0`, no cutting) for ``F_nl, F_nr, M_rl, M_rr`` and the
    haulage holding force, then places the chassis on the pans with the skid springs
    compressed by :math:`F_n / k` and the cylinder locks at :math:`\beta + M_r/K_h`.
    """
    pv = params.plant_vector()
    c_ = params.chassis
    R = params.drum.radius
    x_grid = face.x_m
    pan = face.rows[kern.F_PAN]
    roof_plan = face.rows[kern.F_ROOF_PLAN]
    floor_plan = face.rows[kern.F_FLOOR_PLAN]
    th, y = 0.0, float(np.interp(x0_m, x_grid, pan)) + c_.R_s
    beta = [0.0, 0.0]
    sol = np.zeros(5)
    for _ in range(4):
        c, s = math.cos(th), math.sin(th)
        for d in range(2):
            side = -1.0 if d == 0 else 1.0
            x_piv = x0_m + side * c_.P * c - c_.Q * s
            y_piv = y + side * c_.P * s + c_.Q * c
            x_d = params.arm.L_r * math.cos(beta[d]) + params.arm.L_theta * math.sin(beta[d])
            x_drum = x_piv + side * x_d * c
            leading = (direction > 0.0) == (d == 1)
            if leading:
                target = float(np.interp(x_drum, x_grid, roof_plan)) - R
            else:
                target = float(np.interp(x_drum, x_grid, floor_plan)) + R
            beta[d] = _arm_angle_for_height((target - y_piv - side * x_d * s) / c, params)
        theta_p = np.array([th, beta[0], beta[1]])
        x_p = np.zeros(7)
        _, dfdy, dfdu = plant.rhs_jacobians(x_p, theta_p, pv, 0.0, True)
        base = plant.rhs(x_p, np.zeros(8), np.zeros(6), theta_p, pv, 0.0, True)
        A = np.column_stack([dfdy[:5, 0], dfdy[:5, 1], dfdu[:5, 4], dfdu[:5, 5],
                             dfdu[:5, 0] + dfdu[:5, 1]])
        sol = np.linalg.solve(A, -base[:5])
        F_nl, F_nr = sol[0], sol[1]
        k_s = params.skids.stiffness
        ys = []
        for d, F in ((0, F_nl), (1, F_nr)):
            side = -1.0 if d == 0 else 1.0
            xs = x0_m + side * c_.S_s * c + c_.R_s * s
            ys.append(float(np.interp(xs, x_grid, pan)) - F / k_s)
        th = math.atan2(ys[1] - ys[0], 2.0 * c_.S_s)
        y = 0.5 * (ys[0] + ys[1]) + c_.R_s * math.cos(th)
    z = np.zeros(kern.NZ)
    z[kern.Z_Q + 0] = x0_m
    z[kern.Z_Q + 1] = y
    z[kern.Z_Q + 2] = th
    z[kern.Z_Q + 3] = beta[0] - th
    z[kern.Z_Q + 4] = beta[1] + th
    z[kern.Z_Q + 5] = theta_d0[0]
    z[kern.Z_Q + 6] = theta_d0[1]
    K_h = params.hydraulics.stiffness
    z[kern.Z_LOCKL] = beta[0] + sol[2] / K_h
    z[kern.Z_LOCKR] = beta[1] + sol[3] / K_h
    z[kern.Z_FHL] = 0.5 * sol[4]
    z[kern.Z_FHR] = 0.5 * sol[4]
    z[kern.Z_INT] = sol[4]
    z[kern.Z_LC] = 1.0
    z[kern.Z_TEMP] = params.temperature.ambient
    return z


def true_strain_gains(params: ShearerParams, rng: np.random.Generator) -> np.ndarray:
    """This machine's true ``K_eps_c, K_eps_l, K_eps_r``: nominal times ``1 + e``.

    ``e`` is normal with sd ``strain_gain_sd``, clipped to ``+-strain_gain_max``
    (physics.md: the gains differ from nominal on every machine).
    """
    f = params.faults
    e = np.clip(rng.normal(0.0, f.strain_gain_sd, 3), -f.strain_gain_max, f.strain_gain_max)
    return np.asarray(params.strain.as_array() * (1.0 + e))
