r"""Compiled kernels of the simulator: the whole per-step recurrence, nothing else.

Every function here is plain NumPy on scalars and small arrays, compiled by numba
(:func:`model._jit.kernel`); ``fn.py_func`` is the uncompiled twin. The tests run a short
stretch of :func:`integrate_block` both ways and compare (style.md #14).

Integration
-----------
Fixed-step classical Runge-Kutta (RK4) on the state ``z`` (:data:`NZ` entries): the
positions ``q`` and velocities ``x_p`` of the exact plant (Eq. 4, ``exact=True``), the
drive states and the horizon-control lock angles. The cutting loads ``F_x, F_y, T_c``
come from the per-pick model at the start of each step and are held over it (zero-order
hold, as the paper's Simulink/rigid-body co-simulation exchanged them); the skid
springs, friction, cylinder springs and drives are evaluated at every RK4 stage.

Why a 1 ms step (``[simulation].step``): the stiffest elements are the regularised
Coulomb friction at standstill, ``mu (F_nl + F_nr) / (v_s (M_c + 2 M_a + 2 M_h))`` ~ 700
1/s, the skid springs (vertical and pitch modes ~ 60 rad/s, damped at ~ 80 1/s) and the
cutter drives (Kloss slope over ``J_d`` ~ 80 1/s, torque lag 50 1/s). RK4 is stable for
``|lambda| dt < 2.78``; 1 ms gives ``|lambda| dt <= 0.7`` at standstill and < 0.1 while
moving. The cutting loads are held over a step, so what matters is how fast they
change: a pick passes every ``2 pi / (44 * 4.65)`` = 31 ms; its chip starts (and on the
leading drum ends) at zero thickness (milling law), its edge force builds up with the
chip, the trailing drum's chips fade out over the breakout length before the bench
(~ 0.25 m of tip path, ~ 60 steps) and a chip passes from coal into rock over its own
depth as it crosses a horizon (~ 10 steps), so no force steps within a step.

Conventions (module docstring of :mod:`model.plant`): ``q = [x, y, theta_z, phi_l, phi_r,
theta_dl, theta_dr]``; each drum receives ``(-F_x, +F_y)`` in chassis-local axes at its
axis; ``J_d theta_dd = T_d - T_c``; the left drum turns counter-clockwise, the right drum
clockwise (:data:`DRUM_SIGN`); ``theta_d`` is the global angle of the drum's reference
pick from +x.
"""

from __future__ import annotations

import math

import numpy as np

from model._jit import kernel
from model.cutting import bench_chip
from model.measurement import accel_map, h_eps_jacobians
from model.plant import iL_r, iL_theta, imu, iP, iQ, iR_h, iR_s, iS_s, mass_matrix, rhs

__all__ = [
    "DRUM_SIGN",
    "NZ",
    "N_CV",
    "N_REC",
    "REC_NAMES",
    "integrate_block",
]

# --- constant vector ``cv`` (packed by sim.machine.pack_constants) ---------------------
C_DT = 0
C_R = 1            # drum (pick-tip) radius [m]
C_WEB = 2
C_KC = 3           # K_c of coal [N/m^2]
C_RN_COAL = 4
C_RN_ROCK = 5
C_RN_WORN = 6
C_FEDGE = 7
C_CHIP_SIG = 8     # lognormal sigma of the chip-breakage multiplier
C_WEAR_E = 9
C_SYNC = 10        # synchronous speed at the drum [rad/s]
C_TB = 11          # Kloss breakdown torque at the drum [N m]
C_SB = 12          # breakdown slip [-]
C_TLAG = 13
C_TRATED = 14
C_BRAKE_T = 15
C_BRAKE_W = 16
C_KP = 17
C_KI = 18
C_FLAG = 19
C_FMAX = 20
C_ACC = 21
C_LC_START = 22
C_LC_GAIN = 23
C_LC_BAND = 24
C_LC_LAG = 25
C_KH = 26          # cylinder rotational stiffness [N m/rad]
C_CH = 27
C_RAM = 28
C_HGAIN = 29
C_KS = 30          # skid stiffness [N/m]
C_CS = 31
C_VS = 32          # stiction speed [m/s]
C_GX0 = 33         # face grid origin [m]
C_GDX = 34         # face grid step [m]
C_RATIO1 = 35      # K_c ratio of material code 1 (shale)
C_RATIO2 = 36      # ... code 2 (sandstone)
C_EDGE_H = 37      # chip thickness at which the edge force is fully built up [m]
C_BREAKOUT = 38    # breakout length at a free surface over the chip thickness [-]
C_MU_FIELD = 39    # 1: the skid friction follows the face's field (F_MU) and drift; 0: pv's mu
C_MU_MIN = 40      # least friction of the field [-]
C_MU_SPAN = 41     # mu_max - mu_min [-]
C_MU_D0 = 42       # friction drift term at the block's first step (sim.machine.friction_drift)
C_MU_D1 = 43       # ... its change per step over the block
C_T_AMB = 44       # ambient temperature [deg C]
C_T_CUT = 45       # temperature approached while a cutter drive runs [deg C]
C_T_TAU = 46       # thermal time constant [s]
N_CV = 47

