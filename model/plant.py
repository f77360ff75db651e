r"""Rigid-body plant model of the shearer, Eq. (1)-(13) of Reid et al. (2014), errata applied.

Seven generalised coordinates ``q = [x, y, theta_z, phi_l, phi_r, theta_dl, theta_dr]``
with the global arm angles ``phi_l = beta_l - theta_z`` and ``phi_r = beta_r + theta_z``.
The plant state is the velocity vector, Eq. (1):

.. math::
    x_p = [\dot x,\ \dot y,\ \dot\theta_z,\ \dot\beta_l - \dot\theta_z,\
           \dot\beta_r + \dot\theta_z,\ \dot\theta_{dl},\ \dot\theta_{dr}]^T

and the dynamics are :math:`M(\theta_p)\,\dot x_p = f_p(x_p, y_f, u, \theta_p)`, Eq. (4),
with the orientations :math:`\theta_p = [\theta_z, \beta_l, \beta_r]` as known parameters,
Eq. (5). Array conventions (all float64):

- ``x_p`` (7,) the state above;
- ``y_f`` (8,) unknown forces ``[F_nl, F_nr, F_xl, F_xr, F_yl, F_yr, T_cl, T_cr]``, Eq. (3);
- ``u`` (6,) known inputs ``[F_hl, F_hr, T_dl, T_dr, M_rl, M_rr]``, Eq. (2) (gravity ``g``
  is a parameter);
- ``theta_p`` (3,) ``[theta_z, beta_l, beta_r]``;
- ``pv`` (20,) constants from :meth:`model.params.ShearerParams.plant_vector`;
- ``s_f`` the friction direction factor in [-1, 1]: skid friction is
  ``F_f = mu * F_n * s_f`` (Sec. 2: Coulomb friction as a function of the normal
  forces); ``s_f`` is ``sign`` of the chassis-local haulage velocity, regularised.

Two variants of :math:`f_p`: the paper's (``exact=False``), which leaves out the
velocity-product terms of the haulage masses ``M_h``, and the exact Lagrangian one
(``exact=True``) used by the simulator. Both share :func:`mass_matrix`, Eq. (6).

Every function is plain NumPy on scalars, compiled by numba on first use
(:mod:`model._jit`); ``fn.py_func`` is the uncompiled twin. The tests compare the two
and check the physics against an independent symbolic (sympy) Lagrangian derivation.
"""

from __future__ import annotations

import numpy as np

from ._jit import kernel

__all__ = [
    "FORCE_NAMES",
    "INPUT_NAMES",
    "N_FORCES",
    "N_INPUTS",
    "N_STATE",
    "STATE_NAMES",
    "accelerations",
    "mass_matrix",
    "rhs",
    "rhs_jacobians",
    "state_jacobians",
]

N_STATE = 7
N_FORCES = 8
N_INPUTS = 6
STATE_NAMES = ("x_dot", "y_dot", "theta_z_dot", "phi_l_dot", "phi_r_dot",
               "theta_dl_dot", "theta_dr_dot")
FORCE_NAMES = ("F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr")
INPUT_NAMES = ("F_hl", "F_hr", "T_dl", "T_dr", "M_rl", "M_rr")

# Indices into the packed constant vector ``pv``.
iM_c, iJ_c, iM_h, iP, iQ, iS_s, iR_s, iR_h = 0, 1, 2, 3, 4, 5, 6, 7
iM_a, iJ_a, iJ_d, iK_r, iK_theta, iL_r, iL_theta = 8, 9, 10, 11, 12, 13, 14
ig, imu, iS_a, iR_al, iR_ar = 15, 16, 17, 18, 19


@kernel
def x_a(phi: float, pv: np.ndarray) -> float:
    """Arm CM offset, Eq. (8): ``K_r cos(phi) + K_theta sin(phi)`` (global arm angle)."""
    return pv[iK_r] * np.cos(phi) + pv[iK_theta] * np.sin(phi)


@kernel
def y_a(phi: float, pv: np.ndarray) -> float:
    """Arm CM offset, Eq. (9): ``K_r sin(phi) - K_theta cos(phi)`` (global arm angle)."""
    return pv[iK_r] * np.sin(phi) - pv[iK_theta] * np.cos(phi)


@kernel
def x_d(beta: float, pv: np.ndarray) -> float:
    """Drum axis offset, Eq. (10): ``L_r cos(beta) + L_theta sin(beta)`` (chassis-local)."""
    return pv[iL_r] * np.cos(beta) + pv[iL_theta] * np.sin(beta)


