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

N_P = 7
N_ROW_KINDS = 18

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

    ``theta``, ``omega``: drum angles and speeds at the step time (left, right).
    """
    for s in range(force_of.shape[0]):
        d = drum_of[force_of[s]]
        hf[s] = basis(theta[d] + omega[d] * tau, order_of[s], kind_of[s])
        jf[s] = basis_integral(theta[d], omega[d], tau, order_of[s], kind_of[s])


@_jit
def forces_from_state(x_f: np.ndarray, hf: np.ndarray, force_of: np.ndarray) -> np.ndarray:
    y = np.zeros(8)
    for s in range(x_f.shape[0]):
        y[force_of[s]] += hf[s] * x_f[s]
    return y


@_jit
def transition(x_p: np.ndarray, x_f: np.ndarray, theta_p: np.ndarray, s_f: float,
               u_mid: np.ndarray, theta: np.ndarray, omega: np.ndarray, dt: float,
               pv: np.ndarray, force_of: np.ndarray, order_of: np.ndarray,
               kind_of: np.ndarray, drum_of: np.ndarray, q_f: np.ndarray,
               Qc_p: np.ndarray):  # type: ignore[no-untyped-def]
    r"""Discretised augmented model over one step (physical units).

    Returns ``(x_p_next, Phi_pp, Phi_pf, Q_pp, Q_pf)``; :math:`\Phi_{ff} = I` and
    :math:`Q_{ff} = \mathrm{diag}(q_f)\,dt` are implicit.

    Van Loan's integrals for this structure, with :math:`B_f(s) = B H_f(s)`:
    :math:`Q_{ff} = q_f dt`, :math:`Q_{pf} \approx B_f(dt/2) q_f dt^2/2`,
    :math:`Q_{pp} \approx Q_{c,p} dt + B_f q_f B_f^T dt^3/3`.
    """
    n_f = x_f.shape[0]
    A, B, _ = _plant.state_jacobians(x_p, theta_p, pv, s_f, False)
    f0 = _plant.accelerations(x_p, np.zeros(8), u_mid, theta_p, pv, s_f, False)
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
    Phi_pp = np.eye(N_P) + Adt + 0.5 * (Adt @ Adt)
    Phi_pf = Jf + 0.5 * (Adt @ Jf)
    x_next = x_p + dt * f0 + Jf @ x_f + 0.5 * dt * (Adt @ f0)
    Q_pf = Bf * (q_f * (0.5 * dt * dt))
    Q_pp = Qc_p * dt + (Bf * q_f) @ Bf.T * (dt ** 3 / 3.0)
    return x_next, Phi_pp, Phi_pf, Q_pp, Q_pf


@_jit
def predict(xs: np.ndarray, Ppp: np.ndarray, Ppf: np.ndarray, Pff: np.ndarray,
            d: np.ndarray, x_next: np.ndarray, Phi_pp: np.ndarray, Phi_pf: np.ndarray,
            Q_pp: np.ndarray, Q_pf: np.ndarray, q_f: np.ndarray,
            dt: float):  # type: ignore[no-untyped-def]
    r"""Structured covariance prediction :math:`P \leftarrow \Phi P \Phi^T + Q` in scaled
    coordinates, in place. Returns the scaled transition blocks (for the smoother)."""
    n_f = Pff.shape[0]
    dp = d[:N_P]
    df = d[N_P:]
    # Scaled transition: Phi~ = D^-1 Phi D.
    Sp = Phi_pp * dp[None, :] / dp[:, None]
    Sf = Phi_pf * df[None, :] / dp[:, None]
    T = Sp @ Ppp + Sf @ Ppf.T
    Ppf_new = Sp @ Ppf + Sf @ Pff
    Ppp_new = T @ Sp.T + Ppf_new @ Sf.T
    Ppp[:, :] = 0.5 * (Ppp_new + Ppp_new.T) + Q_pp / (dp[:, None] * dp[None, :])
    Ppf[:, :] = Ppf_new + Q_pf / (dp[:, None] * df[None, :])
    for s in range(n_f):
        Pff[s, s] += q_f[s] * dt / (df[s] * df[s])
    xs[:N_P] = x_next / dp
    return Sp, Sf


@_jit
def chol_lower(S: np.ndarray) -> np.ndarray:
    return np.linalg.cholesky(S)


@_jit
def solve_lower(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``L^-1 B`` for lower-triangular ``L`` (m, m) and ``B`` (m, k)."""
    m = L.shape[0]
    X = B.copy()
    for i in range(m):
        for j in range(i):
            X[i, :] -= L[i, j] * X[j, :]
        X[i, :] /= L[i, i]
    return X


