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
  :math:`W^T = L^{-1} (H P)` is a forward substitution (``L^{-1}`` is never formed);
- the smoother outputs the forces only, so it needs :math:`h^T P^-` (8, n) of each
  step, not :math:`P^-` (:func:`run_backward`).

Cost model (measured, numba): one ``np.empty`` or array view inside the step loop costs
an allocation or an atomic reference count, as much as a few hundred multiply-adds at
these sizes. The step loop of :func:`run_filter` therefore works on arrays allocated
once per call and indexes 2-D arrays in place; :math:`M^{-1}, B, G` depend on the step's
orientations only and are formed once per step (:func:`plant_maps`) for both the
update at the step and the transition that leaves it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from model import measurement as _meas
from model import plant as _plant

__all__ = ["MAX_ROWS", "N_P", "compact_rows", "forces_from_state", "measurement_maps",
           "measurement_rows", "model_jacobians", "rows_work", "run_backward", "run_filter",
           "transition"]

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


#: Rows of plane 7 of :func:`rows_work`'s array (its ``[7, 1, :]`` entries).
_W_KMAX, _W_ONE, _W_TBAR = 0, 1, 2


@_jit
def rows_work(force_of: np.ndarray, order_of: np.ndarray, kind_of: np.ndarray,
              drum_of: np.ndarray) -> np.ndarray:
    """Scratch of :func:`averaged_rows` and :func:`compact_rows` for a design's layout.

    Shape ``(9, 2, W)`` with ``W = max(kmax + 1, n_f, 3)``. Planes 0-5 (orders ``k <=
    kmax``) are :func:`averaged_rows`' sums, ``[6, 0, 0]`` the offset of
    :func:`compact_rows`. The rest is set here and not scratch: ``[7, 0, k]`` is 1 at
    the drum orders some state has, 0 at those the angle-addition recurrence only
    passes through (the odd ones of an even-order design); ``[7, 1, :3]`` holds
    ``kmax``, 1.0 and (written by each call) the mean offset; ``[8, 0, s]`` and ``[8,
    1, s]`` are the flat indices into this array of state ``s``'s basis and integral
    (plane 2-5 entries of its drum and order, or the 1.0 and the mean offset of a step
    state), so the states are filled by two gathers, without branches.
    """
    n_f = order_of.shape[0]
    kmax = 0
    for s in range(n_f):
        kmax = max(kmax, order_of[s])
    width = max(kmax + 1, n_f, 3)
    work = np.zeros((9, 2, width))
    for s in range(n_f):
        work[7, 0, order_of[s]] = 1.0
    work[7, 1, _W_KMAX] = kmax
    work[7, 1, _W_ONE] = 1.0
    one = (7 * 2 + 1) * width + _W_ONE
    tbar = (7 * 2 + 1) * width + _W_TBAR
    for s in range(n_f):
        d = drum_of[force_of[s]]
        k = order_of[s]
        if kind_of[s] == 0:
            work[8, 0, s], work[8, 1, s] = one, tbar
        elif kind_of[s] == 1:
            work[8, 0, s] = (2 * 2 + d) * width + k
            work[8, 1, s] = (4 * 2 + d) * width + k
        else:
            work[8, 0, s] = (3 * 2 + d) * width + k
            work[8, 1, s] = (5 * 2 + d) * width + k
    return work


@_jit
def compact_rows(theta: np.ndarray, omega: np.ndarray, tau: float, force_of: np.ndarray,
                 order_of: np.ndarray, kind_of: np.ndarray, drum_of: np.ndarray,
                 hf: np.ndarray, jf: np.ndarray, work: np.ndarray) -> None:
    """Fill ``hf`` (basis at ``t + tau``) and ``jf`` (its integral from ``t`` to ``t + tau``).

    ``theta``, ``omega``: drum angles and speeds at the step time (left, right). One
    sample of :func:`averaged_rows` (``work`` from :func:`rows_work`; its last plane
    holds the offset).
    """
    work[6, 0, 0] = tau
    averaged_rows(theta, omega, work[6, 0], 1, force_of, order_of, kind_of, drum_of, hf, jf,
                  work)


@_jit
def averaged_rows(theta: np.ndarray, omega: np.ndarray, taus: np.ndarray, n_s: int,
                  force_of: np.ndarray, order_of: np.ndarray, kind_of: np.ndarray,
                  drum_of: np.ndarray, hbar: np.ndarray, jbar: np.ndarray,
                  work: np.ndarray) -> float:
    """:func:`compact_rows` averaged over the samples at offsets ``taus[:n_s]``.

    Fills ``hbar`` (the basis, averaged) and ``jbar`` (its integral from the step time,
    averaged); returns the mean offset. The harmonics are averaged per drum and order
    first (two trigonometric calls per drum and sample, the rest by the angle-addition
    recurrence), then spread over the states once: one pass over the states instead of
    one per sample. ``work`` (:func:`rows_work`) is scratch.
    """
    # planes of work: 0, 1 cos(k theta), sin(k theta) at the step time; 2, 3 the mean
    # cos(k theta(tau_i)), sin; 4, 5 the mean of their integrals, small-angle cases summed
    # apart from the closed forms below (indexed in place: a view costs an atomic
    # reference count). Planes 2-5 are summed only at the orders some state has
    # (work[7, 0, k], :func:`rows_work`): the recurrence passes through the others.
    kmax = int(work[7, 1, _W_KMAX])
    for q in range(2, 6):
        for d in range(2):
            for k in range(kmax + 1):
                work[q, d, k] = 0.0
    tbar = 0.0
    for i in range(n_s):
        tbar += taus[i]
    tbar /= n_s
    for d in range(2):
        ca0, sa0 = np.cos(theta[d]), np.sin(theta[d])
        work[0, d, 0], work[1, d, 0] = 1.0, 0.0
        for k in range(1, kmax + 1):
            work[0, d, k] = work[0, d, k - 1] * ca0 - work[1, d, k - 1] * sa0
            work[1, d, k] = work[1, d, k - 1] * ca0 + work[0, d, k - 1] * sa0
        for i in range(n_s):
            tau = taus[i]
            a1 = theta[d] + omega[d] * tau
            ca1, sa1 = np.cos(a1), np.sin(a1)
            c1, s1 = 1.0, 0.0
            for k in range(1, kmax + 1):
                c1, s1 = c1 * ca1 - s1 * sa1, s1 * ca1 + c1 * sa1
                if work[7, 0, k] == 0.0:
                    continue
                work[2, d, k] += c1
                work[3, d, k] += s1
                w = k * omega[d]
                if abs(w * tau) < 1e-6:
                    work[4, d, k] += 0.5 * tau * (work[0, d, k] + c1)
                    work[5, d, k] += 0.5 * tau * (work[1, d, k] + s1)
                else:
                    work[4, d, k] += (s1 - work[1, d, k]) / w
                    work[5, d, k] += -(c1 - work[0, d, k]) / w
        for k in range(1, kmax + 1):
            if work[7, 0, k] != 0.0:
                for q in range(2, 6):
                    work[q, d, k] /= n_s
    # the states: step states 1 and tbar, harmonics their drum's and order's sums
    work[7, 1, _W_TBAR] = tbar
    flat = work.ravel()
    for s in range(force_of.shape[0]):
        hbar[s] = flat[int(work[8, 0, s])]
        jbar[s] = flat[int(work[8, 1, s])]
    return tbar


