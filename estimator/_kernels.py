r"""Compiled per-step kernels of the augmented-state EKF and its smoother.

Notation follows the paper (Sec. 4) and filterpy: ``x`` state, ``P`` covariance,
``F``/``Phi`` transition, ``Q`` process noise, ``H`` measurement Jacobian, ``S``
innovation covariance, ``K`` gain.

State layout: ``x = [x_p (7), x_f (n_f)]`` with the shaping-filter states of
:mod:`model.shaping` (steps and Fourier coefficients, phase-locked to the measured drum
angle). The covariance is kept in three blocks ``Ppp (7, 7)``, ``Ppf (7, n_f)``,
``Pff (n_f, n_f)`` of the *scaled* state ``x / d`` (velocities in mm/s, forces in kN):
the physical variances span sixteen orders of magnitude, the scaled ones about two.

Structure exploited (the per-step cost is the covariance algebra):

- the shaping filters are random walks, so :math:`\Phi_{ff} = I` and the prediction only
  touches the 7 plant rows: :math:`O(7 n^2)` instead of :math:`O(n^3)`;
- the force part of the plant transition, :math:`\Phi_{pf} = \int_0^{dt} e^{A(dt-s)} B
  H_f(s)\,ds`, integrates the rotating harmonics exactly (to first order in
  :math:`A\,dt`, which is ~1e-5 here);
- samples of one channel inside a step are fused as one averaged row with the averaged
  (exact, for the sinusoidal states) measurement row, each sample at its own timestamp:
  a velocity sampled at offset ``tau`` from the step time is
  :math:`x_p + \tau \dot x_p^{(0)} + B\,J(\tau)\,x_f`, with :math:`J(\tau) = \int_0^\tau
  H_f`.
- measurement rows are whitened, so :math:`S = H P H^T + I`, factored by Cholesky; the
  covariance update is :math:`P \leftarrow P - W W^T` with :math:`W = P H^T L^{-T}`,
  symmetric by construction and :math:`O(n^2 m)`. (Joseph's form, which filterpy uses
  and our reference engine keeps, costs :math:`O(n^3)` here; both agree to rounding.)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from model import measurement as _meas
from model import plant as _plant

__all__ = ["MAX_ROWS", "N_P", "compact_rows", "forces_from_state", "measurement_rows",
           "model_jacobians", "run_backward", "run_filter", "transition"]

N_P = 7
N_ROW_KINDS = 18
MAX_ROWS = 24

_jit = njit(cache=True, nogil=True)


@_jit
def basis(theta: float, order: int, kind: int) -> float:
    """Value of a shaping-filter state's output basis at drum angle ``theta``."""
    if kind == 0:
        return 1.0
    if kind == 1:
        return np.cos(order * theta)
    return np.sin(order * theta)


@_jit
def basis_integral(theta0: float, omega: float, tau: float, order: int, kind: int) -> float:
    r""":math:`\int_0^\tau \mathrm{basis}(\theta_0 + \omega s)\,ds`."""
    if kind == 0:
        return tau
    w = order * omega
    if abs(w * tau) < 1e-7:
        return tau * basis(theta0 + 0.5 * omega * tau, order, kind)
    a0 = order * theta0
    a1 = order * (theta0 + omega * tau)
    if kind == 1:
        return (np.sin(a1) - np.sin(a0)) / w
    return -(np.cos(a1) - np.cos(a0)) / w


@_jit
def compact_rows(theta: np.ndarray, omega: np.ndarray, tau: float, force_of: np.ndarray,
                 order_of: np.ndarray, kind_of: np.ndarray, drum_of: np.ndarray,
                 hf: np.ndarray, jf: np.ndarray) -> None:
    """Fill ``hf`` (basis at ``t + tau``) and ``jf`` (its integral from ``t`` to ``t + tau``).

    ``theta``, ``omega``: drum angles and speeds at the step time (left, right). One
    sample of :func:`averaged_rows`.
    """
    taus = np.empty(1)
    taus[0] = tau
    averaged_rows(theta, omega, taus, 1, force_of, order_of, kind_of, drum_of, hf, jf)


