r"""Measurement model, Eq. (20)-(32) of Reid et al. (2014), errata applied.

Eighteen measurements, in this order (:data:`MEASUREMENT_NAMES`):

- ``z_x`` (7): state measurements, Eq. (21)-(22): chassis-local velocities
  :math:`\dot d, \dot h`, the gyro rates :math:`\dot\theta_z, \dot\beta_l - \dot\theta_z,
  \dot\beta_r + \dot\theta_z`, the drum speeds;
- ``z_eps`` (3): strain measurements as equivalent forces ``K_eps * eps``, Eq. (23)-(24);
- ``z_a`` (8): accelerations, Eq. (25)-(32). Unlike the paper's printed model, these are
  *specific forces* (acceleration minus gravity, in the sensor's axes), which is what a
  real accelerometer reports: the chassis pair in chassis-local axes, the arm pair at the
  drum axes along the arm-local tangential and radial directions.

The acceleration model is written as :math:`h_a = C(\theta_p)\,\dot x_p + q(x_p, \theta_p)`
with :math:`\dot x_p = M^{-1} f_p` from Eq. (4): ``C`` (8, 7) maps the generalised
accelerations, ``q`` (8,) holds the centripetal and gravity terms.
"""

from __future__ import annotations

import numpy as np

from ._jit import kernel
from .plant import (
    ig,
    iL_r,
    iL_theta,
    imu,
    iP,
    iQ,
    iR_al,
    iR_ar,
    iS_a,
)

__all__ = [
    "ACCEL_NAMES",
    "MEASUREMENT_NAMES",
    "N_MEAS",
    "STATE_MEAS_NAMES",
    "STRAIN_NAMES",
    "accel_map",
    "h_a",
    "h_eps",
    "h_eps_jacobians",
    "h_x",
    "h_x_jacobian",
]

STATE_MEAS_NAMES = ("d_dot", "h_dot", "theta_z_dot", "phi_l_dot", "phi_r_dot",
                    "theta_dl_dot", "theta_dr_dot")
STRAIN_NAMES = ("eps_c", "eps_l", "eps_r")
ACCEL_NAMES = ("a_dcl", "a_hcl", "a_dcr", "a_hcr", "a_theta_l", "a_r_l", "a_theta_r", "a_r_r")
MEASUREMENT_NAMES = STATE_MEAS_NAMES + STRAIN_NAMES + ACCEL_NAMES
N_MEAS = len(MEASUREMENT_NAMES)


@kernel
def h_x(x_p: np.ndarray, theta_p: np.ndarray) -> np.ndarray:
    """State measurements, Eq. (22). Returns shape (7,)."""
    return h_x_jacobian(theta_p) @ x_p


@kernel
def h_x_jacobian(theta_p: np.ndarray) -> np.ndarray:
    """:math:`\\partial h_x / \\partial x_p`, shape (7, 7); Eq. (22) is linear in x_p."""
    c, s = np.cos(theta_p[0]), np.sin(theta_p[0])
    H = np.eye(7)
    H[0, 0], H[0, 1] = c, s
    H[1, 0], H[1, 1] = -s, c
    return H


@kernel
def h_eps(y_f: np.ndarray, u: np.ndarray, theta_p: np.ndarray, pv: np.ndarray,
          s_f: float) -> np.ndarray:
    r"""Strain measurements as equivalent net forces, Eq. (24). Returns shape (3,).

    .. math::
        [F_{fl} - F_{fr} - F_{hl} + F_{hr} + F_{xl} - F_{xr},\;
         F_{xl}\cos\beta_l + F_{yl}\sin\beta_l,\;
         -F_{xr}\cos\beta_r + F_{yr}\sin\beta_r]
    """
    D_y, D_u = h_eps_jacobians(theta_p, pv, s_f)
    return D_y @ y_f + D_u @ u


