"""Reference engine: the same model stepped through filterpy's ExtendedKalmanFilter.

It shares the discretised model (:func:`estimator._kernels.transition`) and the
measurement rows (:func:`estimator._kernels.measurement_rows`) with the compiled engine
but does the covariance algebra the textbook way: dense :math:`\\Phi P \\Phi^T + Q` and
filterpy's Joseph-form update. The tests require the two to agree step for step; the CLI
offers it as ``--engine filterpy`` (slow: dense O(n^3) per step).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from model.plant import N_STATE

from . import _kernels as K
from .engine import ChunkOutput, Engine
from .problem import Problem

__all__ = ["FilterpyEngine"]


class FilterpyEngine(Engine):
    """Drop-in replacement of :class:`Engine` for the causal filter."""

    def filter(self, chunks: Iterator[Problem]) -> Iterator[ChunkOutput]:
        n, n_f, d = self.n, self.n_f, self.d
        ekf = ExtendedKalmanFilter(dim_x=n, dim_z=1)
        ekf.x = self.xs.copy()
        ekf.P = self.P.copy()
        first = self.first
        Hg = np.zeros((3, n))
        hg = np.zeros(3)
        Jg = np.zeros((3, 6))
        Fg = np.zeros((3, 8))
        hf = np.empty(n_f)
        jf = np.empty(n_f)
        hbar = np.empty(n_f)
        jbar = np.empty(n_f)
        work = K.rows_work(self.force_of, self.order_of, self.kind_of, self.drum_of)
        vec = np.empty((3, 8))
        prods = np.empty((6, 8, 8))
        Qd = np.zeros((2,) + (self.common_idx.shape[1],) * 2)
        for prob in chunks:
            out = self._new_output(prob)
            mid = prob.n // 2
            Qc = self._Qc_p(prob.theta_p[mid], float(prob.s_f[mid]))
            for i in range(prob.n):
                if not first:
                    x_p = ekf.x[:N_STATE] * d[:N_STATE]
                    x_f = ekf.x[N_STATE:] * d[N_STATE:]
                    x_next, Phi_pp, Phi_pf, Q_pp, Q_pf, _, _ = K.transition(
                        x_p, x_f, *prob.inputs_before(i), self.grid.dt, self.pv,
                        self.force_of, self.order_of, self.kind_of, self.drum_of, self.q_f, Qc,
                        self.common_idx, self.common, Qd)
                    Phi = np.eye(n)
                    Phi[:N_STATE, :N_STATE] = Phi_pp
                    Phi[:N_STATE, N_STATE:] = Phi_pf
                    Q = np.zeros((n, n))
                    Q[:N_STATE, :N_STATE] = Q_pp
                    Q[:N_STATE, N_STATE:] = Q_pf
                    Q[N_STATE:, :N_STATE] = Q_pf.T
                    Qff = np.diag(self.q_f)
                    if self.common[0] != 0.0:   # the drums' common-mode steps
                        for g in range(2):
                            ix = self.common_idx[g]
                            if ix[0] >= 0:
                                Qff[np.ix_(ix, ix)] += Qd[g]
                    Q[N_STATE:, N_STATE:] = Qff * self.grid.dt
                    Dinv = 1.0 / d
                    ekf.F = Phi * d[None, :] * Dinv[:, None]
                    ekf.Q = Q * Dinv[:, None] * Dinv[None, :]
                    x_new = ekf.x.copy()
                    x_new[:N_STATE] = x_next * Dinv[:N_STATE]
                    ekf.predict_x = lambda u=0, x_new=x_new: setattr(ekf, "x", x_new.copy())
                    ekf.predict()
                first = False
                rows_H, rows_z, rows_h, rows_J, rows_F = [], [], [], [], []
                a, b = prob.step_ptr[i], prob.step_ptr[i + 1]
                x_p = ekf.x[:N_STATE] * d[:N_STATE]
                x_f = ekf.x[N_STATE:] * d[N_STATE:]
                if b > a:
                    A, B, G, f0_k = K.model_jacobians(x_p, prob.theta_p[i], self.pv,
                                                      prob.s_f[i], prob.u_k[i])
                    Hx, D_y, D_u, C, q, dq = K.measurement_maps(
                        x_p, prob.theta_p[i], self.pv, prob.s_f[i], A, B, G, prods)
                groups = prob.obs_group[a:b]
                for g in np.unique(groups):
                    sel = np.arange(a, b)[groups == g]
                    taus = np.zeros(64)
                    taus[: sel.size] = prob.obs_tau[sel]
                    nk = int(self.group_nk[g])
                    K.measurement_rows(
                        x_p, x_f, prob.u_k[i], prob.u_rate[i], prob.drum_theta[i],
                        prob.drum_omega[i], self.force_of, self.order_of, self.kind_of,
                        self.drum_of, self.group_kinds[g], nk, taus, sel.size,
                        self.strain_gain, B, G, f0_k, Hx, D_y, D_u, C, q, dq, prods, hbar,
                        jbar, work, vec, Hg, hg, Jg, Fg)
                    for r in range(nk):
                        if not np.isfinite(self.kind_sd[self.group_kinds[g, r]]):
                            continue
                        sd = self.kind_sd[self.group_kinds[g, r]] / np.sqrt(sel.size)
                        rows_H.append(Hg[r] * d / sd)
                        rows_z.append(prob.obs_z[sel, r].mean() / sd)
                        rows_h.append(hg[r] / sd)
                        rows_J.append(Jg[r] * np.sqrt(self.u_var) / sd)
                        rows_F.append(Fg[r] * np.sqrt(self.f_var) / sd)
                if rows_H:
                    H = np.array(rows_H)
                    Ju = np.array(rows_J)
                    Jf = np.array(rows_F)
                    R = np.eye(len(rows_z)) + Ju @ Ju.T + Jf @ Jf.T
                    h = np.array(rows_h)
                    ekf.update(np.array(rows_z), HJacobian=lambda _x, H=H: H,
                               Hx=lambda _x, h=h: h, R=R)
                    out.nis[i] = float(ekf.y @ np.linalg.solve(ekf.S, ekf.y))
                    out.rows[i] = len(rows_z)
                K.compact_rows(prob.drum_theta[i], prob.drum_omega[i], 0.0, self.force_of,
                               self.order_of, self.kind_of, self.drum_of, hf, jf, work)
                out.forces[i] = K.forces_from_state(ekf.x[N_STATE:] * d[N_STATE:], hf,
                                                    self.force_of)
                for j in range(8):
                    h = np.where(self.force_of == j, hf * d[N_STATE:], 0.0)
                    out.sigma[i, j] = np.sqrt(max(h @ ekf.P[N_STATE:, N_STATE:] @ h, 0.0))
            self.xs = ekf.x.copy()
            self.P = ekf.P.copy()
            self.first = first
            yield out