@_jit
def averaged_rows(theta: np.ndarray, omega: np.ndarray, taus: np.ndarray, n_s: int,
                  force_of: np.ndarray, order_of: np.ndarray, kind_of: np.ndarray,
                  drum_of: np.ndarray, hbar: np.ndarray, jbar: np.ndarray) -> float:
    """:func:`compact_rows` averaged over the samples at offsets ``taus[:n_s]``.

    Fills ``hbar`` (the basis, averaged) and ``jbar`` (its integral from the step time,
    averaged); returns the mean offset. The harmonics are averaged per drum and order
    first (two trigonometric calls per drum and sample, the rest by the angle-addition
    recurrence), then spread over the states once: one pass over the states instead of
    one per sample.
    """
    kmax = 0
    for s in range(order_of.shape[0]):
        kmax = max(kmax, order_of[s])
    c0 = np.empty((2, kmax + 1))
    s0 = np.empty((2, kmax + 1))
    ch = np.zeros((2, kmax + 1))      # mean cos(k theta(tau_i)), mean sin
    sh = np.zeros((2, kmax + 1))
    cj = np.zeros((2, kmax + 1))      # mean of the integrals, small-angle cases summed
    sj = np.zeros((2, kmax + 1))      # apart from the closed forms below
    tbar = 0.0
    for i in range(n_s):
        tbar += taus[i]
    tbar /= n_s
    for d in range(2):
        ca0, sa0 = np.cos(theta[d]), np.sin(theta[d])
        c0[d, 0], s0[d, 0] = 1.0, 0.0
        for k in range(1, kmax + 1):
            c0[d, k] = c0[d, k - 1] * ca0 - s0[d, k - 1] * sa0
            s0[d, k] = s0[d, k - 1] * ca0 + c0[d, k - 1] * sa0
        for i in range(n_s):
            tau = taus[i]
            a1 = theta[d] + omega[d] * tau
            ca1, sa1 = np.cos(a1), np.sin(a1)
            c1, s1 = 1.0, 0.0
            for k in range(1, kmax + 1):
                c1, s1 = c1 * ca1 - s1 * sa1, s1 * ca1 + c1 * sa1
                ch[d, k] += c1
                sh[d, k] += s1
                w = k * omega[d]
                if abs(w * tau) < 1e-6:
                    cj[d, k] += 0.5 * tau * (c0[d, k] + c1)
                    sj[d, k] += 0.5 * tau * (s0[d, k] + s1)
                else:
                    cj[d, k] += (s1 - s0[d, k]) / w
                    sj[d, k] += -(c1 - c0[d, k]) / w
        for k in range(1, kmax + 1):
            ch[d, k] /= n_s
            sh[d, k] /= n_s
            cj[d, k] /= n_s
            sj[d, k] /= n_s
    for s in range(force_of.shape[0]):
        d = drum_of[force_of[s]]
        k = order_of[s]
        kind = kind_of[s]
        if kind == 0:
            hbar[s] = 1.0
            jbar[s] = tbar
        elif kind == 1:
            hbar[s] = ch[d, k]
            jbar[s] = cj[d, k]
        else:
            hbar[s] = sh[d, k]
            jbar[s] = sj[d, k]
    return tbar


@_jit
def forces_from_state(x_f: np.ndarray, hf: np.ndarray, force_of: np.ndarray) -> np.ndarray:
    y = np.zeros(8)
    for s in range(x_f.shape[0]):
        y[force_of[s]] += hf[s] * x_f[s]
    return y