# --- face grid rows ``face[k, i]`` at x = x0 + i dx -------------------------------------
F_PAN = 0          # pan top (skid contact) height [m]
F_FLOOR = 1        # geological floor horizon [m]
F_ROOF = 2         # geological roof horizon [m]
F_ROOF_MAT = 3     # material code above the roof (1 shale, 2 sandstone)
F_FLOOR_MAT = 4    # material code below the floor
F_HARD = 5         # coal hardness multiplier (lognormal) [-]
F_ROOF_PLAN = 6    # horizon-control target for the leading drum's top [m]
F_FLOOR_PLAN = 7   # ... for the trailing drum's bottom [m]
F_BENCH = 8        # top of what the leading drum left on this pass [m]
F_PLY = 9          # ply hardness multiplier by height above the planned floor: cell i at
                   # height i dx (the seam's layering; same step as the face grid) [-]
F_MU = 10          # latent skid-friction field along the face (sim.machine.friction_field)
N_FACE = 11

# --- pass vector ``ps`` -----------------------------------------------------------------
P_DIR = 0          # +1 cutting towards +x (right drum leads), -1 towards -x
P_FRONT_L = 1      # initial flat coal front seen by the left drum, along the travel [m]
P_FRONT_R = 2
P_SNAKE_S0 = 3     # along-travel position where the new web starts (sump taper) [m]
P_SNAKE_LEN = 4    # taper length; 0 = full web everywhere [m]
P_BENCH_IDX = 5    # last grid cell the leading drum wrote into the bench
N_PS = 6

# --- pick state ``pk[k, d, i]`` ---------------------------------------------------------
K_PREV = 0         # cos of the pick angle from the travel direction, previous step
K_ACTIVE = 1       # 1 while a present pick sweeps the front half
K_FEED = 2         # feed since the previous present pick of its line [m]
K_MULT = 3         # chip-breakage multiplier of this engagement [-]
N_PK = 4

# --- command table rows ``cmd[i] = [t_start, v_cmd, on_l, on_r, bias]`` --------------------
M_T, M_V, M_ONL, M_ONR, M_BIAS = 0, 1, 2, 3, 4
N_CMD_COLS = 5

# --- state ``z`` -----------------------------------------------------------------------
Z_Q = 0            # 7 generalised coordinates
Z_XP = 7           # 7 velocities (plant state x_p)
Z_TDL = 14         # cutter drive torques at the drums (T_dl, T_dr) [N m]
Z_TDR = 15
Z_FHL = 16         # haulage forces F_hl, F_hr [N]
Z_FHR = 17
Z_INT = 18         # haulage speed controller integral (total force) [N]
Z_ODO = 19         # odometry: integral of the sprocket speed [m]
Z_LOCKL = 20       # cylinder lock angles (beta) moved by horizon control [rad]
Z_LOCKR = 21
Z_LC = 22          # load-control speed factor [-]
Z_VREF = 23        # ramped haulage speed reference [m/s]
Z_TEMP = 24        # machine temperature [deg C]
NZ = 25

_SQRT_HALF = math.sqrt(0.5)

#: Nominal rotation sense of the drums: left counter-clockwise, right clockwise.
DRUM_SIGN = (1.0, -1.0)

REC_NAMES = (
    "x", "y", "theta_z", "phi_l", "phi_r", "theta_dl", "theta_dr",
    "x_dot", "y_dot", "theta_z_dot", "phi_l_dot", "phi_r_dot", "theta_dl_dot", "theta_dr_dot",
    "x_ddot", "y_ddot", "theta_z_ddot", "phi_l_ddot", "phi_r_ddot", "theta_dl_ddot",
    "theta_dr_ddot",
    "F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr",
    "F_fl", "F_fr",
    "F_hl", "F_hr", "T_dl", "T_dr", "M_rl", "M_rr",
    "a_dcl", "a_hcl", "a_dcr", "a_hcr", "a_theta_l", "a_r_l", "a_theta_r", "a_r_r",
    "eps_force_c", "eps_force_l", "eps_force_r",
    "odometry", "beta_l", "beta_r",
    "roof_depth_l", "roof_depth_r", "floor_depth_l", "floor_depth_r",
    "roof_mat_l", "roof_mat_r", "floor_mat_l", "floor_mat_r",
    "wear_l", "wear_r", "s_f", "v_ref", "load_factor",
    "mu_l", "mu_r", "lock_rate_l", "lock_rate_r", "temperature",
)
N_REC = len(REC_NAMES)
R_XD = 14
R_YF = 21
R_FF = 29
R_U = 31
R_HA = 37
R_EPS = 45
R_ODO = 48
R_BETA = 49
R_ROOF = 51
R_FLOOR = 53
R_ROOFMAT = 55
R_FLOORMAT = 57
R_WEAR = 59
R_SF = 61
R_VREF = 62
R_LC = 63
R_MU = 64
R_LOCKRATE = 66
R_TEMP = 68