@_jit
def measurement_rows(x_p: np.ndarray, x_f: np.ndarray, theta_p: np.ndarray, s_f: float,
                     u_k: np.ndarray, u_rate: np.ndarray, theta: np.ndarray,
                     omega: np.ndarray, pv: np.ndarray, force_of: np.ndarray,
                     order_of: np.ndarray, kind_of: np.ndarray, drum_of: np.ndarray,
                     kinds: np.ndarray, n_kinds: int, taus: np.ndarray, n_s: int,
                     strain_gain: np.ndarray, A: np.ndarray, B: np.ndarray, G: np.ndarray,
                     Hx: np.ndarray, D_y: np.ndarray, D_u: np.ndarray, C: np.ndarray,
                     q: np.ndarray, dq: np.ndarray,
                     Hrow: np.ndarray, hpred: np.ndarray, Jrow: np.ndarray) -> None:
    r"""Averaged measurement rows of one channel group in a step (physical units).

    ``kinds[:n_kinds]`` are row kinds (indices into MEASUREMENT_NAMES), ``taus[:n_s]``
    the sample offsets from the step time. ``A, B, G`` are the plant Jacobians and
    ``Hx, D_y, D_u, C, q, dq`` the measurement maps at the step (computed once per step).
    Fills ``Hrow[:n_kinds, :]`` with :math:`\partial h/\partial x` and ``hpred[:n_kinds]``
    with :math:`h(x)`, both averaged over the samples, and ``Jrow[:n_kinds, :]`` with
    :math:`\partial h/\partial u`: the known inputs are measured with noise, which the
    update adds to the innovation covariance. Strain rows are in raw strain units: the
    force-equivalent of Eq. (24) divided by the gain ``K_eps``.
    """
    n_f = x_f.shape[0]
    hbar = np.zeros(n_f)
    jbar = np.zeros(n_f)
    hf = np.empty(n_f)
    jf = np.empty(n_f)
    tbar = 0.0
    for i in range(n_s):
        compact_rows(theta, omega, taus[i], force_of, order_of, kind_of, drum_of, hf, jf)
        hbar += hf
        jbar += jf
        tbar += taus[i]
    hbar /= n_s
    jbar /= n_s
    tbar /= n_s
    u = u_k + tbar * u_rate          # known inputs at the samples' mean time
    f0 = _plant.accelerations(x_p, np.zeros(8), u, theta_p, pv, s_f, False)
    y_bar = forces_from_state(x_f, hbar, force_of)
    for r in range(n_kinds):
        kind = kinds[r]
        Hrow[r, :] = 0.0
        Jrow[r, :] = 0.0
        if kind < 7:
            hx = Hx[kind]
            # velocity at the samples: x_p + tau f0 + B J(tau) x_f (averaged)
            row_p = hx + tbar * (hx @ A)
            hB = hx @ B
            pred = hx @ (x_p + tbar * f0)
            for s in range(n_f):
                v = hB[force_of[s]] * jbar[s]
                Hrow[r, N_P + s] = v
                pred += v * x_f[s]
            Hrow[r, :N_P] = row_p
            hpred[r] = pred
            Jrow[r, :] = tbar * (hx @ G)
        elif kind < 10:
            k = kind - 7
            g = strain_gain[k]
            for s in range(n_f):
                Hrow[r, N_P + s] = D_y[k, force_of[s]] * hbar[s] / g
            hpred[r] = (D_y[k] @ y_bar + D_u[k] @ u) / g
            Jrow[r, :] = D_u[k] / g
        else:
            k = kind - 10
            cB = C[k] @ B
            Hrow[r, :N_P] = C[k] @ A + dq[k]
            for s in range(n_f):
                Hrow[r, N_P + s] = cB[force_of[s]] * hbar[s]
            hpred[r] = C[k] @ (f0 + B @ y_bar) + q[k]
            Jrow[r, :] = C[k] @ G