@_jit
def small_mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` for the small (7 x k) model matrices without a BLAS call."""
    n, k = A.shape
    m = B.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for t in range(k):
            a = A[i, t]
            if a != 0.0:
                for j in range(m):
                    out[i, j] += a * B[t, j]
    return out


@_jit
def vecmat(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``v @ M`` for a short vector and a small matrix, without a BLAS call."""
    out = np.zeros(M.shape[1])
    for t in range(M.shape[0]):
        a = v[t]
        if a != 0.0:
            for j in range(M.shape[1]):
                out[j] += a * M[t, j]
    return out


@_jit
def dot(a: np.ndarray, b: np.ndarray) -> float:
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@_jit
def model_jacobians(x_p: np.ndarray, theta_p: np.ndarray, pv: np.ndarray, s_f: float,
                    u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, G, f0)`` of the paper's model with one 7x7 inversion: the Jacobians of
    :math:`M^{-1} f_p` and the force-free accelerations :math:`M^{-1} f_p(x_p, 0, u)`."""
    Minv = np.linalg.inv(_plant.mass_matrix(theta_p, pv))
    dfdx, dfdy, dfdu = _plant.rhs_jacobians(x_p, theta_p, pv, s_f, False)
    f = _plant.rhs(x_p, np.zeros(8), u, theta_p, pv, s_f, False)
    f0 = np.zeros(N_P)
    for i in range(N_P):
        for j in range(N_P):
            f0[i] += Minv[i, j] * f[j]
    return small_mm(Minv, dfdx), small_mm(Minv, dfdy), small_mm(Minv, dfdu), f0


@_jit
def transition(x_p: np.ndarray, x_f: np.ndarray, theta_p: np.ndarray, s_f: float,
               u_mid: np.ndarray, theta: np.ndarray, omega: np.ndarray, dt: float,
               pv: np.ndarray, force_of: np.ndarray, order_of: np.ndarray,
               kind_of: np.ndarray, drum_of: np.ndarray, q_f: np.ndarray,
               Qc_p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          np.ndarray, np.ndarray, np.ndarray]:
    r"""Discretised augmented model over one step (physical units).

    Returns ``(x_p_next, Phi_pp, Phi_pf, Q_pp, Q_pf, Bt, jf)``; :math:`\Phi_{ff} = I`
    and :math:`Q_{ff} = \mathrm{diag}(q_f)\,dt` are implicit. ``Bt`` (7, 8) and ``jf``
    (n_f) factor the force columns: :math:`\Phi_{pf}[i, s] = B_t[i, j(s)]\,J_s(dt)` with
    :math:`B_t = (I + A\,dt/2) B`, ``j(s)`` the force of state ``s``
    (:func:`predict` uses it).

    Van Loan's integrals for this structure, with :math:`B_f(s) = B H_f(s)`:
    :math:`Q_{ff} = q_f dt`, :math:`Q_{pf} \approx B_f(dt/2) q_f dt^2/2`,
    :math:`Q_{pp} \approx Q_{c,p} dt + B_f q_f B_f^T dt^3/3`.
    """
    n_f = x_f.shape[0]
    A, B, _, f0 = model_jacobians(x_p, theta_p, pv, s_f, u_mid)
    hf = np.empty(n_f)
    jf = np.empty(n_f)
    compact_rows(theta, omega, dt, force_of, order_of, kind_of, drum_of, hf, jf)
    hm = np.empty(n_f)
    jm = np.empty(n_f)
    compact_rows(theta, omega, 0.5 * dt, force_of, order_of, kind_of, drum_of, hm, jm)
    Bf = np.empty((N_P, n_f))   # B H_f at mid-step
    Jf = np.empty((N_P, n_f))   # B J(dt)
    for i in range(N_P):
        for s in range(n_f):
            b = B[i, force_of[s]]
            Bf[i, s] = b * hm[s]
            Jf[i, s] = b * jf[s]
    Adt = A * dt
    Phi_pp = np.eye(N_P) + Adt + 0.5 * small_mm(Adt, Adt)
    Phi_pf = Jf + 0.5 * small_mm(Adt, Jf)
    Bt = B + 0.5 * small_mm(Adt, B)
    x_next = x_p + dt * f0 + 0.5 * dt * (small_mm(Adt, f0.reshape(N_P, 1))[:, 0])
    for i in range(N_P):
        acc = 0.0
        for s in range(n_f):
            acc += Jf[i, s] * x_f[s]
        x_next[i] += acc
    Q_pf = Bf * (q_f * (0.5 * dt * dt))
    Q_pp = Qc_p * dt + small_mm(Bf * q_f, Bf.T.copy()) * (dt ** 3 / 3.0)
    return x_next, Phi_pp, Phi_pf, Q_pp, Q_pf, Bt, jf


@_jit
def predict(xs: np.ndarray, P: np.ndarray, d: np.ndarray, x_next: np.ndarray,
            Phi_pp: np.ndarray, Phi_pf: np.ndarray, Q_pp: np.ndarray, Q_pf: np.ndarray,
            q_f: np.ndarray, dt: float, Bt: np.ndarray, jf: np.ndarray,
            force_of: np.ndarray) -> np.ndarray:
    r"""Structured covariance prediction :math:`P \leftarrow \Phi P \Phi^T + Q` in scaled
    coordinates, in place on the full ``P`` (n, n).

    With :math:`\Phi = [[\Phi_{pp}, \Phi_{pf}], [0, I]]` only the 7 plant rows and
    columns change. The new plant rows are :math:`R = \Phi_{top} P` and, ``P`` being
    symmetric, the new plant columns below the plant block are :math:`R_{:, f}^T`; only
    the 7 x 7 block needs :math:`R\,\Phi_{top}^T`. :math:`\Phi_{pf} = B_t J` (each
    force's states share a column of ``Bt``: :func:`transition`), so
    :math:`\Phi_{pf} P_{f:} = B_t (J P_{f:})` with :math:`J P_{f:}` an (8, n) sum over
    each force's states: about :math:`(n_f + 7 \cdot 15) n` multiply-adds instead of
    the :math:`14 n^2` of two dense products. Returns the scaled top rows
    :math:`\Phi_{top}` (7, n) for the smoother.
    """
    n = P.shape[0]
    n_f = n - N_P
    dp = d[:N_P]
    df = d[N_P:]
    top = np.empty((N_P, n))
    for i in range(N_P):
        for j in range(N_P):
            top[i, j] = Phi_pp[i, j] * dp[j] / dp[i]
        for j in range(n_f):
            top[i, N_P + j] = Phi_pf[i, j] * df[j] / dp[i]
    # JP[j, :] = sum over the states s of force j of jf[s] df[s] P[7 + s, :]
    JP = np.zeros((8, n))
    for s in range(n_f):
        g = jf[s] * df[s]
        j = force_of[s]
        row = P[N_P + s]
        for c in range(n):
            JP[j, c] += g * row[c]
    rows = np.zeros((N_P, n))
    for i in range(N_P):
        for t in range(N_P):
            a = top[i, t]
            row = P[t]
            for c in range(n):
                rows[i, c] += a * row[c]
        for j in range(8):
            b = Bt[i, j] / dp[i]
            if b != 0.0:
                for c in range(n):
                    rows[i, c] += b * JP[j, c]
    # the plant block: rows @ top.T (7 x 7), symmetrised, plus Q
    pp = np.zeros((N_P, N_P))
    for i in range(N_P):
        for j in range(N_P):
            acc = 0.0
            for c in range(n):
                acc += rows[i, c] * top[j, c]
            pp[i, j] = acc
    for i in range(N_P):
        for j in range(N_P):
            P[i, j] = 0.5 * (pp[i, j] + pp[j, i]) + Q_pp[i, j] / (dp[i] * dp[j])
    for i in range(N_P):
        for j in range(n_f):
            v = rows[i, N_P + j] + Q_pf[i, j] / (dp[i] * df[j])
            P[i, N_P + j] = v
            P[N_P + j, i] = v
    for s in range(n_f):
        P[N_P + s, N_P + s] += q_f[s] * dt / (df[s] * df[s])
    xs[:N_P] = x_next / dp
    return top


@_jit
def chol_lower(S: np.ndarray) -> np.ndarray:
    return np.linalg.cholesky(S)


@_jit
def cholesky_ok(S: np.ndarray, L: np.ndarray) -> bool:
    """Cholesky factor of a small SPD matrix into ``L``; False when ``S`` is not PD."""
    m = S.shape[0]
    L[:, :] = 0.0
    for j in range(m):
        acc = S[j, j]
        for t in range(j):
            acc -= L[j, t] * L[j, t]
        if not acc > 0.0:
            return False
        L[j, j] = np.sqrt(acc)
        for i in range(j + 1, m):
            acc = S[i, j]
            for t in range(j):
                acc -= L[i, t] * L[j, t]
            L[i, j] = acc / L[j, j]
    return True


@_jit
def repair_covariance(P: np.ndarray) -> bool:
    """Make a damaged covariance usable: symmetric, with its negative eigenvalues raised.

    Returns False when ``P`` is not finite (the filter has diverged)."""
    n = P.shape[0]
    if not np.isfinite(P).all():
        return False
    Ps = 0.5 * (P + P.T)
    w, V = np.linalg.eigh(Ps)
    floor = 1e-9 * max(w.max(), 1e-12)
    for i in range(n):
        w[i] = max(w[i], floor)
    P[:, :] = (V * w) @ V.T
    return True


@_jit
def solve_lower(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``L^-1 B`` for lower-triangular ``L`` (m, m) and ``B`` (m, k), by forward
    substitution (explicit loops: no temporaries)."""
    m = L.shape[0]
    k = B.shape[1]
    X = B.copy()
    for i in range(m):
        for j in range(i):
            lij = L[i, j]
            if lij != 0.0:
                for c in range(k):
                    X[i, c] -= lij * X[j, c]
        inv = 1.0 / L[i, i]
        for c in range(k):
            X[i, c] *= inv
    return X


@_jit
def measurement_rows(x_p: np.ndarray, x_f: np.ndarray, theta_p: np.ndarray, s_f: float,
                     u_k: np.ndarray, u_rate: np.ndarray, theta: np.ndarray,
                     omega: np.ndarray, pv: np.ndarray, force_of: np.ndarray,
                     order_of: np.ndarray, kind_of: np.ndarray, drum_of: np.ndarray,
                     kinds: np.ndarray, n_kinds: int, taus: np.ndarray, n_s: int,
                     strain_gain: np.ndarray, A: np.ndarray, B: np.ndarray, G: np.ndarray,
                     f0_k: np.ndarray,
                     Hx: np.ndarray, D_y: np.ndarray, D_u: np.ndarray, C: np.ndarray,
                     q: np.ndarray, dq: np.ndarray,
                     Hrow: np.ndarray, hpred: np.ndarray, Jrow: np.ndarray,
                     Frow: np.ndarray) -> None:
    r"""Averaged measurement rows of one channel group in a step (physical units).

    ``kinds[:n_kinds]`` are row kinds (indices into MEASUREMENT_NAMES), ``taus[:n_s]``
    the sample offsets from the step time. ``A, B, G`` are the plant Jacobians and
    ``Hx, D_y, D_u, C, q, dq`` the measurement maps at the step (computed once per step).
    Fills ``Hrow[:n_kinds, :]`` with :math:`\partial h/\partial x` and ``hpred[:n_kinds]``
    with :math:`h(x)`, both averaged over the samples, and ``Jrow[:n_kinds, :]`` with
    :math:`\partial h/\partial u`: the known inputs are measured with noise, which the
    update adds to the innovation covariance; ``Frow[:n_kinds, :]`` with
    :math:`\partial h/\partial y_f`, through which the forces' broadband part (chip
    breakage, pick impacts: what no shaping filter holds) reaches the feedthrough
    channels (strains, accelerometers) as extra measurement noise. Strain rows are in raw
    strain units: the
    force-equivalent of Eq. (24) divided by the gain ``K_eps``.
    """
    n_f = x_f.shape[0]
    hbar = np.empty(n_f)
    jbar = np.empty(n_f)
    tbar = averaged_rows(theta, omega, taus, n_s, force_of, order_of, kind_of, drum_of,
                         hbar, jbar)
    u = u_k + tbar * u_rate          # known inputs at the samples' mean time
    # force-free accelerations at u (linear in u): f0(u_k) + tbar G u_rate
    f0 = f0_k.copy()
    for i in range(N_P):
        for c in range(6):
            f0[i] += tbar * G[i, c] * u_rate[c]
    y_bar = forces_from_state(x_f, hbar, force_of)
    By = vecmat(y_bar, B.T.copy())          # B @ y_bar
    for r in range(n_kinds):
        kind = kinds[r]
        Hrow[r, :] = 0.0
        Jrow[r, :] = 0.0
        Frow[r, :] = 0.0
        if kind < 7:
            hx = Hx[kind]
            # velocity at the samples: x_p + tau f0 + B J(tau) x_f (averaged)
            hA = vecmat(hx, A)
            hB = vecmat(hx, B)
            pred = dot(hx, x_p) + tbar * dot(hx, f0)
            for s in range(n_f):
                v = hB[force_of[s]] * jbar[s]
                Hrow[r, N_P + s] = v
                pred += v * x_f[s]
            for c in range(N_P):
                Hrow[r, c] = hx[c] + tbar * hA[c]
            hpred[r] = pred
            Jrow[r, :] = tbar * vecmat(hx, G)
            Frow[r, :] = tbar * hB
        elif kind < 10:
            k = kind - 7
            g = strain_gain[k]
            for s in range(n_f):
                Hrow[r, N_P + s] = D_y[k, force_of[s]] * hbar[s] / g
            hpred[r] = (dot(D_y[k], y_bar) + dot(D_u[k], u)) / g
            for c in range(6):
                Jrow[r, c] = D_u[k, c] / g
            for c in range(8):
                Frow[r, c] = D_y[k, c] / g
        else:
            k = kind - 10
            ck = C[k]
            cB = vecmat(ck, B)
            cA = vecmat(ck, A)
            for c in range(N_P):
                Hrow[r, c] = cA[c] + dq[k, c]
            for s in range(n_f):
                Hrow[r, N_P + s] = cB[force_of[s]] * hbar[s]
            hpred[r] = dot(ck, f0) + dot(ck, By) + q[k]
            Jrow[r, :] = vecmat(ck, G)
            Frow[r, :] = cB


@_jit
def run_filter(
    k0: int, k1: int, first: bool,
    xs: np.ndarray, P: np.ndarray, d: np.ndarray,
    dt: float, theta_p: np.ndarray, s_f: np.ndarray, u_mid: np.ndarray, u_k: np.ndarray,
    drum_theta: np.ndarray, drum_omega: np.ndarray, pv: np.ndarray,
    force_of: np.ndarray, order_of: np.ndarray, kind_of: np.ndarray, drum_of: np.ndarray,
    q_f: np.ndarray, Qc_p: np.ndarray,
    step_ptr: np.ndarray, obs_group: np.ndarray, obs_tau: np.ndarray, obs_z: np.ndarray,
    group_kinds: np.ndarray, group_nk: np.ndarray, kind_sd: np.ndarray,
    strain_gain: np.ndarray, gate: np.ndarray, u_var: np.ndarray, f_var: np.ndarray,
    max_gated: int, gate_run: np.ndarray, u_rate: np.ndarray,
    out_y: np.ndarray, out_sig: np.ndarray, out_nis: np.ndarray, out_m: np.ndarray,
    out_gated: np.ndarray, gated_count: np.ndarray,
    store: bool, st_x: np.ndarray, st_P: np.ndarray, st_top: np.ndarray, st_W: np.ndarray,
    st_Hw: np.ndarray, st_e: np.ndarray, st_m: np.ndarray, st_hf: np.ndarray,
) -> None:
    """Run the filter over steps ``[k0, k1)`` in place on ``(xs, P)``.

    On entry ``(xs, P)`` is the posterior at step ``k0 - 1`` (or, with ``first``, the
    prior at step ``k0``). Outputs (forces, 1-sigma, NIS, rows used, gated groups) are
    written at the step indices; with ``store`` the priors and update factors are kept
    for the smoother.
    """
    n = P.shape[0]
    n_f = n - N_P
    m_max = MAX_ROWS
    H = np.zeros((m_max, n))
    z = np.zeros(m_max)
    JU = np.zeros((m_max, 6))
    JF = np.zeros((m_max, 8))
    Hg = np.zeros((3, n))
    hg = np.zeros(3)
    Jg = np.zeros((3, 6))
    Fg = np.zeros((3, 8))
    taus = np.zeros(64)
    zsum = np.zeros(3)
    hf = np.empty(n_f)
    jf = np.empty(n_f)
    grp_start = np.zeros(16, dtype=np.int64)
    grp_len = np.zeros(16, dtype=np.int64)
    grp_id = np.zeros(16, dtype=np.int64)
    force_start = np.zeros(9, dtype=np.int64)   # the states of force j: [start_j, start_j+1)
    for s in range(n_f):
        force_start[force_of[s] + 1] = s + 1
    sq_u = np.sqrt(u_var)
    sq_f = np.sqrt(f_var)
    top = np.zeros((N_P, n))
    for k in range(k0, k1):
        top[:, :] = 0.0
        for i in range(N_P):
            top[i, i] = 1.0
        if not (first and k == k0):
            x_p = xs[:N_P] * d[:N_P]
            x_f = xs[N_P:] * d[N_P:]
            x_next, Phi_pp, Phi_pf, Q_pp, Q_pf, Bt, jf_t = transition(
                x_p, x_f, theta_p[k - 1], s_f[k - 1], u_mid[k - 1], drum_theta[k - 1],
                drum_omega[k - 1], dt, pv, force_of, order_of, kind_of, drum_of, q_f, Qc_p)
            top = predict(xs, P, d, x_next, Phi_pp, Phi_pf, Q_pp, Q_pf, q_f, dt, Bt, jf_t,
                          force_of)
        if store:
            j = k - k0
            st_x[j] = xs
            st_P[j] = P
            st_top[j] = top
        # --- gather the averaged, whitened rows of every channel group of this step
        x_p = xs[:N_P] * d[:N_P]
        x_f = xs[N_P:] * d[N_P:]
        m = 0
        n_groups = 0
        if step_ptr[k + 1] > step_ptr[k]:
            A, B, G, f0_k = model_jacobians(x_p, theta_p[k], pv, s_f[k], u_k[k])
            Hx = _meas.h_x_jacobian(theta_p[k])
            D_y, D_u = _meas.h_eps_jacobians(theta_p[k], pv, s_f[k])
            C, q, dq = _meas.accel_map(x_p, theta_p[k], pv)
        i = step_ptr[k]
        end = step_ptr[k + 1]
        while i < end:
            g = obs_group[i]
            n_s = 0
            zsum[:] = 0.0
            while i < end and obs_group[i] == g:
                if n_s < taus.shape[0]:
                    taus[n_s] = obs_tau[i]
                    for r in range(group_nk[g]):
                        zsum[r] += obs_z[i, r]
                    n_s += 1
                i += 1
            nk = group_nk[g]
            if m + nk > m_max or n_groups >= grp_start.shape[0]:
                continue
            measurement_rows(x_p, x_f, theta_p[k], s_f[k], u_k[k], u_rate[k], drum_theta[k],
                             drum_omega[k], pv, force_of, order_of, kind_of, drum_of,
                             group_kinds[g], nk, taus, n_s, strain_gain, A, B, G, f0_k,
                             Hx, D_y, D_u, C, q, dq, Hg, hg, Jg, Fg)
            m_group = m
            for r in range(nk):
                kind = group_kinds[g, r]
                if not np.isfinite(kind_sd[kind]):
                    continue                       # an excluded measurement
                sd = kind_sd[kind] / np.sqrt(n_s)
                for c in range(n):
                    H[m, c] = Hg[r, c] * d[c] / sd
                z[m] = (zsum[r] / n_s - hg[r]) / sd
                for c in range(6):
                    JU[m, c] = Jg[r, c] * sq_u[c] / sd
                for c in range(8):
                    JF[m, c] = Fg[r, c] * sq_f[c] / sd
                m += 1
            if m > m_group:
                grp_start[n_groups] = m_group
                grp_len[n_groups] = m - m_group
                grp_id[n_groups] = g
                n_groups += 1
        out_gated[k] = 0
        m_used = 0
        if m > 0:
            Hm = H[:m].copy()
            PHt = P @ Hm.T.copy()                              # (n, m)
            Ju = JU[:m].copy()
            Jf_ = JF[:m].copy()
            S = Hm @ PHt + Ju @ Ju.T.copy() + Jf_ @ Jf_.T.copy()
            for r in range(m):
                S[r, r] += 1.0
            # --- outlier gating per channel group on the normalised innovation
            keep = np.ones(m, dtype=np.bool_)
            n_keep = m
            damaged = False
            rescale = False
            for gi in range(n_groups):
                a = grp_start[gi]
                b = a + grp_len[gi]
                Sg = S[a:b, a:b].copy()
                vg = z[a:b].copy()
                Lg = np.zeros((b - a, b - a))
                if not cholesky_ok(Sg, Lg):
                    damaged = True
                    break
                eg = solve_lower(Lg, vg.reshape(b - a, 1))
                nis_g = 0.0
                for r in range(b - a):
                    nis_g += eg[r, 0] * eg[r, 0]
                gid = grp_id[gi]
                if nis_g > gate[b - a] and gate_run[gid] < max_gated:
                    # an outlier: skip this channel's update
                    keep[a:b] = False
                    n_keep -= b - a
                    gated_count[gid] += 1
                    gate_run[gid] += 1
                    out_gated[k] |= 1 << gid
                elif nis_g > gate[b - a]:
                    # a run of rejections longer than max_gated: the model, not the
                    # sample, is off (a transient the shaping filters do not hold).
                    # Take the update with the noise inflated so that its NIS sits at
                    # the gate: the correction stays bounded (a Huber-like weight).
                    c = np.sqrt(gate[b - a] / nis_g)
                    for r in range(a, b):
                        z[r] *= c
                        for col in range(n):
                            Hm[r, col] *= c
                        for col in range(PHt.shape[0]):
                            PHt[col, r] *= c
                    rescale = True
                    out_gated[k] |= 1 << (gid + 16)
                else:
                    gate_run[gid] = 0
            if rescale and not damaged:
                S = Hm @ PHt + Ju @ Ju.T.copy() + Jf_ @ Jf_.T.copy()
                for r in range(m):
                    S[r, r] += 1.0
            if n_keep > 0 and not damaged:
                if n_keep < m:
                    idx = np.nonzero(keep)[0]
                    S = S[idx][:, idx].copy()
                    PHt = PHt[:, idx].copy()
                    zz = z[idx].copy()
                    Hk = Hm[idx, :].copy()
                else:
                    zz = z[:m].copy()
                    Hk = Hm.copy()
                m_used = n_keep
                L = np.zeros((m_used, m_used))
                damaged = not cholesky_ok(S, L)
            if damaged:
                # S not positive definite: rounding has made P indefinite. Repair it
                # (symmetric, eigenvalues floored) and take no update this step.
                out_gated[k] |= 1 << 30
                m_used = 0
                if not repair_covariance(P):
                    out_m[k] = -1      # diverged: the engine raises DivergedError
                    return
            elif m_used > 0:
                Linv = solve_lower(L, np.eye(m_used))          # (m, m), cheap: m is small
                e = Linv @ zz
                WT = Linv @ PHt.T.copy()                        # (m, n) = L^-1 H P
                W = WT.T.copy()                                 # (n, m)
                xs += W @ e
                P -= W @ WT
                for r in range(n):      # keep P symmetric to rounding
                    for c in range(r):
                        v = 0.5 * (P[r, c] + P[c, r])
                        P[r, c] = v
                        P[c, r] = v
                out_nis[k] = e @ e
                if store:
                    j = k - k0
                    st_e[j, :m_used] = e
                    st_W[j, :, :m_used] = W
                    st_Hw[j, :m_used, :] = Linv @ Hk
        if store:
            st_m[k - k0] = m_used
        out_m[k] = m_used
        if not (np.isfinite(xs).all() and np.isfinite(P[0, 0])):
            out_m[k] = -1          # diverged: the engine raises DivergedError
            return
        # --- outputs: forces and 1-sigma at the step time
        compact_rows(drum_theta[k], drum_omega[k], 0.0, force_of, order_of, kind_of,
                     drum_of, hf, jf)
        if store:
            st_hf[k - k0] = hf
        x_f = xs[N_P:] * d[N_P:]
        y = forces_from_state(x_f, hf, force_of)
        out_y[k] = y
        for jf_ in range(8):
            acc = 0.0
            a = force_start[jf_]
            b = force_start[jf_ + 1]
            for s in range(a, b):
                hs = hf[s] * d[N_P + s]
                for t in range(a, b):
                    acc += hs * hf[t] * d[N_P + t] * P[N_P + s, N_P + t]
            out_sig[k, jf_] = np.sqrt(max(acc, 0.0))


@_jit
def run_backward(
    n_steps: int, k0: int, lam: np.ndarray, Lam: np.ndarray, d: np.ndarray,
    force_of: np.ndarray,
    st_x: np.ndarray, st_P: np.ndarray, st_top: np.ndarray, st_W: np.ndarray,
    st_Hw: np.ndarray, st_e: np.ndarray, st_m: np.ndarray, st_hf: np.ndarray,
    out_y: np.ndarray, out_sig: np.ndarray,
) -> None:
    r"""Modified Bryson-Frazier smoother over one stored segment, backwards, in place.

    With whitened factors :math:`H_w = L^{-1} H`, :math:`e = L^{-1}\nu` and
    :math:`W = P^- H^T L^{-T}` (so :math:`K H = W H_w`), on entry ``lam, Lam`` are the
    adjoints at the posterior of the segment's last step:

    .. math::
        \tilde\lambda = H_w^T e + (I - W H_w)^T \hat\lambda,\quad
        \tilde\Lambda = H_w^T H_w + (I - W H_w)^T \hat\Lambda (I - W H_w),

        x^s = x^- + P^- \tilde\lambda,\quad P^s = P^- - P^- \tilde\Lambda P^-,
        \quad \hat\lambda \leftarrow \Phi^T\tilde\lambda,\quad
        \hat\Lambda \leftarrow \Phi^T \tilde\Lambda \Phi.

    References: Bierman, *Factorization Methods for Discrete Sequential Estimation*
    (1977), ch. X; Simon, *Optimal State Estimation* (2006), Sec. 9.4.
    """
    n = lam.shape[0]
    n_f = n - N_P
    for j in range(n_steps - 1, -1, -1):
        m = st_m[j]
        if m > 0:
            Hw = st_Hw[j, :m, :].copy()
            W = st_W[j, :, :m].copy()
            e = st_e[j, :m].copy()
            lam_t = Hw.T @ e + lam - Hw.T @ (W.T @ lam)
            # Lam~ = Lam + Hw^T Hw - Hw^T V^T - V Hw + Hw^T (W^T Lam W) Hw,  V = Lam W,
            #      = Lam + Hw^T Z - V Hw  with  Z = (I + W^T Lam W) Hw - V^T
            # (two n^2 m products instead of four)
            V = Lam @ W                          # (n, m)
            WLW = W.T @ V                        # (m, m)
            for r in range(m):
                WLW[r, r] += 1.0
            Z = WLW @ Hw - V.T.copy()            # (m, n)
            Lam_t = Lam + Hw.T @ Z - V @ Hw
        else:
            lam_t = lam.copy()
            Lam_t = Lam.copy()
        Lam_t = 0.5 * (Lam_t + Lam_t.T)
        P = st_P[j]
        xs_s = st_x[j] + P @ lam_t
        hf = st_hf[j]
        y = np.zeros(8)
        for s in range(n_f):
            y[force_of[s]] += hf[s] * xs_s[N_P + s] * d[N_P + s]
        out_y[k0 + j] = y
        # sigma^2 = h P h - (P h)^T Lam_t (P h), h the force's output row (scaled);
        # all eight at once: Hout (n, 8) holds the rows
        Hout = np.zeros((n, 8))
        for s in range(n_f):
            Hout[N_P + s, force_of[s]] = hf[s] * d[N_P + s]
        Ph = P @ Hout                            # (n, 8)
        LPh = Lam_t @ Ph                         # (n, 8)
        for jf_ in range(8):
            var = 0.0
            for r in range(n):
                var += Hout[r, jf_] * Ph[r, jf_] - Ph[r, jf_] * LPh[r, jf_]
            out_sig[k0 + j, jf_] = np.sqrt(max(var, 0.0))
        # to the posterior of the previous step: Phi = [[top], [0, I]]
        top = st_top[j]
        lp = lam_t[:N_P].copy()
        lam[:] = lam_t
        lam += top.T.copy() @ lp
        lam[:N_P] -= lp
        # Phi^T Lam Phi with Phi = I + E, E = rows 0..6 of (top - I):
        #   = Lam + E^T Lam + Lam E + E^T Lam E, E^T Lam = Et (n, 7) @ Lam[:7, :]
        Et = top.T.copy()
        for i in range(N_P):
            Et[i, i] -= 1.0
        A1 = Et @ Lam_t[:N_P, :].copy()          # (n, n)
        Lam[:, :] = Lam_t + A1 + A1.T + Et @ (Lam_t[:N_P, :N_P].copy() @ Et.T.copy())