@kernel
def y_d(beta: float, pv: np.ndarray) -> float:
    """Drum axis offset, Eq. (11): ``L_r sin(beta) - L_theta cos(beta)`` (chassis-local)."""
    return pv[iL_r] * np.sin(beta) - pv[iL_theta] * np.cos(beta)


@kernel
def rr_a(beta: float, pv: np.ndarray) -> float:
    """Eq. (12): ``(P K_r - Q K_theta) cos(beta) + (P K_theta + Q K_r) sin(beta)``."""
    P, Q, K_r, K_t = pv[iP], pv[iQ], pv[iK_r], pv[iK_theta]
    return (P * K_r - Q * K_t) * np.cos(beta) + (P * K_t + Q * K_r) * np.sin(beta)


@kernel
def rr_c(beta: float, pv: np.ndarray) -> float:
    """Eq. (13): ``(P K_r - Q K_theta) sin(beta) - (P K_theta + Q K_r) cos(beta)``."""
    P, Q, K_r, K_t = pv[iP], pv[iQ], pv[iK_r], pv[iK_theta]
    return (P * K_r - Q * K_t) * np.sin(beta) - (P * K_t + Q * K_r) * np.cos(beta)


@kernel
def mass_matrix(theta_p: np.ndarray, pv: np.ndarray) -> np.ndarray:
    r"""Rigid-body inertia matrix :math:`M(\theta_p)`, Eq. (6) as corrected in the errata.

    Returns
    -------
    M : ndarray, shape (7, 7)
        Symmetric positive definite.
    """
    th, b_l, b_r = theta_p[0], theta_p[1], theta_p[2]
    phi_l = b_l - th
    phi_r = b_r + th
    c, s = np.cos(th), np.sin(th)
    M_c, J_c, M_h = pv[iM_c], pv[iJ_c], pv[iM_h]
    P, Q, R_h = pv[iP], pv[iQ], pv[iR_h]
    M_a, J_a, J_d = pv[iM_a], pv[iJ_a], pv[iJ_d]
    A = -2.0 * M_a * Q + 2.0 * M_h * R_h
    J_arm = J_a + M_a * (pv[iK_r] ** 2 + pv[iK_theta] ** 2)
    M = np.zeros((7, 7))
    M[0, 0] = M_c + 2.0 * M_a + 2.0 * M_h * c * c
    M[0, 1] = 2.0 * M_h * c * s
    M[0, 2] = A * c
    M[0, 3] = M_a * y_a(phi_l, pv)
    M[0, 4] = -M_a * y_a(phi_r, pv)
    M[1, 1] = M_c + 2.0 * M_a + 2.0 * M_h * s * s
    M[1, 2] = A * s
    M[1, 3] = M_a * x_a(phi_l, pv)
    M[1, 4] = M_a * x_a(phi_r, pv)
    M[2, 2] = J_c + 2.0 * M_a * (P * P + Q * Q) + 2.0 * M_h * R_h * R_h
    M[2, 3] = -M_a * rr_a(b_l, pv)
    M[2, 4] = M_a * rr_a(b_r, pv)
    M[3, 3] = J_arm
    M[4, 4] = J_arm
    M[5, 5] = J_d
    M[6, 6] = J_d
    for i in range(7):
        for j in range(i):
            M[i, j] = M[j, i]
    return M


