"""Synthetic sensor data from the estimator's own (paper) plant model with known forces.

Independent of the simulator: it checks the estimator's mechanics (discretisation,
asynchronous multi-rate fusion, internal model) on data whose truth is exact. The
forces are steps plus harmonics of drum angle; the skid normal forces and the cylinder
moments are solved at every instant so that the chassis and arms stay balanced, the
haulage and cutter drives are speed-controlled.
"""

from __future__ import annotations

import numpy as np

from model import measurement as meas
from model import plant
from model.params import ShearerParams

T0_NS = 1_767_600_000_000_000_000

RATES = {"/imu/chassis_left": 200.0, "/imu/chassis_right": 200.0, "/imu/arm_left": 200.0,
         "/imu/arm_right": 200.0, "/strain": 200.0, "/ins/velocity": 100.0,
         "/haulage": 100.0, "/cutter": 100.0, "/hydraulics": 100.0, "/inclinometer": 20.0}


def cutting_forces(th_l: float, th_r: float) -> np.ndarray:
    """F_xl, F_xr, F_yl, F_yr, T_cl, T_cr as steps plus even drum orders."""
    def wave(th: float, a2: float, b4: float, c6: float) -> float:
        return 1.0 + a2 * np.cos(2 * th) + b4 * np.sin(4 * th) + c6 * np.cos(6 * th + 0.3)
    return np.array([
        28.4e3 * wave(th_l, 0.25, 0.10, 0.05), 21.1e3 * wave(th_r, 0.30, -0.1, 0.04),
        -29.3e3 * wave(th_l, 0.20, 0.08, 0.03), 40.8e3 * wave(th_r, 0.22, 0.1, -0.05),
        38.3e3 * wave(th_l, 0.25, 0.07, 0.04), -49.2e3 * wave(th_r, 0.28, 0.09, 0.05),
    ])