@_jit
def run_filter(
    k0: int, k1: int, first: bool,
    xs: np.ndarray, Ppp: np.ndarray, Ppf: np.ndarray, Pff: np.ndarray, d: np.ndarray,
    dt: float, theta_p: np.ndarray, s_f: np.ndarray, u_mid: np.ndarray, u_k: np.ndarray,
    drum_theta: np.ndarray, drum_omega: np.ndarray, pv: np.ndarray,
    force_of: np.ndarray, order_of: np.ndarray, kind_of: np.ndarray, drum_of: np.ndarray,
    q_f: np.ndarray, Qc_p: np.ndarray,
    step_ptr: np.ndarray, obs_group: np.ndarray, obs_tau: np.ndarray, obs_z: np.ndarray,
    group_kinds: np.ndarray, group_nk: np.ndarray, kind_sd: np.ndarray,
    strain_gain: np.ndarray, gate: np.ndarray, u_var: np.ndarray,
    u_rate: np.ndarray,
    out_y: np.ndarray, out_sig: np.ndarray, out_nis: np.ndarray, out_m: np.ndarray,
    out_gated: np.ndarray, gated_count: np.ndarray,
    store: bool, st_x: np.ndarray, st_Ppp: np.ndarray, st_Ppf: np.ndarray,
    st_Pff: np.ndarray, st_Sp: np.ndarray, st_Sf: np.ndarray, st_W: np.ndarray,
    st_Hw: np.ndarray, st_e: np.ndarray, st_m: np.ndarray, st_hf: np.ndarray,
) -> None:
    """Run the filter over steps ``[k0, k1)`` in place on ``(xs, P)``.

    On entry ``(xs, P)`` is the posterior at step ``k0 - 1`` (or, with ``first``, the
    prior at step ``k0``). Outputs (forces, 1-sigma, NIS, rows used, gated groups) are
    written at absolute step indices; with ``store`` the priors and update factors are
    kept at indices ``k - k0`` for the smoother.
    """
    n_f = Pff.shape[0]
    n = N_P + n_f
    m_max = st_W.shape[2] if store else 24
    H = np.zeros((m_max, n))
    hp = np.zeros(m_max)
    z = np.zeros(m_max)
    Hg = np.zeros((3, n))
    hg = np.zeros(3)
    Jg = np.zeros((3, 6))
    JU = np.zeros((m_max, 6))
    taus = np.zeros(64)
    zsum = np.zeros(3)
    hf = np.empty(n_f)
    jf = np.empty(n_f)
    grp_start = np.zeros(16, dtype=np.int64)
    grp_len = np.zeros(16, dtype=np.int64)
    grp_id = np.zeros(16, dtype=np.int64)
    for k in range(k0, k1):
        Sp = np.eye(N_P)
        Sf = np.zeros((N_P, n_f))
        if not (first and k == k0):
            x_p = xs[:N_P] * d[:N_P]
            x_f = xs[N_P:] * d[N_P:]
            x_next, Phi_pp, Phi_pf, Q_pp, Q_pf = transition(
                x_p, x_f, theta_p[k - 1], s_f[k - 1], u_mid[k - 1], drum_theta[k - 1],
                drum_omega[k - 1], dt, pv, force_of, order_of, kind_of, drum_of, q_f, Qc_p)
            Sp, Sf = predict(xs, Ppp, Ppf, Pff, d, x_next, Phi_pp, Phi_pf, Q_pp, Q_pf,
                             q_f, dt)
        if store:
            j = k - k0
            st_x[j] = xs
            st_Ppp[j] = Ppp
            st_Ppf[j] = Ppf
            st_Pff[j] = Pff
            st_Sp[j] = Sp
            st_Sf[j] = Sf
        # --- gather the averaged, whitened rows of every channel group of this step
        x_p = xs[:N_P] * d[:N_P]
        x_f = xs[N_P:] * d[N_P:]
        m = 0
        n_groups = 0
        if step_ptr[k + 1] > step_ptr[k]:
            A, B, G = _plant.state_jacobians(x_p, theta_p[k], pv, s_f[k], False)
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
                             group_kinds[g], nk, taus, n_s, strain_gain, A, B, G, Hx,
                             D_y, D_u, C, q, dq, Hg, hg, Jg)
            grp_start[n_groups] = m
            grp_len[n_groups] = nk
            grp_id[n_groups] = g
            n_groups += 1
            for r in range(nk):
                kind = group_kinds[g, r]
                sd = kind_sd[kind] / np.sqrt(n_s)
                H[m, :] = Hg[r, :] * d / sd
                z[m] = (zsum[r] / n_s - hg[r]) / sd
                JU[m, :] = Jg[r, :] * np.sqrt(u_var) / sd
                m += 1
        out_gated[k] = 0
        if m == 0:
            if store:
                st_m[k - k0] = 0
        else:
            # innovation covariance of all rows (whitened): S = H P H^T + I
            Hp = H[:m, :N_P].copy()
            Hf = H[:m, N_P:].copy()
            PHt_p = Ppp @ Hp.T + Ppf @ Hf.T
            PHt_f = Ppf.T @ Hp.T + Pff @ Hf.T
            Ju = JU[:m, :].copy()
            S = Hp @ PHt_p + Hf @ PHt_f + np.eye(m) + Ju @ Ju.T
            # --- outlier gating per channel group on the normalised innovation
            keep = np.ones(m, dtype=np.bool_)
            n_keep = m
            for gi in range(n_groups):
                a = grp_start[gi]
                b = a + grp_len[gi]
                Sg = S[a:b, a:b].copy()
                vg = z[a:b].copy()
                nis_g = vg @ np.linalg.solve(Sg, vg)
                if nis_g > gate[b - a]:
                    keep[a:b] = False
                    n_keep -= b - a
                    gated_count[grp_id[gi]] += 1
                    out_gated[k] |= 1 << grp_id[gi]
            if n_keep < m:
                idx = np.nonzero(keep)[0]
                S = S[idx][:, idx].copy()
                PHt_p = PHt_p[:, idx].copy()
                PHt_f = PHt_f[:, idx].copy()
                zz = z[idx].copy()
                Hk = H[idx, :].copy()
            else:
                zz = z[:m].copy()
                Hk = H[:m, :].copy()
            m = n_keep
            if m > 0:
                L = chol_lower(S)
                e = solve_lower(L, zz.reshape(m, 1))[:, 0]
                Wp = solve_lower(L, PHt_p.T.copy()).T.copy()   # (7, m)
                Wf = solve_lower(L, PHt_f.T.copy()).T.copy()   # (n_f, m)
                xs[:N_P] += Wp @ e
                xs[N_P:] += Wf @ e
                Ppp -= Wp @ Wp.T
                Ppf -= Wp @ Wf.T
                Pff -= Wf @ Wf.T
                out_nis[k] = e @ e
                if store:
                    j = k - k0
                    st_m[j] = m
                    st_e[j, :m] = e
                    st_W[j, :N_P, :m] = Wp
                    st_W[j, N_P:, :m] = Wf
                    st_Hw[j, :m, :] = solve_lower(L, Hk)
            elif store:
                st_m[k - k0] = 0
        out_m[k] = m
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
            for s in range(n_f):
                if force_of[s] != jf_:
                    continue
                for t in range(n_f):
                    if force_of[t] == jf_:
                        acc += hf[s] * hf[t] * Pff[s, t] * d[N_P + s] * d[N_P + t]
            out_sig[k, jf_] = np.sqrt(max(acc, 0.0))


