"""An independent Lagrangian derivation of the 7-DOF planar shearer with sympy.

Built only from the geometry in shared/design/seed-errata.md (body points, kinetic
and potential energy, virtual work of the applied forces), never from the paper's
printed equations, so that it can check :mod:`model.plant` and
:mod:`model.measurement`.
"""

from __future__ import annotations

from functools import lru_cache

import sympy as sp

NAMES = ["M_c", "J_c", "M_h", "P", "Q", "S_s", "R_s", "R_h", "M_a", "J_a", "J_d",
         "K_r", "K_theta", "L_r", "L_theta", "g", "mu", "S_a", "R_al", "R_ar"]


@lru_cache(maxsize=1)
def derive():  # type: ignore[no-untyped-def]
    t = sp.Symbol("t")
    pv = sp.symbols(NAMES)
    (M_c, J_c, M_h, P, Q, S_s, R_s, R_h, M_a, J_a, J_d, K_r, K_t, L_r, L_t, g, mu,
     S_a, R_al, R_ar) = pv
    qf = [sp.Function(n)(t) for n in ("x", "y", "th", "phl", "phr", "tdl", "tdr")]
    x, y, th, phl, phr, tdl, tdr = qf
    qd = [sp.diff(q, t) for q in qf]
    R = sp.Matrix([[sp.cos(th), -sp.sin(th)], [sp.sin(th), sp.cos(th)]])
    cm = sp.Matrix([x, y])
    piv_l = cm + R * sp.Matrix([-P, Q])
    piv_r = cm + R * sp.Matrix([P, Q])
    # Global arm vectors: the left arm is the mirror image of the right (errata).
    def arm_vec(phi, a, b, mirror):
        v = sp.Matrix([a * sp.cos(phi) + b * sp.sin(phi), a * sp.sin(phi) - b * sp.cos(phi)])
        return sp.Matrix([-v[0], v[1]]) if mirror else v
    arm_l = piv_l + arm_vec(phl, K_r, K_t, True)
    arm_r = piv_r + arm_vec(phr, K_r, K_t, False)
    drum_l = piv_l + arm_vec(phl, L_r, L_t, True)
    drum_r = piv_r + arm_vec(phr, L_r, L_t, False)
    vel = lambda p: sp.diff(p, t)  # noqa: E731
    T = (sp.Rational(1, 2) * M_c * (vel(cm).dot(vel(cm))) + sp.Rational(1, 2) * J_c * qd[2] ** 2
         + sp.Rational(1, 2) * M_a * vel(arm_l).dot(vel(arm_l))
         + sp.Rational(1, 2) * M_a * vel(arm_r).dot(vel(arm_r))
         + sp.Rational(1, 2) * J_a * (qd[3] ** 2 + qd[4] ** 2)
         + sp.Rational(1, 2) * J_d * (qd[5] ** 2 + qd[6] ** 2))
    u_h = qd[0] * sp.cos(th) + qd[1] * sp.sin(th) + R_h * qd[2]
    T += 2 * sp.Rational(1, 2) * M_h * u_h ** 2
    V = g * (M_c * y + M_a * arm_l[1] + M_a * arm_r[1])
    # Applied forces (chassis-local components rotated to global) and their points.
    F = sp.symbols("F_nl F_nr F_xl F_xr F_yl F_yr T_cl T_cr")
    U = sp.symbols("F_hl F_hr T_dl T_dr M_rl M_rr")
    s_f = sp.Symbol("s_f")
    F_nl, F_nr, F_xl, F_xr, F_yl, F_yr, T_cl, T_cr = F
    F_hl, F_hr, T_dl, T_dr, M_rl, M_rr = U
    skid_l = cm + R * sp.Matrix([-S_s, -R_s])
    skid_r = cm + R * sp.Matrix([S_s, -R_s])
    sprocket = cm + R * sp.Matrix([0, -R_h])
    loads = [
        (skid_l, R * sp.Matrix([-mu * s_f * F_nl, F_nl])),
        (skid_r, R * sp.Matrix([-mu * s_f * F_nr, F_nr])),
        (sprocket, R * sp.Matrix([F_hl + F_hr, 0])),
        (drum_l, R * sp.Matrix([-F_xl, F_yl])),
        (drum_r, R * sp.Matrix([-F_xr, F_yr])),
    ]
    # Moments on relative angles: beta_l = phl + th, beta_r = phr - th; drive torques
    # act between arm and drum: relative drum angles tdl + phl, tdr - phr.
    beta_l, beta_r = phl + th, phr - th
    work_angles = (M_rl * beta_l + M_rr * beta_r + T_dl * (tdl + phl) + T_dr * (tdr - phr)
                   - T_cl * tdl - T_cr * tdr)
    n = 7
    Qgen = []
    for k in range(n):
        qk = qf[k]
        val = sum(f.dot(sp.diff(p, qk)) for p, f in loads) + sp.diff(work_angles, qk)
        Qgen.append(sp.simplify(val))
    # Lagrange: d/dt dT/dqd - dT/dq + dV/dq = Q  ->  M qdd = Q - dV/dq - (Mdot qd - dT/dq)
    qdd = [sp.diff(q, t, 2) for q in qf]
    as_ = sp.symbols("xdd ydd thdd phldd phrdd tdldd tdrdd")
    sub2 = [(qdd[k], as_[k]) for k in range(n)]
    eqs = [(sp.diff(sp.diff(T, qd[k]), t) - sp.diff(T, qf[k]) + sp.diff(V, qf[k])
            - Qgen[k]).subs(sub2) for k in range(n)]
    Mmat = sp.Matrix(n, n, lambda i, j: sp.diff(eqs[i], as_[j]))
    rest = sp.Matrix([-eqs[i].subs(dict.fromkeys(as_, 0)) for i in range(n)])
    # Replace functions by plain symbols for lambdify.
    qs = sp.symbols("x y th phl phr tdl tdr")
    vs = sp.symbols("xd yd thd phld phrd tdld tdrd")
    sub = [(qd[k], vs[k]) for k in range(n)] + [(qf[k], qs[k]) for k in range(n)]
    Mmat = Mmat.subs(sub)
    rest = rest.subs(sub)
    # Accelerometer points: kinematic acceleration minus gravity, in sensor axes.
    acc_l = cm + R * sp.Matrix([-S_a, R_al])
    acc_r = cm + R * sp.Matrix([S_a, R_ar])
    e_r_l = R * sp.Matrix([-sp.cos(beta_l), sp.sin(beta_l)])
    e_t_l = R * sp.Matrix([sp.sin(beta_l), sp.cos(beta_l)])
    e_r_r = R * sp.Matrix([sp.cos(beta_r), sp.sin(beta_r)])
    e_t_r = R * sp.Matrix([-sp.sin(beta_r), sp.cos(beta_r)])
    ex, ey = R * sp.Matrix([1, 0]), R * sp.Matrix([0, 1])
    grav = sp.Matrix([0, -g])
    def sf(p):
        return sp.diff(p, t, 2) - grav
    acc = [sf(acc_l).dot(ex), sf(acc_l).dot(ey), sf(acc_r).dot(ex), sf(acc_r).dot(ey),
           sf(drum_l).dot(e_t_l), sf(drum_l).dot(e_r_l), sf(drum_r).dot(e_t_r),
           sf(drum_r).dot(e_r_r)]
    acc_m = sp.Matrix(acc).subs(sub2).subs(sub)
    args = (qs, vs, F, U, s_f, pv)
    fM = sp.lambdify(args, Mmat, "numpy")
    fR = sp.lambdify(args, rest, "numpy")
    fA = sp.lambdify((qs, vs, as_, pv), acc_m, "numpy")
    return fM, fR, fA