@kernel
def rhs(
    x_p: np.ndarray,
    y_f: np.ndarray,
    u: np.ndarray,
    theta_p: np.ndarray,
    pv: np.ndarray,
    s_f: float,
    exact: bool,
) -> np.ndarray:
    r"""Right-hand side :math:`f_p(x_p, y_f, u, \theta_p)`, Eq. (7).

    With ``exact=True`` the velocity-product terms of the haulage masses are added
    (errata to Eq. 7): with :math:`u_h = \dot x c + \dot y s + R_h \dot\theta_z` and
    :math:`w = -\dot x s + \dot y c`,

    .. math::
        f_1 \mathrel{-}= 2 M_h \dot\theta_z (c w - s u_h),\quad
        f_2 \mathrel{-}= 2 M_h \dot\theta_z (s w + c u_h),\quad
        f_3 \mathrel{-}= 2 M_h w (R_h \dot\theta_z - u_h).

    Returns
    -------
    f : ndarray, shape (7,)
    """
    th, b_l, b_r = theta_p[0], theta_p[1], theta_p[2]
    phi_l = b_l - th
    phi_r = b_r + th
    c, s = np.cos(th), np.sin(th)
    xd, yd, thd, pld, prd = x_p[0], x_p[1], x_p[2], x_p[3], x_p[4]
    F_nl, F_nr, F_xl, F_xr = y_f[0], y_f[1], y_f[2], y_f[3]
    F_yl, F_yr, T_cl, T_cr = y_f[4], y_f[5], y_f[6], y_f[7]
    F_hl, F_hr, T_dl, T_dr, M_rl, M_rr = u[0], u[1], u[2], u[3], u[4], u[5]
    M_c, M_h, P, Q = pv[iM_c], pv[iM_h], pv[iP], pv[iQ]
    S_s, R_s, R_h, M_a, g = pv[iS_s], pv[iR_s], pv[iR_h], pv[iM_a], pv[ig]
    F_fl = pv[imu] * F_nl * s_f
    F_fr = pv[imu] * F_nr * s_f
    F_long = F_hl + F_hr - F_fl - F_fr - F_xl - F_xr
    F_vert = F_nl + F_nr + F_yl + F_yr
    f = np.zeros(7)
    f[0] = (-2.0 * M_a * Q * s * thd * thd
            - M_a * x_a(phi_l, pv) * pld * pld + M_a * x_a(phi_r, pv) * prd * prd
            + F_long * c - F_vert * s)
    f[1] = (2.0 * M_a * Q * c * thd * thd
            + M_a * y_a(phi_l, pv) * pld * pld + M_a * y_a(phi_r, pv) * prd * prd
            + F_long * s + F_vert * c - (M_c + 2.0 * M_a) * g)
    f[2] = (-M_a * rr_c(b_l, pv) * pld * pld + M_a * rr_c(b_r, pv) * prd * prd
            + M_rl - M_rr + R_h * (F_hl + F_hr) - S_s * (F_nl - F_nr) - R_s * (F_fl + F_fr)
            + Q * (F_xl + F_xr) - P * (F_yl - F_yr) + 2.0 * M_a * Q * s * g)
    f[3] = (-M_a * rr_c(b_l, pv) * thd * thd + M_rl + T_dl
            - F_xl * y_d(b_l, pv) + F_yl * x_d(b_l, pv) - M_a * x_a(phi_l, pv) * g)
    f[4] = (-M_a * rr_c(b_r, pv) * thd * thd + M_rr - T_dr
            + F_xr * y_d(b_r, pv) + F_yr * x_d(b_r, pv) - M_a * x_a(phi_r, pv) * g)
    f[5] = T_dl - T_cl
    f[6] = T_dr - T_cr
    if exact:
        u_h = xd * c + yd * s + R_h * thd
        w = -xd * s + yd * c
        f[0] -= 2.0 * M_h * thd * (c * w - s * u_h)
        f[1] -= 2.0 * M_h * thd * (s * w + c * u_h)
        f[2] -= 2.0 * M_h * w * (R_h * thd - u_h)
    return f