@_jit
def add_by_force(h: np.ndarray, x: np.ndarray, force_of: np.ndarray, y: np.ndarray) -> None:
    """``y[force_of[s]] += h[s] * x[s]`` over the states ``s``, in state order.

    A design's states come grouped by force (:meth:`model.shaping.ShapingDesign.layout`),
    so each force's terms are summed in a local variable and added to ``y`` once: the
    same sum, term by term, as adding each into ``y`` (which waits for the previous
    store on every term).
    """
    n_s = force_of.shape[0]
    s = 0
    while s < n_s:
        j = force_of[s]
        acc = 0.0
        while s < n_s and force_of[s] == j:
            acc += h[s] * x[s]
            s += 1
        y[j] += acc


@_jit
def forces_from_state(x_f: np.ndarray, hf: np.ndarray, force_of: np.ndarray) -> np.ndarray:
    y = np.zeros(8)
    for s in range(x_f.shape[0]):
        y[force_of[s]] += hf[s] * x_f[s]
    return y


@_jit
def mm_into(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """``out = A @ B`` for the small (7 x k) model matrices without a BLAS call (zeros of
    ``A`` skipped: the model Jacobians are sparse)."""
    n, k = A.shape
    m = B.shape[1]
    out.fill(0.0)
    for i in range(n):
        for t in range(k):
            a = A[i, t]
            if a != 0.0:
                for j in range(m):
                    out[i, j] += a * B[t, j]


@_jit
def plant_maps(theta_p: np.ndarray, pv: np.ndarray, s_f: float, Minv: np.ndarray,
               B: np.ndarray, G: np.ndarray) -> None:
    r"""The state-independent part of the linearised plant at a step, in place:
    :math:`M^{-1}`, :math:`B = M^{-1}\partial f_p/\partial y_f` and
    :math:`G = M^{-1}\partial f_p/\partial u` (Eq. 4, 6; :math:`f_p`, Eq. 7, is linear in
    :math:`y_f` and :math:`u`). One 7 x 7 inversion per step serves the measurement
    update at the step and the transition that leaves it."""
    Minv[:, :] = np.linalg.inv(_plant.mass_matrix(theta_p, pv))
    _, dfdy, dfdu = _plant.rhs_jacobians(np.zeros(N_P), theta_p, pv, s_f, False)
    mm_into(Minv, dfdy, B)
    mm_into(Minv, dfdu, G)


@_jit
def plant_drift(x_p: np.ndarray, theta_p: np.ndarray, pv: np.ndarray, s_f: float,
                u: np.ndarray, Minv: np.ndarray, A: np.ndarray, f0: np.ndarray) -> None:
    r"""The state-dependent part, in place: :math:`A = M^{-1}\partial f_p/\partial x_p` at
    ``x_p`` and the force-free accelerations :math:`f_0 = M^{-1} f_p(x_p, 0, u)`."""
    dfdx, _, _ = _plant.rhs_jacobians(x_p, theta_p, pv, s_f, False)
    f = _plant.rhs(x_p, np.zeros(8), u, theta_p, pv, s_f, False)
    mm_into(Minv, dfdx, A)
    for i in range(N_P):
        acc = 0.0
        for j in range(N_P):
            acc += Minv[i, j] * f[j]
        f0[i] = acc


@_jit
def model_jacobians(x_p: np.ndarray, theta_p: np.ndarray, pv: np.ndarray, s_f: float,
                    u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, G, f0)`` of the paper's model (:func:`plant_maps`, :func:`plant_drift`)."""
    Minv = np.empty((N_P, N_P))
    A = np.empty((N_P, N_P))
    B = np.empty((N_P, 8))
    G = np.empty((N_P, 6))
    f0 = np.empty(N_P)
    plant_maps(theta_p, pv, s_f, Minv, B, G)
    plant_drift(x_p, theta_p, pv, s_f, u, Minv, A, f0)
    return A, B, G, f0


@_jit
def common_step_noise(x_f: np.ndarray, q_f: np.ndarray, common_idx: np.ndarray,
                      common: np.ndarray, Qd: np.ndarray) -> bool:
    r"""The drums' common-mode step noise (:attr:`EkfNoise.step_common`), in place.

    ``common_idx[g]`` are the step states of drum ``g``'s coupled loads (F_y, T_c:
    ``engine.COMMON_LOADS``;
    -1: none), ``common = (rho, floor)``. The block of those states' process noise
    becomes :math:`(1 - \rho)\,\mathrm{diag}(q) + \rho\,(\sum q)\,u u^T` with
    :math:`u = m / \sqrt{|m|^2 + m_0^2}`, ``m`` the steps' current values and
    :math:`m_0` the floor: a share ``rho`` of the walks moves the drum's loads together,
    in proportion to their levels (the chip's resistance scales every pick's force
    alike). ``Qd[g]`` is that block less ``diag(q_f)`` (positive semidefinite as a
    whole: :math:`|u| < 1`). Returns False (``Qd`` untouched) when ``rho`` is 0.
    """
    rho = common[0]
    if rho == 0.0:
        return False
    floor2 = common[1] * common[1]
    w = common_idx.shape[1]
    for g in range(common_idx.shape[0]):
        if common_idx[g, 0] < 0:
            continue
        norm2 = floor2
        qsum = 0.0
        for a in range(w):
            s = common_idx[g, a]
            norm2 += x_f[s] * x_f[s]
            qsum += q_f[s]
        for a in range(w):
            sa = common_idx[g, a]
            for b in range(a + 1):      # one triangle, mirrored: Qd[g] exactly symmetric
                sb = common_idx[g, b]
                v = rho * qsum * x_f[sa] * x_f[sb] / norm2
                if a == b:
                    v -= rho * q_f[sa]
                Qd[g, a, b] = v
                Qd[g, b, a] = v
    return True


@_jit
def discretise(x_p: np.ndarray, x_f: np.ndarray, A: np.ndarray, B: np.ndarray,
               f0: np.ndarray, theta: np.ndarray, omega: np.ndarray, dt: float,
               force_of: np.ndarray, order_of: np.ndarray, kind_of: np.ndarray,
               drum_of: np.ndarray, q_f: np.ndarray, Qc_p: np.ndarray,
               x_next: np.ndarray, Phi_pp: np.ndarray, Phi_pf: np.ndarray, Q_pp: np.ndarray,
               Q_pf: np.ndarray, Bt: np.ndarray, jf: np.ndarray, hf: np.ndarray,
               Adt: np.ndarray, Bf: np.ndarray, Jf: np.ndarray, M: np.ndarray,
               work: np.ndarray, common_idx: np.ndarray, common: np.ndarray,
               Qd: np.ndarray) -> None:
    r"""Discretised augmented model over one step (physical units), in place.

    Fills ``x_next, Phi_pp, Phi_pf, Q_pp, Q_pf, Bt, jf`` (:func:`transition` describes
    them) and ``Qd`` (:func:`common_step_noise`, from ``x_f``) from the plant's
    linearisation ``A, B, f0`` at the step; ``hf, Adt, Bf, Jf, M`` and ``work``
    (:func:`rows_work`) are scratch.
    """
    n_f = x_f.shape[0]
    use_common = common_step_noise(x_f, q_f, common_idx, common, Qd)
    compact_rows(theta, omega, dt, force_of, order_of, kind_of, drum_of, hf, jf, work)
    # jf = J(dt); then hf = H_f at mid-step (its J(dt/2), not needed, goes to Jf[0],
    # which is filled below)
    compact_rows(theta, omega, 0.5 * dt, force_of, order_of, kind_of, drum_of, hf, Jf[0],
                 work)
    for i in range(N_P):
        for s in range(n_f):
            b = B[i, force_of[s]]
            Bf[i, s] = b * hf[s]        # B H_f at mid-step
            Jf[i, s] = b * jf[s]        # B J(dt)
    for i in range(N_P):
        for j in range(N_P):
            Adt[i, j] = A[i, j] * dt
    mm_into(Adt, Adt, M[:, :N_P])
    for i in range(N_P):
        for j in range(N_P):
            Phi_pp[i, j] = ((1.0 if i == j else 0.0) + Adt[i, j]) + 0.5 * M[i, j]
    mm_into(Adt, Jf, M)
    for i in range(N_P):
        for s in range(n_f):
            Phi_pf[i, s] = Jf[i, s] + 0.5 * M[i, s]
    mm_into(Adt, B, M[:, :8])
    for i in range(N_P):
        for j in range(8):
            Bt[i, j] = B[i, j] + 0.5 * M[i, j]
    for i in range(N_P):
        acc = 0.0
        for t in range(N_P):
            a = Adt[i, t]
            if a != 0.0:
                acc += a * f0[t]
        x_next[i] = (x_p[i] + dt * f0[i]) + 0.5 * dt * acc
        acc = 0.0
        for s in range(n_f):
            acc += Jf[i, s] * x_f[s]
        x_next[i] += acc
    c_pf = 0.5 * dt * dt
    c_pp = dt ** 3 / 3.0
    for i in range(N_P):
        for s in range(n_f):
            Q_pf[i, s] = Bf[i, s] * (q_f[s] * c_pf)
    # Q_pp = Qc_p dt + (B_f q_f) B_f^T dt^3 / 3, the 7 x 7 products as independent sums
    for i in range(N_P):
        for j in range(N_P):
            M[i, j] = 0.0
        for s in range(n_f):
            a = Bf[i, s] * q_f[s]
            if a != 0.0:
                for j in range(N_P):
                    M[i, j] += a * Bf[j, s]
    if use_common:   # the drums' step blocks are Q_d + diag(q_f) there
        w = common_idx.shape[1]
        for g in range(common_idx.shape[0]):
            if common_idx[g, 0] < 0:
                continue
            for a_ in range(w):
                sa = common_idx[g, a_]
                for b_ in range(w):
                    sb = common_idx[g, b_]
                    qd = Qd[g, a_, b_]
                    for i in range(N_P):
                        v = Bf[i, sa] * qd
                        Q_pf[i, sb] += v * c_pf
                        for j in range(N_P):
                            M[i, j] += v * Bf[j, sb]
    for i in range(N_P):
        for j in range(N_P):
            Q_pp[i, j] = Qc_p[i, j] * dt + M[i, j] * c_pp


@_jit
def transition(x_p: np.ndarray, x_f: np.ndarray, theta_p: np.ndarray, s_f: float,
               u_mid: np.ndarray, theta: np.ndarray, omega: np.ndarray, dt: float,
               pv: np.ndarray, force_of: np.ndarray, order_of: np.ndarray,
               kind_of: np.ndarray, drum_of: np.ndarray, q_f: np.ndarray,
               Qc_p: np.ndarray, common_idx: np.ndarray, common: np.ndarray,
               Qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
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

    The compiled filter calls :func:`discretise` on preallocated arrays instead; this
    allocating form serves the reference engine.
    """
    n_f = x_f.shape[0]
    A, B, _, f0 = model_jacobians(x_p, theta_p, pv, s_f, u_mid)
    x_next = np.empty(N_P)
    Phi_pp = np.empty((N_P, N_P))
    Phi_pf = np.empty((N_P, n_f))
    Q_pp = np.empty((N_P, N_P))
    Q_pf = np.empty((N_P, n_f))
    Bt = np.empty((N_P, 8))
    jf = np.empty(n_f)
    discretise(x_p, x_f, A, B, f0, theta, omega, dt, force_of, order_of, kind_of, drum_of,
               q_f, Qc_p, x_next, Phi_pp, Phi_pf, Q_pp, Q_pf, Bt, jf, np.empty(n_f),
               np.empty((N_P, N_P)), np.empty((N_P, n_f)), np.empty((N_P, n_f)),
               np.empty((N_P, max(n_f, 8))),
               rows_work(force_of, order_of, kind_of, drum_of), common_idx, common, Qd)
    return x_next, Phi_pp, Phi_pf, Q_pp, Q_pf, Bt, jf


@_jit
def predict(xs: np.ndarray, P: np.ndarray, d: np.ndarray, x_next: np.ndarray,
            Phi_pp: np.ndarray, Phi_pf: np.ndarray, Q_pp: np.ndarray, Q_pf: np.ndarray,
            q_f: np.ndarray, dt: float, Bt: np.ndarray, jf: np.ndarray,
            force_of: np.ndarray, top: np.ndarray, JP: np.ndarray, rows: np.ndarray,
            pp: np.ndarray, use_common: bool, common_idx: np.ndarray,
            Qd: np.ndarray) -> None:
    r"""Structured covariance prediction :math:`P \leftarrow \Phi P \Phi^T + Q` in scaled
    coordinates, in place on the full ``P`` (n, n).

    With :math:`\Phi = [[\Phi_{pp}, \Phi_{pf}], [0, I]]` only the 7 plant rows and
    columns change. The new plant rows are :math:`R = \Phi_{top} P` and, ``P`` being
    symmetric, the new plant columns below the plant block are :math:`R_{:, f}^T`; only
    the 7 x 7 block needs :math:`R\,\Phi_{top}^T`. :math:`\Phi_{pf} = B_t J` (each
    force's states share a column of ``Bt``: :func:`transition`), so
    :math:`\Phi_{pf} P_{f:} = B_t (J P_{f:})` with :math:`J P_{f:}` an (8, n) sum over
    each force's states: about :math:`(n_f + 7 \cdot 15) n` multiply-adds instead of
    the :math:`14 n^2` of two dense products. Fills ``top`` (7, n) with the scaled
    :math:`\Phi_{top}` (the smoother keeps it); ``JP`` (8, n), ``rows`` (7, n) and
    ``pp`` (7, 7) are scratch. ``P`` stays exactly symmetric.
    """
    n = P.shape[0]
    n_f = n - N_P
    for i in range(N_P):
        for j in range(N_P):
            top[i, j] = Phi_pp[i, j] * d[j] / d[i]
        for j in range(n_f):
            top[i, N_P + j] = Phi_pf[i, j] * d[N_P + j] / d[i]
    # JP[j, :] = sum over the states s of force j of jf[s] df[s] P[7 + s, :]
    JP.fill(0.0)
    for s in range(n_f):
        g = jf[s] * d[N_P + s]
        j = force_of[s]
        for c in range(n):
            JP[j, c] += g * P[N_P + s, c]
    rows.fill(0.0)
    for i in range(N_P):
        for t in range(N_P):
            a = top[i, t]
            for c in range(n):
                rows[i, c] += a * P[t, c]
        for j in range(8):
            b = Bt[i, j] / d[i]
            if b != 0.0:
                for c in range(n):
                    rows[i, c] += b * JP[j, c]
    # the plant block: rows @ top.T (7 x 7; seven sums side by side), symmetrised, plus Q
    pp.fill(0.0)
    for i in range(N_P):
        for c in range(n):
            a = rows[i, c]
            for j in range(N_P):
                pp[i, j] += a * top[j, c]
    for i in range(N_P):
        for j in range(i + 1):
            v = 0.5 * (pp[i, j] + pp[j, i]) + Q_pp[i, j] / (d[i] * d[j])
            P[i, j] = v
            P[j, i] = v
    for i in range(N_P):
        for j in range(n_f):
            v = rows[i, N_P + j] + Q_pf[i, j] / (d[i] * d[N_P + j])
            P[i, N_P + j] = v
            P[N_P + j, i] = v
    for s in range(n_f):
        P[N_P + s, N_P + s] += q_f[s] * dt / (d[N_P + s] * d[N_P + s])
    if use_common:   # the drums' step blocks (common_step_noise); Qd is symmetric
        for g in range(common_idx.shape[0]):
            if common_idx[g, 0] < 0:
                continue
            for a in range(common_idx.shape[1]):
                sa = N_P + common_idx[g, a]
                for b in range(common_idx.shape[1]):
                    sb = N_P + common_idx[g, b]
                    P[sa, sb] += Qd[g, a, b] * dt / (d[sa] * d[sb])
    for i in range(N_P):
        xs[i] = x_next[i] / d[i]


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
    R = (V * w) @ V.T
    for r in range(n):          # one triangle, mirrored: exactly symmetric on any BLAS
        for c in range(r + 1):
            P[r, c] = R[r, c]
            P[c, r] = R[r, c]
    return True


@_jit
def solve_lower_rows(L: np.ndarray, X: np.ndarray, m: int) -> None:
    """``X[:m] <- L^-1 X[:m]`` for lower-triangular ``L`` (m, m), by forward substitution
    on whole rows (each step an axpy over the columns)."""
    k = X.shape[1]
    for i in range(m):
        for j in range(i):
            lij = L[i, j]
            if lij != 0.0:
                for c in range(k):
                    X[i, c] -= lij * X[j, c]
        inv = 1.0 / L[i, i]
        for c in range(k):
            X[i, c] *= inv


@_jit
def solve_lower_vec(L: np.ndarray, v: np.ndarray, a: int, b: int, out: np.ndarray) -> float:
    """``out[:b-a] = L^-1 v[a:b]`` by forward substitution; returns its squared norm."""
    nis = 0.0
    for i in range(b - a):
        acc = v[a + i]
        for j in range(i):
            acc -= L[i, j] * out[j]
        out[i] = acc / L[i, i]
        nis += out[i] * out[i]
    return nis


@_jit
def downdate(P: np.ndarray, WT: np.ndarray, m: int, G: np.ndarray) -> None:
    r""":math:`P \leftarrow P - W W^T` for ``WT`` :math:`= W^T` (m, n), in place.

    :math:`W W^T` by one BLAS product into the scratch ``G`` (n, n); its lower triangle is
    subtracted from ``P``'s and mirrored into the upper one, so ``P`` stays exactly
    symmetric whatever order the BLAS sums an entry's ``m`` terms in (kernels differ by
    processor and thread count, and an entry and its mirror may round apart). The mirror
    costs about 1 us at n = 111 beside the product's 16 us.
    """
    n = P.shape[0]
    np.dot(WT[:m].T, WT[:m], G)
    for r in range(n):
        for c in range(r + 1):
            v = P[r, c] - G[r, c]
            P[r, c] = v
            P[c, r] = v


#: Planes of the products array of :func:`measurement_maps`.
HX_A, HX_B, HX_G, C_A, C_B, C_G = 0, 1, 2, 3, 4, 5


@_jit
def measurement_maps(x_p: np.ndarray, theta_p: np.ndarray, pv: np.ndarray, s_f: float,
                     A: np.ndarray, B: np.ndarray, G: np.ndarray, prods: np.ndarray) -> tuple[
                         np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                         np.ndarray]:
    r"""Everything :func:`measurement_rows` needs at a step, computed once per step.

    Returns the measurement maps, Eq. (22) ``Hx``, Eq. (24) ``D_y, D_u`` and Eq.
    (26)-(32) ``C, q, dq``. The velocity and accelerometer rows need ``Hx`` and ``C``
    times the plant's linearisation ``A, B, G`` at the (prior) state: those products are
    formed here, not per channel, into the planes of ``prods`` (6, 8, 8): ``HX_A,
    HX_B, HX_G, C_A, C_B, C_G`` (one array: each array passed on costs reference
    counting).
    """
    Hx = _meas.h_x_jacobian(theta_p)
    D_y, D_u = _meas.h_eps_jacobians(theta_p, pv, s_f)
    C, q, dq = _meas.accel_map(x_p, theta_p, pv)
    mm_into(Hx, A, prods[HX_A])
    mm_into(Hx, B, prods[HX_B])
    mm_into(Hx, G, prods[HX_G])
    mm_into(C, A, prods[C_A])
    mm_into(C, B, prods[C_B])
    mm_into(C, G, prods[C_G])
    return Hx, D_y, D_u, C, q, dq


@_jit
def measurement_rows(x_p: np.ndarray, x_f: np.ndarray, u_k: np.ndarray, u_rate: np.ndarray,
                     theta: np.ndarray, omega: np.ndarray, force_of: np.ndarray,
                     order_of: np.ndarray, kind_of: np.ndarray, drum_of: np.ndarray,
                     kinds: np.ndarray, n_kinds: int, taus: np.ndarray, n_s: int,
                     strain_gain: np.ndarray, B: np.ndarray, G: np.ndarray,
                     f0_k: np.ndarray, Hx: np.ndarray, D_y: np.ndarray, D_u: np.ndarray,
                     C: np.ndarray, q: np.ndarray, dq: np.ndarray, prods: np.ndarray,
                     hbar: np.ndarray, jbar: np.ndarray, work: np.ndarray,
                     vec: np.ndarray, Hrow: np.ndarray, hpred: np.ndarray, Jrow: np.ndarray,
                     Frow: np.ndarray) -> None:
    r"""Averaged measurement rows of one channel group in a step (physical units).

    ``kinds[:n_kinds]`` are row kinds (indices into MEASUREMENT_NAMES), ``taus[:n_s]``
    the sample offsets from the step time; ``B, G, f0_k`` the plant's linearisation and
    ``Hx, ..., prods`` the measurement maps at the step (:func:`measurement_maps`);
    ``hbar, jbar`` (n_f), ``work`` (:func:`rows_work`) and ``vec`` (3, 8) are scratch.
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
    tbar = averaged_rows(theta, omega, taus, n_s, force_of, order_of, kind_of, drum_of,
                         hbar, jbar, work)
    # vec[0]: force-free accelerations at the inputs at the samples' mean time (linear
    # in u), f0(u_k) + tbar G u_rate; vec[1]: the forces y_bar; vec[2]: B y_bar
    # (sums in local variables: a sum kept in an array entry waits for its own store
    # on every term)
    vec.fill(0.0)
    for i in range(N_P):
        acc = f0_k[i]
        for c in range(6):
            acc += tbar * G[i, c] * u_rate[c]
        vec[0, i] = acc
    add_by_force(hbar, x_f, force_of, vec[1])
    for t in range(8):
        a = vec[1, t]
        if a != 0.0:
            for i in range(N_P):
                vec[2, i] += a * B[i, t]
    for r in range(n_kinds):
        kind = kinds[r]
        if kind < 7:
            # velocity at the samples: x_p + tau f0 + B J(tau) x_f (averaged)
            pred = 0.0
            acc = 0.0
            for c in range(N_P):
                pred += Hx[kind, c] * x_p[c]
                acc += Hx[kind, c] * vec[0, c]
            pred += tbar * acc
            for s in range(n_f):
                v = prods[HX_B, kind, force_of[s]] * jbar[s]
                Hrow[r, N_P + s] = v
                pred += v * x_f[s]
            for c in range(N_P):
                Hrow[r, c] = Hx[kind, c] + tbar * prods[HX_A, kind, c]
            hpred[r] = pred
            for c in range(6):
                Jrow[r, c] = tbar * prods[HX_G, kind, c]
            for c in range(8):
                Frow[r, c] = tbar * prods[HX_B, kind, c]
        elif kind < 10:
            k = kind - 7
            g = strain_gain[k]
            for c in range(N_P):
                Hrow[r, c] = 0.0
            for s in range(n_f):
                Hrow[r, N_P + s] = D_y[k, force_of[s]] * hbar[s] / g
            pred = 0.0
            for c in range(8):
                pred += D_y[k, c] * vec[1, c]
            acc = 0.0
            for c in range(6):
                acc += D_u[k, c] * (u_k[c] + tbar * u_rate[c])
            hpred[r] = (pred + acc) / g
            for c in range(6):
                Jrow[r, c] = D_u[k, c] / g
            for c in range(8):
                Frow[r, c] = D_y[k, c] / g
        else:
            k = kind - 10
            for c in range(N_P):
                Hrow[r, c] = prods[C_A, k, c] + dq[k, c]
            for s in range(n_f):
                Hrow[r, N_P + s] = prods[C_B, k, force_of[s]] * hbar[s]
            pred = 0.0
            acc = 0.0
            for c in range(N_P):
                pred += C[k, c] * vec[0, c]
                acc += C[k, c] * vec[2, c]
            hpred[r] = pred + acc + q[k]
            for c in range(6):
                Jrow[r, c] = prods[C_G, k, c]
            for c in range(8):
                Frow[r, c] = prods[C_B, k, c]


@_jit
def innovation_cov(H: np.ndarray, HP: np.ndarray, J: np.ndarray, m: int) -> np.ndarray:
    r""":math:`S = H P H^T + J J^T + I` (whitened rows) from ``HP`` = H P, with
    :math:`J = [J_u, J_f]` the rows' input and broadband-force noise (m, 14)."""
    S = np.dot(HP[:m], H[:m].T)
    S += np.dot(J[:m], J[:m].T)
    for r in range(m):
        S[r, r] += 1.0
    return S


@_jit
def run_filter(
    k0: int, k1: int, first: bool,
    xs: np.ndarray, P: np.ndarray, d: np.ndarray,
    dt: float, theta_p: np.ndarray, s_f: np.ndarray, u_mid: np.ndarray, u_k: np.ndarray,
    drum_theta: np.ndarray, drum_omega: np.ndarray,
    theta_p0: np.ndarray, s_f0: float, u_mid0: np.ndarray, drum_theta0: np.ndarray,
    drum_omega0: np.ndarray, pv: np.ndarray,
    force_of: np.ndarray, order_of: np.ndarray, kind_of: np.ndarray, drum_of: np.ndarray,
    q_f: np.ndarray, Qc_p: np.ndarray, common_idx: np.ndarray, common: np.ndarray,
    step_ptr: np.ndarray, obs_group: np.ndarray, obs_tau: np.ndarray, obs_z: np.ndarray,
    group_kinds: np.ndarray, group_nk: np.ndarray, kind_sd: np.ndarray,
    strain_gain: np.ndarray, gate: np.ndarray, u_var: np.ndarray, f_var: np.ndarray,
    max_gated: int, gate_run: np.ndarray, u_rate: np.ndarray,
    out_y: np.ndarray, out_sig: np.ndarray, out_nis: np.ndarray, out_m: np.ndarray,
    out_gated: np.ndarray, gated_count: np.ndarray,
    store: bool, st_x: np.ndarray, st_hP: np.ndarray, st_top: np.ndarray, st_W: np.ndarray,
    st_Hw: np.ndarray, st_e: np.ndarray, st_m: np.ndarray, st_hf: np.ndarray,
) -> None:
    r"""Run the filter over steps ``[k0, k1)`` in place on ``(xs, P)``.

    On entry ``(xs, P)`` is the posterior at step ``k0 - 1`` (or, with ``first``, the prior
    at step ``k0``); ``theta_p0 .. drum_omega0`` are the inputs at step ``k0 - 1``, where
    the transition into step ``k0`` starts. Outputs (forces, 1-sigma, NIS, rows used, gated
    groups) are written at the step indices; with ``store`` the priors and update factors
    are kept for the smoother (:func:`run_backward`): the prior ``st_x``, :math:`h^T P^-`
    (8, n) in ``st_hP`` with ``h`` the forces' output rows (the smoother needs the forces,
    not the whole state: ``P^-`` itself is not kept), :math:`W^T = L^{-1} H P^-` in
    ``st_W[j, :m]`` and :math:`H_w = L^{-1} H` in ``st_Hw[j, :m]`` (m, n).

    Every array of the step loop is allocated here, once: allocation and array views
    inside the loop (reference counting is atomic) cost as much as the algebra. The
    update is :math:`HP^-` (one BLAS product, ``P`` symmetric), :math:`S`, its Cholesky
    factor ``L``, :math:`W^T = L^{-1} H P^-` by forward substitution and
    :math:`P \leftarrow P - W W^T` (:func:`downdate`).
    """
    n = P.shape[0]
    n_f = n - N_P
    m_max = MAX_ROWS
    H = np.zeros((m_max, n))        # whitened rows of the step ...
    HP = np.zeros((m_max, n))       # ... times P, then W^T
    GG = np.empty((n, n))           # W W^T
    z = np.zeros(m_max)
    J = np.zeros((m_max, 14))       # the rows' input (6) and broadband-force (8) noise
    Hg = np.zeros((3, n))
    hg = np.zeros(3)
    Jg = np.zeros((3, 6))
    Fg = np.zeros((3, 8))
    Lg = np.zeros((3, 3))
    eg = np.zeros(3)
    taus = np.zeros(64)
    zsum = np.zeros(3)
    hf = np.empty(n_f)
    jf = np.empty(n_f)
    hk = np.empty(n_f)              # the forces' output basis at the step time
    hbar = np.empty(n_f)
    jbar = np.empty(n_f)
    work = rows_work(force_of, order_of, kind_of, drum_of)
    vec = np.empty((3, 8))
    prods = np.empty((6, 8, 8))
    x_p = np.empty(N_P)
    x_f = np.empty(n_f)
    # the plant's linearisation (plant_maps, plant_drift) and the discretised model
    Minv = np.empty((N_P, N_P))
    A = np.empty((N_P, N_P))
    B = np.empty((N_P, 8))
    G = np.empty((N_P, 6))
    f0 = np.empty(N_P)
    x_next = np.empty(N_P)
    Phi_pp = np.empty((N_P, N_P))
    Phi_pf = np.empty((N_P, n_f))
    Q_pp = np.empty((N_P, N_P))
    Q_pf = np.empty((N_P, n_f))
    Bt = np.empty((N_P, 8))
    Adt = np.empty((N_P, N_P))
    Bf = np.empty((N_P, n_f))
    Jf = np.empty((N_P, n_f))
    Mw = np.empty((N_P, max(n_f, 8)))
    top = np.zeros((N_P, n))
    JP = np.empty((8, n))
    rows = np.empty((N_P, n))
    pp = np.empty((N_P, N_P))
    grp_start = np.zeros(16, dtype=np.int64)
    grp_len = np.zeros(16, dtype=np.int64)
    grp_id = np.zeros(16, dtype=np.int64)
    keep = np.ones(m_max, dtype=np.bool_)
    force_start = np.zeros(9, dtype=np.int64)   # the states of force j: [start_j, start_j+1)
    for s in range(n_f):
        force_start[force_of[s] + 1] = s + 1
    sq_u = np.sqrt(u_var)
    sq_f = np.sqrt(f_var)
    Qd = np.zeros((common_idx.shape[0], common_idx.shape[1], common_idx.shape[1]))
    use_common = common[0] != 0.0
    for k in range(k0, k1):
        if first and k == k0:
            top.fill(0.0)
            for i in range(N_P):
                top[i, i] = 1.0
        else:
            # The transition from step k - 1 (given as the *0 inputs at k == k0). Minv,
            # B, G of step k - 1 are still those of the previous iteration's update,
            # except at the first step.
            for i in range(N_P):
                x_p[i] = xs[i] * d[i]
            for s in range(n_f):
                x_f[s] = xs[N_P + s] * d[N_P + s]
            if k == k0:
                plant_maps(theta_p0, pv, s_f0, Minv, B, G)
                plant_drift(x_p, theta_p0, pv, s_f0, u_mid0, Minv, A, f0)
                discretise(x_p, x_f, A, B, f0, drum_theta0, drum_omega0, dt,
                           force_of, order_of, kind_of, drum_of, q_f, Qc_p, x_next, Phi_pp,
                           Phi_pf, Q_pp, Q_pf, Bt, jf, hf, Adt, Bf, Jf, Mw, work,
                           common_idx, common, Qd)
            else:
                plant_drift(x_p, theta_p[k - 1], pv, s_f[k - 1], u_mid[k - 1], Minv, A, f0)
                discretise(x_p, x_f, A, B, f0, drum_theta[k - 1], drum_omega[k - 1], dt,
                           force_of, order_of, kind_of, drum_of, q_f, Qc_p, x_next, Phi_pp,
                           Phi_pf, Q_pp, Q_pf, Bt, jf, hf, Adt, Bf, Jf, Mw, work,
                           common_idx, common, Qd)
            predict(xs, P, d, x_next, Phi_pp, Phi_pf, Q_pp, Q_pf, q_f, dt, Bt, jf,
                    force_of, top, JP, rows, pp, use_common, common_idx, Qd)
        compact_rows(drum_theta[k], drum_omega[k], 0.0, force_of, order_of, kind_of,
                     drum_of, hk, hbar, work)
        if store:
            j = k - k0
            st_x[j] = xs
            st_top[j] = top
            st_hf[j] = hk
            # (P h)^T = h^T P: each force's output row times the rows of its states
            for jf_ in range(8):
                for c in range(n):
                    st_hP[j, jf_, c] = 0.0
            for s in range(n_f):
                h = hk[s] * d[N_P + s]
                jf_ = force_of[s]
                for c in range(n):
                    st_hP[j, jf_, c] += h * P[N_P + s, c]
        # --- gather the averaged, whitened rows of every channel group of this step
        for i in range(N_P):
            x_p[i] = xs[i] * d[i]
        for s in range(n_f):
            x_f[s] = xs[N_P + s] * d[N_P + s]
        plant_maps(theta_p[k], pv, s_f[k], Minv, B, G)
        m = 0
        n_groups = 0
        if step_ptr[k + 1] > step_ptr[k]:
            plant_drift(x_p, theta_p[k], pv, s_f[k], u_k[k], Minv, A, f0)
            Hx, D_y, D_u, C, q, dq = measurement_maps(x_p, theta_p[k], pv, s_f[k], A, B, G,
                                                      prods)
        i = step_ptr[k]
        end = step_ptr[k + 1]
        while i < end:
            g = obs_group[i]
            n_s = 0
            zsum.fill(0.0)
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
            measurement_rows(x_p, x_f, u_k[k], u_rate[k], drum_theta[k], drum_omega[k],
                             force_of, order_of, kind_of, drum_of, group_kinds[g], nk,
                             taus, n_s, strain_gain, B, G, f0, Hx, D_y, D_u, C, q, dq,
                             prods, hbar, jbar, work, vec, Hg, hg, Jg, Fg)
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
                    J[m, c] = Jg[r, c] * sq_u[c] / sd
                for c in range(8):
                    J[m, 6 + c] = Fg[r, c] * sq_f[c] / sd
                m += 1
            if m > m_group:
                grp_start[n_groups] = m_group
                grp_len[n_groups] = m - m_group
                grp_id[n_groups] = g
                n_groups += 1
        out_gated[k] = 0
        m_used = 0
        if m > 0:
            np.dot(H[:m], P, HP[:m])                # (m, n) = H P = (P H^T)^T
            S = innovation_cov(H, HP, J, m)
            # --- outlier gating per channel group on the normalised innovation
            keep[:m] = True
            n_keep = m
            damaged = False
            rescale = False
            for gi in range(n_groups):
                a = grp_start[gi]
                b = a + grp_len[gi]
                if not cholesky_ok(S[a:b, a:b], Lg[: b - a, : b - a]):
                    damaged = True
                    break
                nis_g = solve_lower_vec(Lg, z, a, b, eg)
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
                            H[r, col] *= c
                            HP[r, col] *= c
                    rescale = True
                    out_gated[k] |= 1 << (gid + 16)
                else:
                    gate_run[gid] = 0
            if rescale and not damaged:
                S = innovation_cov(H, HP, J, m)
            if n_keep > 0 and not damaged:
                if n_keep < m:
                    # drop the gated rows: move the kept ones to the front
                    idx = np.nonzero(keep[:m])[0]
                    S = S[idx][:, idx].copy()
                    for r in range(n_keep):
                        src = idx[r]
                        z[r] = z[src]
                        for col in range(n):
                            H[r, col] = H[src, col]
                            HP[r, col] = HP[src, col]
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
                e = np.empty(m_used)
                out_nis[k] = solve_lower_vec(L, z, 0, m_used, e)     # e = L^-1 z
                solve_lower_rows(L, HP, m_used)                      # W^T = L^-1 H P
                for t in range(m_used):
                    for c in range(n):
                        xs[c] += HP[t, c] * e[t]
                downdate(P, HP, m_used, GG)
                if store:
                    j = k - k0
                    st_e[j, :m_used] = e
                    st_W[j, :m_used, :] = HP[:m_used]
                    solve_lower_rows(L, H, m_used)                   # H_w = L^-1 H
                    st_Hw[j, :m_used, :] = H[:m_used]
        if store:
            st_m[k - k0] = m_used
        out_m[k] = m_used
        if not (np.isfinite(xs).all() and np.isfinite(P[0, 0])):
            out_m[k] = -1          # diverged: the engine raises DivergedError
            return
        # --- outputs: forces and 1-sigma at the step time
        for jf_ in range(8):
            out_y[k, jf_] = 0.0
        for s in range(n_f):
            x_f[s] = xs[N_P + s] * d[N_P + s]
        add_by_force(hk, x_f, force_of, out_y[k])
        for jf_ in range(8):
            acc = 0.0
            a = force_start[jf_]
            b = force_start[jf_ + 1]
            for s in range(a, b):
                hs = hk[s] * d[N_P + s]
                for t in range(a, b):
                    acc += hs * hk[t] * d[N_P + t] * P[N_P + s, N_P + t]
            out_sig[k, jf_] = np.sqrt(max(acc, 0.0))



@_jit
def run_backward(
    n_steps: int, k0: int, lam: np.ndarray, Lam: np.ndarray, d: np.ndarray,
    force_of: np.ndarray,
    st_x: np.ndarray, st_hP: np.ndarray, st_top: np.ndarray, st_W: np.ndarray,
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

    Only the forces :math:`y = h^T x` are output, so :math:`P^-` enters through
    :math:`P^- h` alone: :math:`y^s = h^T x^- + (P^- h)^T \tilde\lambda`,
    :math:`\sigma^2 = h^T P^- h - (P^- h)^T \tilde\Lambda (P^- h)`. The stored factors are
    :func:`run_filter`'s (``st_hP[j]`` :math:`h^T P^-`, ``st_W[j, :m]`` :math:`W^T`,
    ``st_Hw[j, :m]`` :math:`H_w`).
    Both symmetric updates of ``Lam`` are written as :math:`\Lambda + X + X^T` with one
    product :math:`X`, entries ``(r, c)`` and ``(c, r)`` from the same sum: ``Lam``
    stays exactly symmetric.

    References: Bierman, *Factorization Methods for Discrete Sequential Estimation*
    (1977), ch. X; Simon, *Optimal State Estimation* (2006), Sec. 9.4.
    """
    n = lam.shape[0]
    n_f = n - N_P
    force_start = np.zeros(9, dtype=np.int64)   # the states of force j: [start_j, start_j+1)
    for s in range(n_f):
        force_start[force_of[s] + 1] = s + 1
    lam_t = np.empty(n)
    u = np.empty(MAX_ROWS)
    Wl = np.empty(MAX_ROWS)
    M_flat = np.empty(MAX_ROWS * MAX_ROWS)     # M (m, m), contiguous for BLAS
    hPl = np.empty(8)
    VT = np.empty((MAX_ROWS, n))
    YT = np.empty((MAX_ROWS, n))
    X = np.empty((n, n))
    hPL = np.empty((8, n))
    E = np.empty((N_P, n))
    R = np.empty((N_P, n))
    for j in range(n_steps - 1, -1, -1):
        m = st_m[j]
        lam_t[:] = lam
        if m > 0:
            WT = st_W[j][:m]          # C-contiguous views: BLAS without copies
            Hw = st_Hw[j][:m]
            # lam~ = lam + H_w^T (e - W^T lam)
            np.dot(WT, lam, Wl[:m])
            for t in range(m):
                u[t] = st_e[j, t] - Wl[t]
            for t in range(m):
                for c in range(n):
                    lam_t[c] += Hw[t, c] * u[t]
            # Lam~ = Lam - (Y H_w + (Y H_w)^T) with V = Lam W, M = I + W^T V and
            # Y = V - H_w^T M / 2: expands to Lam - V H_w - H_w^T V^T + H_w^T M H_w, the
            # quadratic form above; two n^2 m products instead of three
            np.dot(WT, Lam, VT[:m])                  # V^T (Lam symmetric)
            M = M_flat[: m * m].reshape((m, m))
            np.dot(WT, VT[:m].T, M)
            for r in range(m):
                M[r, r] += 1.0
            np.dot(M, Hw, YT[:m])
            for t in range(m):
                for c in range(n):
                    YT[t, c] = VT[t, c] - 0.5 * YT[t, c]
            np.dot(YT[:m].T, Hw, X)
            for r in range(n):
                for c in range(r + 1):
                    v = Lam[r, c] - (X[r, c] + X[c, r])
                    Lam[r, c] = v
                    Lam[c, r] = v
        # Lam now holds Lam~
        x = st_x[j]
        hP = st_hP[j]
        hf = st_hf[j]
        np.dot(hP, Lam, hPL)
        np.dot(hP, lam_t, hPl)
        for jf_ in range(8):
            y = hPl[jf_]
            var = 0.0
            for s in range(force_start[jf_], force_start[jf_ + 1]):
                h = hf[s] * d[N_P + s]
                y += h * x[N_P + s]
                var += h * hP[jf_, N_P + s]
            for r in range(n):
                var -= hP[jf_, r] * hPL[jf_, r]
            out_y[k0 + j, jf_] = y
            out_sig[k0 + j, jf_] = np.sqrt(max(var, 0.0))
        # to the posterior of the previous step: Phi = [[top], [0, I]] = I + [[E], [0]]
        top = st_top[j]
        lam[:] = lam_t
        for i in range(N_P):
            lp = lam_t[i]
            for c in range(n):
                lam[c] += top[i, c] * lp
            lam[i] -= lp
        # Phi^T Lam Phi = Lam + E^T R + R^T E with R = Lam[:7, :] + Lam[:7, :7] E / 2
        # (E^T Lam[:7, :] + Lam[:, :7] E + E^T Lam[:7, :7] E): one n^2 7 product
        for i in range(N_P):
            for c in range(n):
                E[i, c] = top[i, c]
            E[i, i] -= 1.0
        for i in range(N_P):
            for c in range(n):
                R[i, c] = Lam[i, c]
            for t in range(N_P):
                a = 0.5 * Lam[i, t]
                for c in range(n):
                    R[i, c] += a * E[t, c]
        np.dot(E.T, R, X)
        for r in range(n):
            for c in range(r + 1):
                v = Lam[r, c] + (X[r, c] + X[c, r])
                Lam[r, c] = v
                Lam[c, r] = v
