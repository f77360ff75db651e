"""Measurement model, Eq. (20)-(32): against the independent symbolic derivation and
central differences."""

from __future__ import annotations

import numpy as np

from model import measurement as meas
from model import plant
from tests.conftest import assert_close
from tests.model.symbolic import derive
from tests.model.test_plant import RNG_SEED, random_point


def test_accelerometers_measure_the_specific_force_of_the_symbolic_model(pv: np.ndarray) -> None:
    """Chassis pair in chassis axes, arm pair along e_theta and e_r at the drum axes,
    gravity included (a sensor at rest reads +g upwards)."""
    _, _, fA = derive()
    rng = np.random.default_rng(RNG_SEED + 10)
    for _ in range(20):
        theta_p, x_p, y_f, u, s_f = random_point(rng)
        xdot = plant.accelerations(x_p, y_f, u, theta_p, pv, s_f, True)
        th, b_l, b_r = theta_p
        q = (0.5, -0.2, th, b_l - th, b_r + th, 0.1, 0.2)
        sym = np.array(fA(q, tuple(x_p), tuple(xdot), tuple(pv)), dtype=float).ravel()
        assert_close(meas.h_a(x_p, xdot, theta_p, pv), sym, rtol=1e-9, atol=1e-9)


def test_sensor_at_rest_reads_gravity(pv: np.ndarray) -> None:
    theta_p = np.array([0.0, 0.0, 0.0])
    h = meas.h_a(np.zeros(7), np.zeros(7), theta_p, pv)
    g = pv[plant.ig]
    assert_close(h[[0, 2]], [0.0, 0.0], rtol=0, atol=1e-12)       # chassis, along d
    assert_close(h[[1, 3]], [g, g], rtol=1e-12)                   # chassis, along h
    # arm axes at beta = 0: e_theta is vertical (+g), e_r horizontal (0)
    assert_close(h[[4, 6]], [g, g], rtol=1e-12)
    assert_close(h[[5, 7]], [0.0, 0.0], rtol=0, atol=1e-12)


def test_measurement_jacobians_match_central_differences(pv: np.ndarray) -> None:
    rng = np.random.default_rng(RNG_SEED + 11)
    for _ in range(10):
        theta_p, x_p, y_f, u, s_f = random_point(rng)
        # accelerometers: h_a = C xdot + q(x_p); dq against differences of q
        _, _, dq = meas.accel_map(x_p, theta_p, pv)
        num = np.zeros_like(dq)
        for k in range(7):
            step = 1e-6 * max(1.0, abs(x_p[k]))
            xp, xm = x_p.copy(), x_p.copy()
            xp[k] += step
            xm[k] -= step
            num[:, k] = (meas.accel_map(xp, theta_p, pv)[1]
                         - meas.accel_map(xm, theta_p, pv)[1]) / (2 * step)
        assert_close(dq, num, rtol=1e-6, atol=1e-8)
        # strains are linear in y_f and u: the Jacobians reproduce h_eps exactly
        D_y, D_u = meas.h_eps_jacobians(theta_p, pv, s_f)
        assert_close(meas.h_eps(y_f, u, theta_p, pv, s_f), D_y @ y_f + D_u @ u, rtol=1e-12)
        # Eq. (24) by hand: chassis = F_fl - F_fr - F_hl + F_hr + F_xl - F_xr
        mu = pv[plant.imu]
        chassis = mu * s_f * (y_f[0] - y_f[1]) - u[0] + u[1] + y_f[2] - y_f[3]
        assert_close(meas.h_eps(y_f, u, theta_p, pv, s_f)[0], chassis, rtol=1e-12)
        # state measurements, Eq. (22): chassis-local velocities
        c, s = np.cos(theta_p[0]), np.sin(theta_p[0])
        hx = meas.h_x(x_p, theta_p)
        assert_close(hx[:2], [x_p[0] * c + x_p[1] * s, -x_p[0] * s + x_p[1] * c], rtol=1e-12)
        assert_close(hx[2:], x_p[2:], rtol=0, atol=0)