@kernel
def rhs_jacobians(
    x_p: np.ndarray,
    theta_p: np.ndarray,
    pv: np.ndarray,
    s_f: float,
    exact: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Analytic Jacobians of :func:`rhs` (with ``theta_p`` and ``s_f`` held fixed).

    :math:`f_p` is quadratic in :math:`x_p` and linear in :math:`y_f` and :math:`u`, so
    the force and input Jacobians do not depend on them.

    Returns
    -------
    dfdx : ndarray, shape (7, 7)
    dfdy : ndarray, shape (7, 8)
    dfdu : ndarray, shape (7, 6)
    """
    th, b_l, b_r = theta_p[0], theta_p[1], theta_p[2]
    phi_l = b_l - th
    phi_r = b_r + th
    c, s = np.cos(th), np.sin(th)
    xd, yd, thd, pld, prd = x_p[0], x_p[1], x_p[2], x_p[3], x_p[4]
    M_h, P, Q = pv[iM_h], pv[iP], pv[iQ]
    S_s, R_s, R_h, M_a = pv[iS_s], pv[iR_s], pv[iR_h], pv[iM_a]
    mu_s = pv[imu] * s_f

    dfdx = np.zeros((7, 7))
    dfdx[0, 2] = -4.0 * M_a * Q * s * thd
    dfdx[0, 3] = -2.0 * M_a * x_a(phi_l, pv) * pld
    dfdx[0, 4] = 2.0 * M_a * x_a(phi_r, pv) * prd
    dfdx[1, 2] = 4.0 * M_a * Q * c * thd
    dfdx[1, 3] = 2.0 * M_a * y_a(phi_l, pv) * pld
    dfdx[1, 4] = 2.0 * M_a * y_a(phi_r, pv) * prd
    dfdx[2, 3] = -2.0 * M_a * rr_c(b_l, pv) * pld
    dfdx[2, 4] = 2.0 * M_a * rr_c(b_r, pv) * prd
    dfdx[3, 2] = -2.0 * M_a * rr_c(b_l, pv) * thd
    dfdx[4, 2] = -2.0 * M_a * rr_c(b_r, pv) * thd
    if exact:
        u_h = xd * c + yd * s + R_h * thd
        w = -xd * s + yd * c
        k = 2.0 * M_h
        # h1 = k thd (c w - s u_h)
        dfdx[0, 0] -= k * thd * (-2.0 * c * s)
        dfdx[0, 1] -= k * thd * (c * c - s * s)
        dfdx[0, 2] -= k * (c * w - s * u_h) - k * thd * s * R_h
        # h2 = k thd (s w + c u_h)
        dfdx[1, 0] -= k * thd * (c * c - s * s)
        dfdx[1, 1] -= k * thd * (2.0 * s * c)
        dfdx[1, 2] -= k * (s * w + c * u_h) + k * thd * c * R_h
        # h3 = k w (R_h thd - u_h) = k w (-xd c - yd s)
        dfdx[2, 0] -= k * (-s * (R_h * thd - u_h) - w * c)
        dfdx[2, 1] -= k * (c * (R_h * thd - u_h) - w * s)

    dfdy = np.zeros((7, 8))
    for j in range(2):
        dfdy[0, j] = -mu_s * c - s
        dfdy[1, j] = -mu_s * s + c
    dfdy[2, 0] = -S_s - R_s * mu_s
    dfdy[2, 1] = S_s - R_s * mu_s
    for j in (2, 3):
        dfdy[0, j] = -c
        dfdy[1, j] = -s
        dfdy[2, j] = Q
    for j in (4, 5):
        dfdy[0, j] = -s
        dfdy[1, j] = c
    dfdy[2, 4] = -P
    dfdy[2, 5] = P
    dfdy[3, 2] = -y_d(b_l, pv)
    dfdy[3, 4] = x_d(b_l, pv)
    dfdy[4, 3] = y_d(b_r, pv)
    dfdy[4, 5] = x_d(b_r, pv)
    dfdy[5, 6] = -1.0
    dfdy[6, 7] = -1.0

    dfdu = np.zeros((7, 6))
    dfdu[0, 0] = c
    dfdu[0, 1] = c
    dfdu[1, 0] = s
    dfdu[1, 1] = s
    dfdu[2, 0] = R_h
    dfdu[2, 1] = R_h
    dfdu[2, 4] = 1.0
    dfdu[2, 5] = -1.0
    dfdu[3, 2] = 1.0
    dfdu[3, 4] = 1.0
    dfdu[4, 3] = -1.0
    dfdu[4, 5] = 1.0
    dfdu[5, 2] = 1.0
    dfdu[6, 3] = 1.0
    return dfdx, dfdy, dfdu


@kernel
def accelerations(
    x_p: np.ndarray,
    y_f: np.ndarray,
    u: np.ndarray,
    theta_p: np.ndarray,
    pv: np.ndarray,
    s_f: float,
    exact: bool,
) -> np.ndarray:
    r""":math:`\dot x_p = M^{-1} f_p`, Eq. (4)."""
    return np.linalg.solve(mass_matrix(theta_p, pv), rhs(x_p, y_f, u, theta_p, pv, s_f, exact))


@kernel
def state_jacobians(
    x_p: np.ndarray,
    theta_p: np.ndarray,
    pv: np.ndarray,
    s_f: float,
    exact: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Jacobians of :math:`\dot x_p = M^{-1} f_p`: ``(A, B, G)`` with respect to
    the state (7, 7), the unknown forces (7, 8) and the known inputs (7, 6)."""
    M = mass_matrix(theta_p, pv)
    dfdx, dfdy, dfdu = rhs_jacobians(x_p, theta_p, pv, s_f, exact)
    return np.linalg.solve(M, dfdx), np.linalg.solve(M, dfdy), np.linalg.solve(M, dfdu)
