r"""The simulated machine: constants for the kernels, its start state, its strain gains.

:func:`pack_constants` turns the parameter dataclasses into the flat vector the compiled
kernels read (indices ``C_*`` in :mod:`sim._kernels`); nothing else feeds numbers to
the physics. :func:`rest_state` puts the machine at rest on the pans in static
equilibrium (Eq. 7 with :math:`x_p = 0`), so a run starts without a settling transient.
"""

from __future__ import annotations

import math

import numpy as np

from model import plant
from model.cutting import BREAKOUT_CHIPS, EDGE_FULL_CHIP_M
from model.params import ShearerParams

from . import _kernels as kern
from .geology import Face

__all__ = ["breakdown_slip", "pack_constants", "rest_state", "true_strain_gains"]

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
    return z


def true_strain_gains(params: ShearerParams, rng: np.random.Generator) -> np.ndarray:
    """This machine's true ``K_eps_c, K_eps_l, K_eps_r``: nominal times ``1 + e``.

    ``e`` is normal with sd ``strain_gain_sd``, clipped to ``+-strain_gain_max``
    (physics.md: the gains differ from nominal on every machine).
    """
    f = params.faults
    e = np.clip(rng.normal(0.0, f.strain_gain_sd, 3), -f.strain_gain_max, f.strain_gain_max)
    return np.asarray(params.strain.as_array() * (1.0 + e))
