r"""What the instrumented machine logs: each sensor samples the simulated signals.

Every channel samples the continuous signals of the 1 kHz integration record at its own
rate and phase (``offset_steps``: the channels are deliberately not aligned, so the
estimator must fuse asynchronous data) and adds white Gaussian noise of the discrete
standard deviation in ``[sensors]`` (``sd = density * sqrt(rate)`` where a density is
given; physics.md "Sensors"). The values come from the simulated physics only:

- IMUs: ``angular_velocity.z`` is the body's rate (``theta_z_dot`` for the chassis,
  ``phi_l_dot``, ``phi_r_dot`` for the arms, Eq. 22); ``linear_acceleration.x/.y`` the
  specific forces of :func:`model.measurement.accel_map` evaluated with the true
  accelerations (chassis: along chassis-local d and h; arms: tangential, radial);
- strain gauges: the Eq. (24) force equivalents over this machine's *true* gains, in
  microstrain;
- drives and hydraulics: the true ``F_h``, ``T_d``, ``M_r`` plus transducer noise.

On top of the noise each transducer carries the machine's errors
(:class:`sim.machine.SensorErrors`, physics.md "The machine as it is"): gain and zero on
the drive torques, haulage forces and cylinder moments, the cylinder seals' friction in
the sense of the ram motion (:math:`\tanh(\dot\beta_{lock} / v_{seal})`), zeros on the
arm angles and the inclinometer, bias, scale and an offset drift with the machine
temperature on the accelerometers, bias on the gyros, zeros with a thermal drift on the
strain gauges (temperature from :data:`sim._kernels.Z_TEMP`, relative to
``[temperature].ambient``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from model.params import ShearerParams

from . import _kernels as kern
from .errors import SimError
from .machine import SensorErrors

__all__ = ["ChannelSpec", "channel_specs"]

Columns = dict[str, np.ndarray]
Builder = Callable[[np.ndarray, np.random.Generator], Columns]

_COL = {name: i for i, name in enumerate(kern.REC_NAMES)}


def _c(rec: np.ndarray, name: str) -> np.ndarray:
    return np.ascontiguousarray(rec[:, _COL[name]])


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    """One logged channel: topic, type, frame, sampling and the column builder."""

    topic: str
    msgtype: str
    frame_id: str
    period_steps: int
    offset_steps: int
    build: Builder

    def sample_steps(self, n0: int, n: int) -> np.ndarray:
        """Global step numbers in ``[n0, n0 + n)`` at which this channel samples."""
        first = n0 + (self.offset_steps - n0) % self.period_steps
        return np.arange(first, n0 + n, self.period_steps, dtype=np.int64)


def _period(rate_hz: float, step_s: float, what: str) -> int:
    steps = 1.0 / (rate_hz * step_s)
    period = round(steps)
    if period < 1 or abs(steps - period) > 1e-9 * steps:
        raise SimError(
            f"{what} rate {rate_hz} Hz is not a whole fraction of the {1.0 / step_s:g} Hz "
            "integration rate"
        )
    return period


def channel_specs(params: ShearerParams, gains: np.ndarray,
                  errors: SensorErrors | None = None,
                  origin_m: float = 0.0) -> tuple[ChannelSpec, ...]:
    """The logged channels (data.md) for a machine with true strain gains ``gains`` and
    transducer errors ``errors`` (None: perfect transducers).

    ``origin_m``: the chassis' distance from the maingate where the log starts (the
    scenario's start), to which the position system references the odometry.
    """
    sn = params.sensors
    er = SensorErrors() if errors is None else errors
    t_amb = params.temperature.ambient
    seal_speed = params.sensor_tolerance.seal_speed
    dt = params.simulation.step
    gyro_sd, accel_sd = sn.gyro_sd, sn.accel_sd
    imu_cov_w = np.zeros(9)
    imu_cov_w[[0, 4, 8]] = gyro_sd**2
    imu_cov_a = np.zeros(9)
    imu_cov_a[[0, 4, 8]] = accel_sd**2
    imu_cov_o = np.zeros(9)
    imu_cov_o[0] = -1.0   # orientation not provided (sensor_msgs/Imu convention)
    if sn.gyro_rate != sn.accel_rate:
        raise SimError(f"gyro_rate {sn.gyro_rate} Hz and accel_rate {sn.accel_rate} Hz "
                       "differ, but one Imu message carries both")

    def imu(index: int, rate_name: str, ax: str, ay: str) -> Builder:
        bias, scale, tempco = er.accel_bias[index], er.accel_scale[index], er.accel_tempco[index]
        gyro_bias = er.gyro_bias[index]

        def accel(rec: np.ndarray, col: str, k: int) -> np.ndarray:
            a = _c(rec, col)
            if scale[k] == 0.0 and bias[k] == 0.0 and tempco[k] == 0.0:
                return a
            dT = _c(rec, "temperature") - t_amb
            return np.asarray((1.0 + scale[k]) * a + bias[k] + tempco[k] * dT)

        def build(rec: np.ndarray, rng: np.random.Generator) -> Columns:
            m = rec.shape[0]
            return {
                "angular_velocity.z": (_c(rec, rate_name) + gyro_bias
                                       + rng.normal(0.0, gyro_sd, m)),
                "linear_acceleration.x": accel(rec, ax, 0) + rng.normal(0.0, accel_sd, m),
                "linear_acceleration.y": accel(rec, ay, 1) + rng.normal(0.0, accel_sd, m),
                "orientation_covariance": np.broadcast_to(imu_cov_o, (m, 9)),
                "angular_velocity_covariance": np.broadcast_to(imu_cov_w, (m, 9)),
                "linear_acceleration_covariance": np.broadcast_to(imu_cov_a, (m, 9)),
            }
        return build

    def ins(rec: np.ndarray, rng: np.random.Generator) -> Columns:
        th = _c(rec, "theta_z")
        h_dot = -_c(rec, "x_dot") * np.sin(th) + _c(rec, "y_dot") * np.cos(th)
        return {"vertical_m_s": h_dot + rng.normal(0.0, sn.ins_velocity_sd, rec.shape[0])}

    def transduced(rec: np.ndarray, col: str, gain: float, zero: float) -> np.ndarray:
        """``(1 + gain) * true + zero`` (exactly the true value for a perfect one)."""
        x = _c(rec, col)
        return x if gain == 0.0 and zero == 0.0 else (1.0 + gain) * x + zero

    def haulage(rec: np.ndarray, rng: np.random.Generator) -> Columns:
        m = rec.shape[0]
        th = _c(rec, "theta_z")
        d_dot = _c(rec, "x_dot") * np.cos(th) + _c(rec, "y_dot") * np.sin(th)
        g, z = er.haulage_force_gain, er.haulage_force_zero
        return {
            "speed_m_s": d_dot + rng.normal(0.0, sn.haulage_speed_sd, m),
            "force_left_n": (transduced(rec, "F_hl", g[0], z[0])
                             + rng.normal(0.0, sn.haulage_force_sd, m)),
            "force_right_n": (transduced(rec, "F_hr", g[1], z[1])
                              + rng.normal(0.0, sn.haulage_force_sd, m)),
            "face_position_m": _c(rec, "odometry"),
        }

    def position(rec: np.ndarray, _rng: np.random.Generator) -> Columns:
        # A shearer position system as shield control reads it: the haulage odometry
        # (with its slip) referenced to the maingate at the start, and the shield number
        # that distance falls in. No noise of its own: it is the odometry, quantised.
        dist = _c(rec, "odometry") + origin_m
        shield = np.clip(np.floor(dist / params.seam.shield_pitch) + 1, 1,
                         params.seam.shields)
        return {"maingate_distance_m": dist, "shield": shield.astype(np.uint16)}

    def cutter(rec: np.ndarray, rng: np.random.Generator) -> Columns:
        m = rec.shape[0]
        two_pi = 2.0 * math.pi
        out: Columns = {}
        for k, (side, d) in enumerate((("left", "l"), ("right", "r"))):
            angle = _c(rec, f"theta_d{d}") + rng.normal(0.0, sn.drum_angle_sd, m)
            out[f"angle_{side}_rad"] = np.mod(angle, two_pi)
            out[f"speed_{side}_rad_s"] = (_c(rec, f"theta_d{d}_dot")
                                          + rng.normal(0.0, sn.drum_speed_sd, m))
            out[f"torque_{side}_nm"] = (
                transduced(rec, f"T_d{d}", er.drive_torque_gain[k], er.drive_torque_zero[k])
                + rng.normal(0.0, sn.drive_torque_sd, m))
        return out

    def moment(rec: np.ndarray, k: int) -> np.ndarray:
        """The moment from the cylinder pressure: the arm's, plus the seals' friction
        against the ram motion, through the transducer's gain and zero."""
        d = "l" if k == 0 else "r"
        M = _c(rec, f"M_r{d}")
        seal = er.cylinder_seal[k]
        if seal != 0.0:
            M = M + seal * np.tanh(_c(rec, f"lock_rate_{d}") / seal_speed)
        g, z = er.cylinder_moment_gain[k], er.cylinder_moment_zero[k]
        return M if g == 0.0 and z == 0.0 else (1.0 + g) * M + z

    def hydraulics(rec: np.ndarray, rng: np.random.Generator) -> Columns:
        m = rec.shape[0]
        zl, zr = er.arm_angle_zero
        return {
            "moment_left_nm": moment(rec, 0) + rng.normal(0.0, sn.cylinder_moment_sd, m),
            "moment_right_nm": moment(rec, 1) + rng.normal(0.0, sn.cylinder_moment_sd, m),
            "arm_angle_left_rad": (transduced(rec, "beta_l", 0.0, zl)
                                   + rng.normal(0.0, sn.arm_angle_sd, m)),
            "arm_angle_right_rad": (transduced(rec, "beta_r", 0.0, zr)
                                    + rng.normal(0.0, sn.arm_angle_sd, m)),
        }

    def inclinometer(rec: np.ndarray, rng: np.random.Generator) -> Columns:
        return {"pitch_rad": transduced(rec, "theta_z", 0.0, er.inclinometer_zero)
                + rng.normal(0.0, sn.inclinometer_sd, rec.shape[0])}

    def strain(rec: np.ndarray, rng: np.random.Generator) -> Columns:
        m = rec.shape[0]
        names = ("chassis_microstrain", "arm_left_microstrain", "arm_right_microstrain")
        cols = ("eps_force_c", "eps_force_l", "eps_force_r")
        out: Columns = {}
        for k, (n, c, g) in enumerate(zip(names, cols, gains, strict=True)):
            eps = _c(rec, c) / g * 1e6
            zero, tempco = er.strain_zero[k], er.strain_tempco[k]
            if zero != 0.0 or tempco != 0.0:
                eps = eps + zero + tempco * (_c(rec, "temperature") - t_amb)
            out[n] = eps + rng.normal(0.0, sn.strain_sd, m)
        return out

    def truth_forces(rec: np.ndarray, _rng: np.random.Generator) -> Columns:
        names = ("F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr", "F_fl",
                 "F_fr", "theta_dl", "theta_dr")
        return {n: _c(rec, n) for n in names}

    def truth_state(rec: np.ndarray, _rng: np.random.Generator) -> Columns:
        out = {n: _c(rec, n) for n in ("x", "y", "theta_z", "theta_dl", "theta_dr", "x_dot",
                                       "y_dot", "theta_z_dot", "phi_l_dot", "phi_r_dot",
                                       "theta_dl_dot", "theta_dr_dot", "beta_l", "beta_r")}
        out["face_position_m"] = _c(rec, "x")
        return out

    imu_p = _period(sn.gyro_rate, dt, "IMU")
    truth_p = _period(params.simulation.truth_rate, dt, "truth")
    # Phase offsets (in integration steps) keep the channels asynchronous.
    return (
        ChannelSpec("/imu/chassis_left", "sensor_msgs/msg/Imu", "imu_chassis_left", imu_p, 0,
                    imu(0, "theta_z_dot", "a_dcl", "a_hcl")),
        ChannelSpec("/imu/chassis_right", "sensor_msgs/msg/Imu", "imu_chassis_right", imu_p, 1,
                    imu(1, "theta_z_dot", "a_dcr", "a_hcr")),
        ChannelSpec("/imu/arm_left", "sensor_msgs/msg/Imu", "imu_arm_left", imu_p, 2,
                    imu(2, "phi_l_dot", "a_theta_l", "a_r_l")),
        ChannelSpec("/imu/arm_right", "sensor_msgs/msg/Imu", "imu_arm_right", imu_p, 3,
                    imu(3, "phi_r_dot", "a_theta_r", "a_r_r")),
        ChannelSpec("/ins/velocity", "shearer_msgs/msg/ChassisVelocity", "chassis",
                    _period(sn.ins_rate, dt, "INS"), 5, ins),
        ChannelSpec("/haulage", "shearer_msgs/msg/Haulage", "haulage",
                    _period(sn.haulage_rate, dt, "haulage"), 3, haulage),
        ChannelSpec("/face_position", "shearer_msgs/msg/FacePosition", "face",
                    _period(sn.position_rate, dt, "position"), 3, position),
        ChannelSpec("/cutter", "shearer_msgs/msg/Cutter", "cutter",
                    _period(sn.cutter_rate, dt, "cutter"), 7, cutter),
        ChannelSpec("/hydraulics", "shearer_msgs/msg/Hydraulics", "hydraulics",
                    _period(sn.hydraulics_rate, dt, "hydraulics"), 1, hydraulics),
        ChannelSpec("/inclinometer", "shearer_msgs/msg/Inclinometer", "chassis",
                    _period(sn.inclinometer_rate, dt, "inclinometer"), 11, inclinometer),
        ChannelSpec("/strain", "shearer_msgs/msg/Strain", "strain",
                    _period(sn.strain_rate, dt, "strain"), 4, strain),
        ChannelSpec("/truth/forces", "shearer_msgs/msg/TruthForces", "truth", truth_p, 0,
                    truth_forces),
        ChannelSpec("/truth/state", "shearer_msgs/msg/TruthState", "truth", truth_p, 0,
                    truth_state),
    )