@_jit
def run_backward(
    n_steps: int, k0: int, lam: np.ndarray, Lam: np.ndarray, d: np.ndarray,
    force_of: np.ndarray,
    st_x: np.ndarray, st_Ppp: np.ndarray, st_Ppf: np.ndarray, st_Pff: np.ndarray,
    st_Sp: np.ndarray, st_Sf: np.ndarray, st_W: np.ndarray, st_Hw: np.ndarray,
    st_e: np.ndarray, st_m: np.ndarray, st_hf: np.ndarray,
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
    P = np.empty((n, n))
    for j in range(n_steps - 1, -1, -1):
        m = st_m[j]
        if m > 0:
            Hw = st_Hw[j, :m, :].copy()
            W = st_W[j, :, :m].copy()
            e = st_e[j, :m].copy()
            lam_t = Hw.T @ e + lam - Hw.T @ (W.T @ lam)
            LW = Lam @ W                        # (n, m)
            WLW = W.T @ LW                      # (m, m)
            X = Hw.T @ LW.T                     # (n, n) = Hw^T W^T Lam
            Lam_t = Hw.T @ Hw + Lam - X - X.T + Hw.T @ (WLW @ Hw)
        else:
            lam_t = lam.copy()
            Lam_t = Lam.copy()
        Lam_t = 0.5 * (Lam_t + Lam_t.T)
        P[:N_P, :N_P] = st_Ppp[j]
        P[:N_P, N_P:] = st_Ppf[j]
        P[N_P:, :N_P] = st_Ppf[j].T
        P[N_P:, N_P:] = st_Pff[j]
        xs_s = st_x[j] + P @ lam_t
        hf = st_hf[j]
        y = np.zeros(8)
        for s in range(n_f):
            y[force_of[s]] += hf[s] * xs_s[N_P + s] * d[N_P + s]
        out_y[k0 + j] = y
        # sigma^2 = h P h - (P h)^T Lam_t (P h), h the force's output row (scaled)
        for jf_ in range(8):
            h = np.zeros(n)
            for s in range(n_f):
                if force_of[s] == jf_:
                    h[N_P + s] = hf[s] * d[N_P + s]
            Ph = P @ h
            var = h @ Ph - Ph @ (Lam_t @ Ph)
            out_sig[k0 + j, jf_] = np.sqrt(max(var, 0.0))
        # to the posterior of the previous step: Phi = [[Sp, Sf], [0, I]]
        Sp = st_Sp[j]
        Sf = st_Sf[j]
        lp = lam_t[:N_P].copy()
        lf = lam_t[N_P:].copy()
        lam[:N_P] = Sp.T @ lp
        lam[N_P:] = Sf.T @ lp + lf
        L11 = Lam_t[:N_P, :N_P].copy()
        L12 = Lam_t[:N_P, N_P:].copy()
        L22 = Lam_t[N_P:, N_P:].copy()
        A12 = L11 @ Sf + L12                    # (7, n_f)
        Lam[:N_P, :N_P] = Sp.T @ L11 @ Sp
        Lam[:N_P, N_P:] = Sp.T @ A12
        Lam[N_P:, :N_P] = Lam[:N_P, N_P:].T
        Lam[N_P:, N_P:] = L22 + Sf.T @ A12 + L12.T @ Sf
