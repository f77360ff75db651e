r"""Where each drum axis is along the face, for the feed each pick takes.

A pick's chip is the drum's advance along the face since the previous pick of its line
entered the cut (``sim/_kernels.py`` :func:`cut_drum`), so any once-per-revolution
wobble of the drum axis along the face changes every line's chip at the drum's own
order 1, just as a lost pick does (:func:`report.signature.feed_coupling`). A lost pick
shakes the machine at its drum's speed (its load pushes back on the haulage and the
ranging arm), and the other drum, turning a little faster or slower, sees that shaking as
a slowly turning phasor: without this correction the imbalance of a drum wanders
whenever either drum has lost a pick.

The drum axis (paper Eq. 10-11, ``sim/_kernels.py`` :func:`drum_centres`) is

.. math::
    X_c = x + a\cos\theta_z - b\sin\theta_z, \qquad
    a = \pm(P + L_r\cos\beta + L_\theta\sin\beta), \qquad
    b = Q + L_r\sin\beta - L_\theta\cos\beta,

with ``x`` the chassis position (the odometry, less :math:`R_h \theta_z`, the sprocket
rolling on the pitch), :math:`\theta_z` the chassis pitch (``/inclinometer``) and
:math:`\beta` the arm angle (``/hydraulics``). Without the log only the odometry is
known and the arm and pitch terms are left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from model.params import ShearerParams

__all__ = ["ArmSignals", "drum_axis_speed"]


@dataclass(frozen=True, slots=True)
class ArmSignals:
    """Arm angles and chassis pitch from the log, on their own time bases."""

    t_arm_ns: NDArray[np.int64]
    beta_left_rad: NDArray[np.float64]
    beta_right_rad: NDArray[np.float64]
    t_pitch_ns: NDArray[np.int64]
    pitch_rad: NDArray[np.float64]


def drum_axis_speed(t_ns: NDArray[np.int64], face_m: NDArray[np.float64],
                    params: ShearerParams,
                    arms: ArmSignals | None) -> dict[str, NDArray[np.float64]]:
    """Along-face speed of each drum axis on the estimate's time grid [m/s]."""
    t_s = (t_ns - t_ns[0]).astype(np.float64) * 1e-9
    out: dict[str, NDArray[np.float64]] = {}
    if t_ns.shape[0] < 3:
        return {"left": np.zeros_like(face_m), "right": np.zeros_like(face_m)}
    if arms is None:
        v = np.gradient(face_m, t_s)
        return {"left": v, "right": v}
    c = params.chassis
    a = params.arm
    th = np.interp(t_ns, arms.t_pitch_ns, arms.pitch_rad)
    x = face_m - c.R_h * th
    for drum, side, beta_raw in (("left", -1.0, arms.beta_left_rad),
                                 ("right", 1.0, arms.beta_right_rad)):
        beta = np.interp(t_ns, arms.t_arm_ns, beta_raw)
        arm_a = side * (c.P + a.L_r * np.cos(beta) + a.L_theta * np.sin(beta))
        arm_b = c.Q + a.L_r * np.sin(beta) - a.L_theta * np.cos(beta)
        X = x + arm_a * np.cos(th) - arm_b * np.sin(th)
        out[drum] = np.gradient(X, t_s)
    return out