@kernel
def spd_solve(A: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """Solve ``A out = b`` for a small symmetric positive definite ``A`` (Cholesky).

    Used for :math:`\\dot x_p = M^{-1} f_p`, Eq. (4); ``M`` is SPD (Eq. 6). ``A`` is
    overwritten by its factor.
    """
    n = b.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        d = np.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= A[i, k] * out[k]
        out[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= A[k, i] * out[k]
        out[i] = s / A[i, i]


@kernel
def grid_index(x: float, cv: np.ndarray, n: int) -> int:
    """Face grid cell holding ``x`` (clamped to the grid)."""
    i = int(np.floor((x - cv[C_GX0]) / cv[C_GDX]))
    if i < 0:
        return 0
    if i > n - 1:
        return n - 1
    return i


@kernel
def grid_interp(row: np.ndarray, x: float, cv: np.ndarray) -> tuple[float, float]:
    """Linear interpolation of a face profile and its slope d/dx at ``x``."""
    n = row.shape[0]
    u = (x - cv[C_GX0]) / cv[C_GDX]
    i = int(np.floor(u))
    if i < 0:
        return row[0], 0.0
    if i >= n - 1:
        return row[n - 1], 0.0
    w = u - i
    slope = (row[i + 1] - row[i]) / cv[C_GDX]
    return row[i] + w * (row[i + 1] - row[i]), slope


@kernel
def drum_centres(z: np.ndarray, pv: np.ndarray) -> tuple[float, float, float, float]:
    """Global drum-axis positions ``(X_l, Y_l, X_r, Y_r)``, Eq. (10)-(11) and errata geometry.

    Left axis at chassis-local ``(-P - x_d(beta_l), Q + y_d(beta_l))``, right at
    ``(P + x_d(beta_r), Q + y_d(beta_r))``, rotated by ``theta_z`` about the CM.
    """
    x, y, th = z[Z_Q], z[Z_Q + 1], z[Z_Q + 2]
    b_l = z[Z_Q + 3] + th
    b_r = z[Z_Q + 4] - th
    c, s = np.cos(th), np.sin(th)
    P, Q, L_r, L_t = pv[iP], pv[iQ], pv[iL_r], pv[iL_theta]
    al = -P - (L_r * np.cos(b_l) + L_t * np.sin(b_l))
    bl = Q + (L_r * np.sin(b_l) - L_t * np.cos(b_l))
    ar = P + (L_r * np.cos(b_r) + L_t * np.sin(b_r))
    br = Q + (L_r * np.sin(b_r) - L_t * np.cos(b_r))
    return (x + al * c - bl * s, y + al * s + bl * c, x + ar * c - br * s, y + ar * s + br * c)


@kernel
def arm_command(z: np.ndarray, pv: np.ndarray, cv: np.ndarray, face: np.ndarray,
                direction: float) -> tuple[float, float]:
    r"""Horizon control: the arm angles that put the drums on their planned horizons.

    The leading drum's top goes to the planned roof, the trailing drum's bottom to the
    planned floor (physics.md "arm angles while cutting"). Inverts the drum-centre height
    :math:`y_c = y \pm (P + x_d)\sin\theta_z + (Q + y_d(\beta))\cos\theta_z` with
    :math:`y_d(\beta) = L \sin(\beta - \alpha)`, :math:`L = \sqrt{L_r^2 + L_\theta^2}`,
    :math:`\alpha = \operatorname{atan2}(L_\theta, L_r)` (Eq. 11).
    """
    y, th = z[Z_Q + 1], z[Z_Q + 2]
    c, s = np.cos(th), np.sin(th)
    P, Q, L_r, L_t = pv[iP], pv[iQ], pv[iL_r], pv[iL_theta]
    R = cv[C_R]
    L = np.sqrt(L_r * L_r + L_t * L_t)
    alpha = np.arctan2(L_t, L_r)
    X_l, _, X_r, _ = drum_centres(z, pv)
    out = np.zeros(2)
    for d in range(2):
        side = -1.0 if d == 0 else 1.0
        X_c = X_l if d == 0 else X_r
        leading = (direction > 0.0 and d == 1) or (direction < 0.0 and d == 0)
        if leading:
            target, _ = grid_interp(face[F_ROOF_PLAN], X_c, cv)
            target -= R
        else:
            target, _ = grid_interp(face[F_FLOOR_PLAN], X_c, cv)
            target += R
        beta = z[Z_Q + 3] + th if d == 0 else z[Z_Q + 4] - th
        x_d = L_r * np.cos(beta) + L_t * np.sin(beta)
        y_d = (target - y - side * (P + x_d) * s) / c - Q
        ratio = min(max(y_d / L, -1.0), 1.0)
        out[d] = alpha + np.arcsin(ratio)
    return out[0], out[1]


@kernel
def cut_drum(d: int, X_c: float, Y_c: float, theta_d: float, t: float, leading: bool,
             cv: np.ndarray, face: np.ndarray, ps: np.ndarray, lac_cos: np.ndarray,
             lac_sin: np.ndarray, lac_line: np.ndarray, line_w: np.ndarray,
             line_a0: np.ndarray, lost_time: np.ndarray, pk: np.ndarray,
             s_last: np.ndarray, rnd: np.ndarray, rnd_idx: np.ndarray,
             wear: np.ndarray, out: np.ndarray) -> None:
    r"""Per-pick milling model of one drum (physics.md "Cutting mechanics", domain-facts 2.3).

    For pick ``i`` on line ``j`` at global angle :math:`\theta_i = \theta_d + \varphi_i`,
    with :math:`c_i = \cos(\theta_i - \theta_{dir})` its cosine from the travel direction:

    - when it enters the front half (:math:`c_i` turns positive) its feed is the drum's
      advance since the previous *present* pick of line ``j`` entered,
      :math:`f = s_c - s_{last,j}` (so a lost pick doubles its partner's chip, and the
      chip follows the current haulage and drum speeds: :math:`f \approx v/(n\,2)`), and
      it draws a lognormal chip-breakage multiplier :math:`m`;
    - chip :math:`h = \min(f c_i, (s_c + R c_i - s_{front})/c_i)` (the second term is the
      radial depth into a flat initial coal front: the entry transient from standstill),
      zero outside the uncut material: web engagement ``g_j`` of the line by its axial
      position against the sump taper, and for the trailing drum the part of the chip
      still below the bench the leading drum left, faded by breakout to that free
      surface (:func:`bench_chip`);
    - :math:`F_c = K_c\,\eta(x)\,s_j g_j h\, m\,[\eta_p(y)\,\phi_{coal} + \sum
      \mathrm{ratio}\,\phi_{rock}] + F_{edge} g_j \min(h/h_e, 1)` with :math:`\phi` the
      shares of the chip's depth in coal and in roof or floor rock (:math:`\eta_p` the
      ply multiplier, coal only; :math:`\eta, \eta_p` interpolated at the tip), and
      :math:`F_n` the sum of each part times its material's :math:`r_n`, plus wear;
      the edge force builds up over the first :math:`h_e` of chip;
    - the pick force on the drum, global axes, is
      :math:`F_c \sigma (\sin\theta_i, -\cos\theta_i) - F_n (\cos\theta_i, \sin\theta_i)`
      (:math:`\sigma` the rotation sense), and :math:`T_c \mathrel{+}= R F_c \sigma`.

    ``out`` receives ``[Fx_global, Fy_global, T_c, power, roof_depth, floor_depth,
    roof_mat, floor_mat]``.
    """
    R = cv[C_R]
    direction = ps[P_DIR]
    sigma = 1.0 if d == 0 else -1.0
    s_c = direction * X_c
    s_front = ps[P_FRONT_L] if d == 0 else ps[P_FRONT_R]
    n_grid = face.shape[1]
    # Web engagement at this face position (sump taper along the snake).
    web = cv[C_WEB]
    if ps[P_SNAKE_LEN] > 0.0:
        w_eng = web * min(max((s_c - ps[P_SNAKE_S0]) / ps[P_SNAKE_LEN], 0.0), 1.0)
    else:
        w_eng = web
    ct, st = np.cos(theta_d), np.sin(theta_d)
    n_rand = rnd.shape[1]
    r_n_wear = wear[d] * (cv[C_RN_WORN] - cv[C_RN_COAL])
    Fx = 0.0
    Fy = 0.0
    Tc = 0.0
    roof_depth = 0.0
    floor_depth = 0.0
    roof_mat = 0.0
    floor_mat = 0.0
    for i in range(lac_cos.shape[0]):
        j = lac_line[i]
        ci_g = ct * lac_cos[i] - st * lac_sin[i]      # cos(theta_i)
        si_g = st * lac_cos[i] + ct * lac_sin[i]      # sin(theta_i)
        c_i = direction * ci_g
        if c_i > 0.0 and pk[K_PREV, d, i] <= 0.0:
            # The pick enters the front half: a new engagement. Its chip-breakage draw
            # is taken even when the pick is lost, so runs with and without a fault
            # share their random numbers engagement by engagement.
            k = rnd_idx[d] % n_rand
            rnd_idx[d] += 1
            sig = cv[C_CHIP_SIG]
            pk[K_MULT, d, i] = np.exp(sig * rnd[d, k] - 0.5 * sig * sig)
            if t >= lost_time[d, i]:
                pk[K_ACTIVE, d, i] = 0.0
            else:
                f = s_c - s_last[d, j]
                if f > 0.0:
                    s_last[d, j] = s_c
                    pk[K_FEED, d, i] = f
                else:
                    pk[K_FEED, d, i] = 0.0
                pk[K_ACTIVE, d, i] = 1.0
        elif c_i <= 0.0:
            pk[K_ACTIVE, d, i] = 0.0
        pk[K_PREV, d, i] = c_i
        if pk[K_ACTIVE, d, i] == 0.0:
            continue
        g = min(max((w_eng - line_a0[j]) / line_w[j], 0.0), 1.0)
        if g <= 0.0:
            continue
        h = pk[K_FEED, d, i] * c_i
        h_front = (s_c + R * c_i - s_front) / c_i
        h = min(h, h_front)
        if h <= 0.0:
            continue
        x_t = X_c + R * ci_g
        y_t = Y_c + R * si_g
        if not leading:
            bench, _ = grid_interp(face[F_BENCH], x_t, cv)
            h = bench_chip(bench - y_t, h, si_g, c_i, cv[C_BREAKOUT])
            if h <= 0.0:
                continue
        ig = grid_index(x_t, cv, n_grid)
        roof, _ = grid_interp(face[F_ROOF], x_t, cv)
        floor, _ = grid_interp(face[F_FLOOR], x_t, cv)
        # Rock share of the chip. The chip is the layer from the tip inwards by ``h``, so
        # it spans the heights between ``y_t`` and ``y_t - h sin(theta_i)``; where it
        # straddles a horizon, its rock part is cut at the rock's K_c and r_n and the
        # rest as coal. The cut cross-section thus passes from coal to rock as the
        # pick crosses a horizon (the volume in a band of thickness delta stays delta/D
        # of the cut, domain-facts 2.4) instead of the whole chip switching with its tip.
        y_in = y_t - h * si_g
        y_hi = max(y_t, y_in)
        y_lo = min(y_t, y_in)
        span = y_hi - y_lo
        rock_roof = 0.0
        rock_floor = 0.0
        ratio_roof = 1.0
        ratio_floor = 1.0
        if y_hi > roof:
            code = face[F_ROOF_MAT, ig]
            ratio_roof = cv[C_RATIO2] if code > 1.5 else cv[C_RATIO1]
            rock_roof = min((y_hi - roof) / span, 1.0) if span > 0.0 else 1.0
            if y_t - roof > roof_depth:
                roof_depth = y_t - roof
                roof_mat = code
        if y_lo < floor:
            code = face[F_FLOOR_MAT, ig]
            ratio_floor = cv[C_RATIO2] if code > 1.5 else cv[C_RATIO1]
            rock_floor = min((floor - y_lo) / span, 1.0) if span > 0.0 else 1.0
            if floor - y_t > floor_depth:
                floor_depth = floor - y_t
                floor_mat = code
        coal = max(1.0 - rock_roof - rock_floor, 0.0)
        # Hardness fields interpolated at the tip (continuous; they are already averaged
        # over a pick's breakage zone, sim.geology), not looked up cell by cell. The ply
        # multiplier is the coal's own.
        hard, _ = grid_interp(face[F_HARD], x_t, cv)
        chip = cv[C_KC] * hard * line_w[j] * h * pk[K_MULT, d, i] * g
        F_coal = 0.0
        if coal > 0.0:
            floor_plan, _ = grid_interp(face[F_FLOOR_PLAN], x_t, cv)
            ply, _ = grid_interp(face[F_PLY], cv[C_GX0] + y_t - floor_plan, cv)
            F_coal = chip * ply * coal
        F_rock = chip * (ratio_roof * rock_roof + ratio_floor * rock_floor)
        # Edge (rubbing) force: carried by the part of the conical tip in contact with the
        # coal, which grows with the chip until the tip is buried (``C_EDGE_H``), so it
        # builds up from zero as the chip does (and fades with it at the bench) instead of
        # switching on and off with the engagement. Its radial ratio is the tip's.
        e_h = cv[C_EDGE_H]
        F_e = cv[C_FEDGE] * g * (min(h / e_h, 1.0) if e_h > 0.0 else 1.0)
        in_rock = y_t > roof or y_t < floor
        r_n_tip = cv[C_RN_ROCK] if in_rock else cv[C_RN_COAL]
        F_c = F_coal + F_rock + F_e
        F_n = (cv[C_RN_COAL] * F_coal + cv[C_RN_ROCK] * F_rock + r_n_tip * F_e
               + r_n_wear * F_c)
        Fx += F_c * sigma * si_g - F_n * ci_g
        Fy += -F_c * sigma * ci_g - F_n * si_g
        Tc += R * F_c * sigma
    out[0] = Fx
    out[1] = Fy
    out[2] = Tc
    out[3] = abs(Tc) * cv[C_SYNC]   # cutting power bound used for wear [W]
    out[4] = roof_depth
    out[5] = floor_depth
    out[6] = roof_mat
    out[7] = floor_mat


@kernel
def derivative(z: np.ndarray, pv: np.ndarray, cv: np.ndarray, face: np.ndarray,
               cut: np.ndarray, v_cmd: float, on_l: float, on_r: float, bias: float,
               bcmd_l: float, bcmd_r: float, drift: float, dz: np.ndarray, yf: np.ndarray,
               u: np.ndarray, mus: np.ndarray) -> float:
    r"""Time derivative of the full simulator state; fills ``dz``, ``yf``, ``u``, ``mus``.

    - Rigid body: :math:`\dot q = x_p`, :math:`M \dot x_p = f_p(x_p, y_f, u, \theta_p)`,
      Eq. (4)-(7), exact variant (:func:`model.plant.rhs`).
    - Skids (physics.md "supports"): spring-damper on the conveyor pans under each skid,
      unilateral, :math:`F_n = \max(k\delta + c\dot\delta, 0)` for :math:`\delta > 0`;
      Coulomb friction :math:`F_f = \mu F_n s_f`,
      :math:`s_f = \tanh(\dot d / v_s)` (Sec. 2 of the paper). With ``C_MU_FIELD`` each
      skid's :math:`\mu` (``mus``) is the face's friction at the skid,
      :math:`\mu_{min} + (\mu_{max} - \mu_{min})\Phi(Z)`, ``Z`` the latent field
      ``F_MU`` there plus ``drift`` (:func:`sim.machine.friction_field`, physics.md "The
      machine as it is"); Eq. (7) holds the skids' friction as a sum, so the plant sees
      the normal-force weighted mean of the two.
    - Ranging cylinders: stiff rotational springs about the lock angle that horizon
      control moves at most at ``ram_rate``: :math:`M_r = K_h(\beta_{lock} - \beta) -
      C_h \dot\beta`.
    - Cutter drives: induction motors, Kloss curve
      :math:`T = 2 T_b s s_b / (s^2 + s_b^2)`, first-order torque lag; a brake when off.
    - Haulage: PI speed control on the sprocket speed with a ramped reference, force
      limit and lag, split between the drives with the load-share bias
      (``F_hr - F_hl = 2 bias``); load control scales the reference down when the
      filtered cutter load exceeds ``load_control_start``.
    - Machine temperature (physics.md "machine temperature over a shift"): first order,
      :math:`\dot T = (T_\infty - T)/\tau` with :math:`T_\infty` = ``C_T_CUT`` while a
      cutter drive runs and ``C_T_AMB`` otherwise.

    Returns the friction direction factor ``s_f``.
    """
    x, y, th = z[Z_Q], z[Z_Q + 1], z[Z_Q + 2]
    xd, yd, thd = z[Z_XP], z[Z_XP + 1], z[Z_XP + 2]
    c, s = np.cos(th), np.sin(th)
    theta_p = np.empty(3)
    theta_p[0] = th
    theta_p[1] = z[Z_Q + 3] + th
    theta_p[2] = z[Z_Q + 4] - th
    x_p = z[Z_XP:Z_XP + 7]
    # --- skids on the pans ---
    S_s, R_s = pv[iS_s], pv[iR_s]
    F_n = np.zeros(2)
    field = cv[C_MU_FIELD] > 0.5
    for k in range(2):
        side = -1.0 if k == 0 else 1.0
        ra, rb = side * S_s, -R_s
        xs = x + ra * c - rb * s
        if field:
            z_mu, _ = grid_interp(face[F_MU], xs, cv)
            mus[k] = cv[C_MU_MIN] + cv[C_MU_SPAN] * 0.5 * (1.0 + math.erf(
                (z_mu + drift) * _SQRT_HALF))
        else:
            mus[k] = pv[imu]
        ys = y + ra * s + rb * c
        xs_d = xd - thd * (ra * s + rb * c)
        ys_d = yd + thd * (ra * c - rb * s)
        pan, slope = grid_interp(face[F_PAN], xs, cv)
        delta = pan - ys
        if delta > 0.0:
            F = cv[C_KS] * delta + cv[C_CS] * (slope * xs_d - ys_d)
            F_n[k] = F if F > 0.0 else 0.0
    d_dot = xd * c + yd * s
    s_f = np.tanh(d_dot / cv[C_VS])
    # --- cylinders ---
    b_l, b_r = theta_p[1], theta_p[2]
    bd_l = z[Z_XP + 3] + thd
    bd_r = z[Z_XP + 4] - thd
    M_rl = cv[C_KH] * (z[Z_LOCKL] - b_l) - cv[C_CH] * bd_l
    M_rr = cv[C_KH] * (z[Z_LOCKR] - b_r) - cv[C_CH] * bd_r
    ram = cv[C_RAM]
    dz[Z_LOCKL] = min(max(cv[C_HGAIN] * (bcmd_l - b_l), -ram), ram)
    dz[Z_LOCKR] = min(max(cv[C_HGAIN] * (bcmd_r - b_r), -ram), ram)
    # --- cutter drives (Kloss) ---
    for k in range(2):
        sign = 1.0 if k == 0 else -1.0
        on = on_l if k == 0 else on_r
        w = z[Z_XP + 5 + k]
        if on > 0.5:
            slip = 1.0 - sign * w / cv[C_SYNC]
            sb = cv[C_SB]
            target = sign * 2.0 * cv[C_TB] * slip * sb / (slip * slip + sb * sb)
        else:
            target = -cv[C_BRAKE_T] * min(max(w / cv[C_BRAKE_W], -1.0), 1.0)
        dz[Z_TDL + k] = (target - z[Z_TDL + k]) / cv[C_TLAG]
    # --- haulage speed control with load control and load-share bias ---
    load = max(abs(z[Z_TDL]), abs(z[Z_TDR])) / cv[C_TRATED]
    red = min(cv[C_LC_GAIN] * max(load - cv[C_LC_START], 0.0), cv[C_LC_BAND])
    dz[Z_LC] = ((1.0 - red) - z[Z_LC]) / cv[C_LC_LAG]
    acc = cv[C_ACC]
    dz[Z_VREF] = acc * np.tanh((v_cmd - z[Z_VREF]) / (acc * cv[C_FLAG]))
    v_sprocket = d_dot + pv[iR_h] * thd
    e = z[Z_VREF] * z[Z_LC] - v_sprocket
    F_tot = cv[C_KP] * e + z[Z_INT]
    F_lim = 2.0 * cv[C_FMAX]
    windup = (F_tot > F_lim and e > 0.0) or (F_tot < -F_lim and e < 0.0)
    dz[Z_INT] = 0.0 if windup else cv[C_KI] * e
    F_tot = min(max(F_tot, -F_lim), F_lim)
    F_cmd_l = min(max(0.5 * F_tot - bias, -cv[C_FMAX]), cv[C_FMAX])
    F_cmd_r = min(max(0.5 * F_tot + bias, -cv[C_FMAX]), cv[C_FMAX])
    dz[Z_FHL] = (F_cmd_l - z[Z_FHL]) / cv[C_FLAG]
    dz[Z_FHR] = (F_cmd_r - z[Z_FHR]) / cv[C_FLAG]
    dz[Z_ODO] = v_sprocket
    t_inf = cv[C_T_CUT] if (on_l > 0.5 or on_r > 0.5) else cv[C_T_AMB]
    dz[Z_TEMP] = (t_inf - z[Z_TEMP]) / cv[C_T_TAU]
    # --- rigid body, Eq. (4) ---
    yf[0] = F_n[0]
    yf[1] = F_n[1]
    for k in range(6):
        yf[2 + k] = cut[k]
    u[0] = z[Z_FHL]
    u[1] = z[Z_FHR]
    u[2] = z[Z_TDL]
    u[3] = z[Z_TDR]
    u[4] = M_rl
    u[5] = M_rr
    M = mass_matrix(theta_p, pv)
    pv_f = pv
    if field:
        pv_f = pv.copy()
        F_sum = F_n[0] + F_n[1]
        pv_f[imu] = ((mus[0] * F_n[0] + mus[1] * F_n[1]) / F_sum if F_sum > 0.0
                     else 0.5 * (mus[0] + mus[1]))
    f = rhs(x_p, yf, u, theta_p, pv_f, s_f, True)
    acc_out = np.empty(7)
    spd_solve(M, f, acc_out)
    for k in range(7):
        dz[Z_Q + k] = z[Z_XP + k]
        dz[Z_XP + k] = acc_out[k]
    return float(s_f)


@kernel
def integrate_block(z: np.ndarray, n0: int, n_steps: int, pv: np.ndarray, cv: np.ndarray,
                    face: np.ndarray, ps: np.ndarray, lac_cos: np.ndarray,
                    lac_sin: np.ndarray, lac_line: np.ndarray, line_w: np.ndarray,
                    line_a0: np.ndarray, lost_time: np.ndarray, pk: np.ndarray,
                    s_last: np.ndarray, rnd: np.ndarray, rnd_idx: np.ndarray,
                    wear: np.ndarray, cmd: np.ndarray, rec: np.ndarray) -> None:
    r"""Integrate ``n_steps`` fixed RK4 steps from global step ``n0``; record every step.

    Row ``k`` of ``rec`` (:data:`REC_NAMES`) holds the continuous signals at
    :math:`t = (n_0 + k)\,dt`, the start of step ``k``: coordinates, state, the true
    accelerations :math:`\dot x_p = M^{-1} f_p` (stage 1 of RK4), ``y_f``, friction,
    ``u``, the accelerometer specific forces :math:`h_a = C \dot x_p + q`
    (:func:`model.measurement.accel_map`), the strain-equivalent forces of Eq. (24)
    (:func:`model.measurement.h_eps_jacobians`) and the fault diagnostics. ``z``, the
    pick state, the bench and the wear are advanced in place.
    """
    dt = cv[C_DT]
    nz = z.shape[0]
    k1 = np.empty(nz)
    k2 = np.empty(nz)
    k3 = np.empty(nz)
    k4 = np.empty(nz)
    zt = np.empty(nz)
    yf = np.empty(8)
    u = np.empty(6)
    cut = np.empty(6)
    cut_out = np.empty(8)
    mus = np.empty(2)
    n_grid = face.shape[1]
    n_cmd = cmd.shape[0]
    direction = ps[P_DIR]
    lead = 1 if direction > 0.0 else 0
    ptr = 0
    for k in range(n_steps):
        t = (n0 + k) * dt
        while ptr + 1 < n_cmd and cmd[ptr + 1, M_T] <= t:
            ptr += 1
        v_cmd = cmd[ptr, M_V]
        on_l = cmd[ptr, M_ONL]
        on_r = cmd[ptr, M_ONR]
        bias = cmd[ptr, M_BIAS]
        # --- cutting loads from the per-pick model (held over the step) ---
        X_l, Y_l, X_r, Y_r = drum_centres(z, pv)
        th = z[Z_Q + 2]
        c, s = np.cos(th), np.sin(th)
        for d in range(2):
            X_c = X_l if d == 0 else X_r
            Y_c = Y_l if d == 0 else Y_r
            cut_drum(d, X_c, Y_c, z[Z_Q + 5 + d], t, d == lead, cv, face, ps, lac_cos,
                     lac_sin, lac_line, line_w, line_a0, lost_time, pk, s_last, rnd,
                     rnd_idx, wear, cut_out)
            Fx_g, Fy_g = cut_out[0], cut_out[1]
            # chassis-local; the drum receives (-F_x, +F_y)
            cut[d] = -(Fx_g * c + Fy_g * s)
            cut[2 + d] = -Fx_g * s + Fy_g * c
            cut[4 + d] = cut_out[2]
            wear[d] = min(wear[d] + cut_out[3] * dt / cv[C_WEAR_E], 1.0)
            rec[k, R_ROOF + d] = cut_out[4]
            rec[k, R_FLOOR + d] = cut_out[5]
            rec[k, R_ROOFMAT + d] = cut_out[6]
            rec[k, R_FLOORMAT + d] = cut_out[7]
            rec[k, R_WEAR + d] = wear[d]
        # --- the leading drum leaves a bench below its bottom ---
        X_lead = X_r if lead == 1 else X_l
        Y_lead = Y_r if lead == 1 else Y_l
        i_now = grid_index(X_lead, cv, n_grid)
        i_last = int(ps[P_BENCH_IDX])
        if i_last < 0:
            i_last = i_now
        step_dir = 1 if direction > 0.0 else -1
        i = i_last
        while (i - i_now) * step_dir < 0:
            i += step_dir
            face[F_BENCH, i] = Y_lead - cv[C_R]
        ps[P_BENCH_IDX] = float(i_now if (i_now - i_last) * step_dir > 0 else i_last)
        bcmd_l, bcmd_r = arm_command(z, pv, cv, face, direction)
        # --- RK4 ---
        drift = cv[C_MU_D0] + cv[C_MU_D1] * k
        s_f = derivative(z, pv, cv, face, cut, v_cmd, on_l, on_r, bias, bcmd_l, bcmd_r,
                         drift, k1, yf, u, mus)
        # record the continuous signals at t (stage 1)
        for m in range(7):
            rec[k, m] = z[Z_Q + m]
            rec[k, 7 + m] = z[Z_XP + m]
            rec[k, R_XD + m] = k1[Z_XP + m]
        for m in range(8):
            rec[k, R_YF + m] = yf[m]
        rec[k, R_FF] = mus[0] * s_f * yf[0]
        rec[k, R_FF + 1] = mus[1] * s_f * yf[1]
        rec[k, R_MU] = mus[0]
        rec[k, R_MU + 1] = mus[1]
        rec[k, R_LOCKRATE] = k1[Z_LOCKL]
        rec[k, R_LOCKRATE + 1] = k1[Z_LOCKR]
        rec[k, R_TEMP] = z[Z_TEMP]
        for m in range(6):
            rec[k, R_U + m] = u[m]
        theta_p = np.empty(3)
        theta_p[0] = th
        theta_p[1] = z[Z_Q + 3] + th
        theta_p[2] = z[Z_Q + 4] - th
        C, q, _ = accel_map(z[Z_XP:Z_XP + 7], theta_p, pv)
        ha = C @ k1[Z_XP:Z_XP + 7] + q
        for m in range(8):
            rec[k, R_HA + m] = ha[m]
        D_y, D_u = h_eps_jacobians(theta_p, pv, s_f)
        D_y[0, 0] = mus[0] * s_f     # Eq. (24) with each skid's own friction
        D_y[0, 1] = -mus[1] * s_f
        eps = D_y @ yf + D_u @ u
        for m in range(3):
            rec[k, R_EPS + m] = eps[m]
        rec[k, R_ODO] = z[Z_ODO]
        rec[k, R_BETA] = theta_p[1]
        rec[k, R_BETA + 1] = theta_p[2]
        rec[k, R_SF] = s_f
        rec[k, R_VREF] = z[Z_VREF]
        rec[k, R_LC] = z[Z_LC]
        for m in range(nz):
            zt[m] = z[m] + 0.5 * dt * k1[m]
        derivative(zt, pv, cv, face, cut, v_cmd, on_l, on_r, bias, bcmd_l, bcmd_r, drift,
                   k2, yf, u, mus)
        for m in range(nz):
            zt[m] = z[m] + 0.5 * dt * k2[m]
        derivative(zt, pv, cv, face, cut, v_cmd, on_l, on_r, bias, bcmd_l, bcmd_r, drift,
                   k3, yf, u, mus)
        for m in range(nz):
            zt[m] = z[m] + dt * k3[m]
        derivative(zt, pv, cv, face, cut, v_cmd, on_l, on_r, bias, bcmd_l, bcmd_r, drift,
                   k4, yf, u, mus)
        for m in range(nz):
            z[m] += dt / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m])