def generate(params: ShearerParams, duration_s: float, seed: int,
             strain_gains: np.ndarray | None = None) -> tuple[dict, dict]:
    """Returns (span, truth): span as the estimator reads a log, truth per 1 ms step."""
    rng = np.random.default_rng(seed)
    pv = params.plant_vector()
    dt = 1e-3
    n = round(duration_s / dt)
    theta_p = np.array([0.01, 0.38, -0.15])
    s_f = 1.0
    gains = params.strain.as_array() if strain_gains is None else strain_gains
    x_p = np.array([0.1, 0, 0, 0, 0, 4.65, -4.65])
    th_d = np.array([0.3, 1.1])
    integ = 0.0
    F_n_sum = 4.6e5
    _, dfdy, dfdu = plant.rhs_jacobians(x_p, theta_p, pv, s_f, False)
    t = np.arange(n) * dt
    rec_yf = np.zeros((n, 8))
    rec_u = np.zeros((n, 6))
    rec_xp = np.zeros((n, 7))
    rec_xd = np.zeros((n, 7))
    rec_th = np.zeros((n, 2))
    for i in range(n):
        c = cutting_forces(th_d[0], th_d[1])
        y_f = np.zeros(8)
        y_f[2:] = c
        # haulage: PI on chassis-local speed; drives: speed control around 4.65 rad/s
        err = 0.1 - x_p[0]
        integ += err * dt
        F_h = 0.5 * (4e5 * err + 2e5 * integ + c[0] + c[1] + pv[plant.imu] * F_n_sum)
        T_dl = c[4] + 2e4 * (4.65 - x_p[5])
        T_dr = c[5] + 2e4 * (-4.65 - x_p[6])
        u = np.array([F_h, F_h, T_dl, T_dr, 0.0, 0.0])
        # Solve F_nl, F_nr (rows 1-2) and M_rl, M_rr (rows 3-4) for zero acceleration
        # of y, theta_z, phi_l, phi_r (with a little damping on their velocities).
        base = plant.rhs(x_p, y_f, u, theta_p, pv, s_f, False)
        Acols = np.column_stack([dfdy[:, 0], dfdy[:, 1], dfdu[:, 4], dfdu[:, 5]])
        damp = np.zeros(7)
        M = plant.mass_matrix(theta_p, pv)
        damp[1:5] = -(M @ (x_p * np.array([0, 20, 20, 20, 20, 0, 0])))[1:5]
        sol = np.linalg.solve(Acols[1:5], damp[1:5] - base[1:5])
        y_f[0], y_f[1] = sol[0], sol[1]
        F_n_sum = sol[0] + sol[1]
        u[4], u[5] = sol[2], sol[3]
        xdot = plant.accelerations(x_p, y_f, u, theta_p, pv, s_f, False)
        rec_yf[i], rec_u[i], rec_xp[i], rec_xd[i], rec_th[i] = y_f, u, x_p, xdot, th_d
        x_p = x_p + dt * xdot
        th_d = th_d + dt * x_p[5:7]
    span: dict = {}
    s = params.sensors

    def sample(topic: str) -> tuple[np.ndarray, np.ndarray]:
        rate = RATES[topic]
        phase = rng.uniform(0, 1.0 / rate)
        ts = np.arange(phase, duration_s - 1e-3, 1.0 / rate)
        idx = np.clip(np.round(ts / dt).astype(int), 0, n - 1)
        return ts, idx

    def put(topic: str, ts: np.ndarray, fields: dict) -> None:
        span[topic] = {"log_time_ns": T0_NS + np.round(ts * 1e9).astype(np.int64), **fields}

    Hx = meas.h_x_jacobian(theta_p)
    for topic, (wkind, (ia, ib)) in {
        "/imu/chassis_left": (2, (0, 1)), "/imu/chassis_right": (2, (2, 3)),
        "/imu/arm_left": (3, (4, 5)), "/imu/arm_right": (4, (6, 7)),
    }.items():
        ts, idx = sample(topic)
        acc = np.array([meas.h_a(rec_xp[j], rec_xd[j], theta_p, pv) for j in idx])
        put(topic, ts, {
            "angular_velocity.z": rec_xp[idx, wkind] + rng.normal(0, s.gyro_sd, idx.size),
            "linear_acceleration.x": acc[:, ia] + rng.normal(0, s.accel_sd, idx.size),
            "linear_acceleration.y": acc[:, ib] + rng.normal(0, s.accel_sd, idx.size)})
    ts, idx = sample("/strain")
    eps = np.array([meas.h_eps(rec_yf[j], rec_u[j], theta_p, pv, s_f) for j in idx]) / gains
    put("/strain", ts, {
        "chassis_microstrain": eps[:, 0] * 1e6 + rng.normal(0, s.strain_sd, idx.size),
        "arm_left_microstrain": eps[:, 1] * 1e6 + rng.normal(0, s.strain_sd, idx.size),
        "arm_right_microstrain": eps[:, 2] * 1e6 + rng.normal(0, s.strain_sd, idx.size)})
    ts, idx = sample("/ins/velocity")
    put("/ins/velocity", ts, {"vertical_m_s": (rec_xp[idx] @ Hx.T)[:, 1]
                              + rng.normal(0, s.ins_velocity_sd, idx.size)})
    ts, idx = sample("/haulage")
    put("/haulage", ts, {
        "speed_m_s": (rec_xp[idx] @ Hx.T)[:, 0] + rng.normal(0, s.haulage_speed_sd, idx.size),
        "force_left_n": rec_u[idx, 0] + rng.normal(0, s.haulage_force_sd, idx.size),
        "force_right_n": rec_u[idx, 1] + rng.normal(0, s.haulage_force_sd, idx.size),
        "face_position_m": 0.1 * ts})
    ts, idx = sample("/cutter")
    put("/cutter", ts, {
        "angle_left_rad": np.mod(rec_th[idx, 0] + rng.normal(0, s.drum_angle_sd, idx.size),
                                 2 * np.pi),
        "angle_right_rad": np.mod(rec_th[idx, 1] + rng.normal(0, s.drum_angle_sd, idx.size),
                                  2 * np.pi),
        "speed_left_rad_s": rec_xp[idx, 5] + rng.normal(0, s.drum_speed_sd, idx.size),
        "speed_right_rad_s": rec_xp[idx, 6] + rng.normal(0, s.drum_speed_sd, idx.size),
        "torque_left_nm": rec_u[idx, 2] + rng.normal(0, s.drive_torque_sd, idx.size),
        "torque_right_nm": rec_u[idx, 3] + rng.normal(0, s.drive_torque_sd, idx.size)})
    ts, idx = sample("/hydraulics")
    put("/hydraulics", ts, {
        "moment_left_nm": rec_u[idx, 4] + rng.normal(0, s.cylinder_moment_sd, idx.size),
        "moment_right_nm": rec_u[idx, 5] + rng.normal(0, s.cylinder_moment_sd, idx.size),
        "arm_angle_left_rad": theta_p[1] + rng.normal(0, s.arm_angle_sd, idx.size),
        "arm_angle_right_rad": theta_p[2] + rng.normal(0, s.arm_angle_sd, idx.size)})
    ts, idx = sample("/inclinometer")
    put("/inclinometer", ts, {"pitch_rad": theta_p[0] + rng.normal(0, s.inclinometer_sd,
                                                                    idx.size)})
    truth = {"t_ns": T0_NS + np.round(t * 1e9).astype(np.int64), "y_f": rec_yf, "x_p": rec_xp}
    return span, truth
