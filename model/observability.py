r"""Observability of the augmented system (paper Sec. 7, footnote 4).

:func:`augmented_system` linearises plant (Eq. 4), shaping filters (Eq. 17-18) and the
chosen measurements (Eq. 20-32) about an operating point; :func:`observability_rank`
returns the dimension of the observable subspace with an orthogonal Krylov (staircase)
iteration, which is rank-revealing without forming the ill-conditioned matrix
:math:`[H; HF; \dots; HF^{n-1}]`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import measurement as meas
from . import plant
from .shaping import ShapingDesign

__all__ = ["augmented_system", "observability_rank"]


def augmented_system(
    design: ShapingDesign,
    measurements: Sequence[str],
    x_p: np.ndarray,
    theta_p: np.ndarray,
    pv: np.ndarray,
    *,
    drum_speed: tuple[float, float],
    s_f: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Continuous-time linearised augmented system ``(F, H)``, Eq. (14)-(19).

    .. math::
        F = \begin{bmatrix} A & B H_f \\ 0 & F_f \end{bmatrix},\qquad
        H = \begin{bmatrix} H_x & 0 \\ 0 & D_y H_f \\ C A + \partial q/\partial x_p & C B H_f
            \end{bmatrix}_{\text{selected rows}}

    Parameters
    ----------
    measurements : names from :data:`model.measurement.MEASUREMENT_NAMES`.
    """
    unknown = [m for m in measurements if m not in meas.MEASUREMENT_NAMES]
    if unknown:
        raise ValueError(f"unknown measurement {unknown[0]!r}")
    A, B, _ = plant.state_jacobians(x_p, theta_p, pv, s_f, False)
    F_f, H_f = design.oscillator_matrices(*drum_speed)
    n_p, n_f = plant.N_STATE, design.n_states
    F = np.zeros((n_p + n_f, n_p + n_f))
    F[:n_p, :n_p] = A
    F[:n_p, n_p:] = B @ H_f
    F[n_p:, n_p:] = F_f
    D_y, _ = meas.h_eps_jacobians(theta_p, pv, s_f)
    C, _, dq = meas.accel_map(x_p, theta_p, pv)
    H_all = np.zeros((meas.N_MEAS, n_p + n_f))
    H_all[:7, :n_p] = meas.h_x_jacobian(theta_p)
    H_all[7:10, n_p:] = D_y @ H_f
    H_all[10:, :n_p] = C @ A + dq
    H_all[10:, n_p:] = C @ B @ H_f
    rows = [meas.MEASUREMENT_NAMES.index(m) for m in measurements]
    return F, H_all[rows]


def observability_rank(
    F: np.ndarray,
    H: np.ndarray,
    *,
    state_scale: np.ndarray | None = None,
    rtol: float = 1e-9,
) -> int:
    r"""Dimension of the observable subspace of ``(F, H)``.

    The states are first scaled by ``state_scale`` (typical magnitudes: the units differ
    by ten orders of magnitude between velocities and forces), ``F`` is normalised, and
    the observable subspace is grown as an orthonormal basis of
    :math:`\mathrm{span}\{H^T, F^T H^T, (F^T)^2 H^T, \dots\}`. A new direction counts when
    its norm after orthogonalisation exceeds ``rtol`` (relative to the unit-norm
    candidates); the iteration stops when no new direction appears.

    Returns
    -------
    rank : int
    """
    n = F.shape[0]
    T = np.ones(n) if state_scale is None else np.asarray(state_scale, dtype=float)
    Fs = F * T[None, :] / T[:, None]
    Hs = H * T[None, :]
    Fs = Fs / max(np.abs(Fs).max(), 1e-300)
    rows = Hs / np.maximum(np.linalg.norm(Hs, axis=1, keepdims=True), 1e-300)
    basis = np.zeros((n, 0))
    candidates = rows.T
    for _ in range(n + 1):
        new: list[np.ndarray] = []
        for cand in candidates.T:
            v = cand / max(np.linalg.norm(cand), 1e-300)
            for _ in range(2):  # re-orthogonalise once (classical Gram-Schmidt twice)
                v -= basis @ (basis.T @ v)
                if new:
                    Nb = np.column_stack(new)
                    v -= Nb @ (Nb.T @ v)
            norm = np.linalg.norm(v)
            if norm > rtol:
                new.append(v / norm)
        if not new:
            break
        block = np.column_stack(new)
        basis = np.column_stack([basis, block])
        if basis.shape[1] >= n:
            break
        candidates = Fs.T @ block
    return int(basis.shape[1])