@kernel
def h_eps_jacobians(theta_p: np.ndarray, pv: np.ndarray,
                    s_f: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of Eq. (24) with respect to ``y_f`` (3, 8) and ``u`` (3, 6)."""
    b_l, b_r = theta_p[1], theta_p[2]
    mu_s = pv[imu] * s_f
    D_y = np.zeros((3, 8))
    D_y[0, 0] = mu_s
    D_y[0, 1] = -mu_s
    D_y[0, 2] = 1.0
    D_y[0, 3] = -1.0
    D_y[1, 2] = np.cos(b_l)
    D_y[1, 4] = np.sin(b_l)
    D_y[2, 3] = -np.cos(b_r)
    D_y[2, 5] = np.sin(b_r)
    D_u = np.zeros((3, 6))
    D_u[0, 0] = -1.0
    D_u[0, 1] = 1.0
    return D_y, D_u


@kernel
def accel_map(x_p: np.ndarray, theta_p: np.ndarray,
              pv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The acceleration model :math:`h_a = C \dot x_p + q`, Eq. (26)-(32) with gravity.

    Returns
    -------
    C : ndarray, shape (8, 7)
        Map from the generalised accelerations :math:`\dot x_p`.
    q : ndarray, shape (8,)
        Centripetal terms and the gravity part of the specific force.
    dq : ndarray, shape (8, 7)
        :math:`\partial q / \partial x_p`.
    """
    th, b_l, b_r = theta_p[0], theta_p[1], theta_p[2]
    c, s = np.cos(th), np.sin(th)
    thd, pld, prd = x_p[2], x_p[3], x_p[4]
    P, Q, g = pv[iP], pv[iQ], pv[ig]
    S_a, R_al, R_ar = pv[iS_a], pv[iR_al], pv[iR_ar]
    L_r, L_t = pv[iL_r], pv[iL_theta]
    # Chassis-local CM acceleration, Eq. (26)-(27): rows over [x_dd, y_dd].
    dd = np.array([c, s])
    hd = np.array([-s, c])
    # Gravity part of the specific force in chassis-local axes: R(th)^T (0, g).
    g_d, g_h = g * s, g * c
    C = np.zeros((8, 7))
    q = np.zeros(8)
    dq = np.zeros((8, 7))
    # Chassis accelerometers at (-S_a, R_al) and (+S_a, R_ar), Eq. (32) rows 1-4.
    C[0, 0:2] = dd
    C[0, 2] = -R_al
    q[0] = S_a * thd * thd + g_d
    dq[0, 2] = 2.0 * S_a * thd
    C[1, 0:2] = hd
    C[1, 2] = -S_a
    q[1] = -R_al * thd * thd + g_h
    dq[1, 2] = -2.0 * R_al * thd
    C[2, 0:2] = dd
    C[2, 2] = -R_ar
    q[2] = -S_a * thd * thd + g_d
    dq[2, 2] = -2.0 * S_a * thd
    C[3, 0:2] = hd
    C[3, 2] = S_a
    q[3] = -R_ar * thd * thd + g_h
    dq[3, 2] = -2.0 * R_ar * thd
    # Pivot accelerations, Eq. (28)-(31): d_pl = d_dd - Q th_dd + P thd^2, ...
    # Each as (coefficients over [x_dd, y_dd], th_dd coefficient, thd^2 coefficient).
    piv = (
        (dd, -Q, P), (hd, -P, -Q),    # left:  d_pl, h_pl
        (dd, -Q, -P), (hd, P, -Q),    # right: d_pr, h_pr
    )
    # Arm accelerometers at the drum axes, Eq. (32) rows 5-8, as projections of the
    # pivot acceleration (plus gravity) on e_theta and e_r, chassis-local.
    sbl, cbl, sbr, cbr = np.sin(b_l), np.cos(b_l), np.sin(b_r), np.cos(b_r)
    rows = (
        # (row, coefficient on d_p, coefficient on h_p, side, state index of phi)
        (4, sbl, cbl, 0, 3, L_r, L_t),    # a_theta_l: + L_r phi_dd + L_theta phi_d^2
        (5, -cbl, sbl, 0, 3, L_t, -L_r),  # a_r_l:     + L_theta phi_dd - L_r phi_d^2
        (6, -sbr, cbr, 1, 4, L_r, L_t),   # a_theta_r
        (7, cbr, sbr, 1, 4, L_t, -L_r),   # a_r_r
    )
    for row, kd, kh, side, iphi, k_dd, k_d2 in rows:
        pd, ph = piv[2 * side], piv[2 * side + 1]
        C[row, 0:2] = kd * pd[0] + kh * ph[0]
        C[row, 2] = kd * pd[1] + kh * ph[1]
        C[row, iphi] = k_dd
        phid = pld if iphi == 3 else prd
        q[row] = (kd * pd[2] + kh * ph[2]) * thd * thd + k_d2 * phid * phid \
            + kd * g_d + kh * g_h
        dq[row, 2] = 2.0 * (kd * pd[2] + kh * ph[2]) * thd
        dq[row, iphi] = 2.0 * k_d2 * phid
    return C, q, dq


@kernel
def h_a(x_p: np.ndarray, xdot_p: np.ndarray, theta_p: np.ndarray,
        pv: np.ndarray) -> np.ndarray:
    """Accelerometer specific forces, Eq. (32) plus gravity. Returns shape (8,)."""
    C, q, _ = accel_map(x_p, theta_p, pv)
    return C @ xdot_p + q
