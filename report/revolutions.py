r"""Drum revolutions: the estimate cut at whole turns of each drum, synchronously averaged.

Every statistic and detector of the report works on revolutions of one drum: the samples
between two crossings of a whole turn of the drum angle (the estimate's ``theta_dl``,
``theta_dr``, wrapped to :math:`[0, 2\pi)`, unwrapped here). Over a revolution the force
:math:`y(\theta)` is expanded in drum orders,

.. math::
    c_0 = \frac{\sum_j y_j w_j}{\sum_j w_j}, \qquad
    c_k = \frac{2 \sum_j y_j e^{-ik\theta_j} w_j}{\sum_j w_j} \quad (k \ge 1),
    \qquad y(\theta) \approx c_0 + \sum_k \operatorname{Re}\left(c_k e^{ik\theta}\right),

with :math:`w_j` the angle the drum turns over sample ``j`` (midpoint rule in angle, so a
speed change within the turn does not bias the coefficients). This is synchronous
averaging on drum angle: a component locked to the drum keeps its phase from turn to
turn, everything else averages out when revolutions are averaged.

References
----------
McFadden, P. D., "A revised model for the extraction of periodic waveforms by time domain
averaging", Mech. Syst. Signal Process. 1(1), 83-95 (1987).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["DRUMS", "FORCES_OF", "Revolutions", "cut_revolutions"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
ComplexArray = NDArray[np.complex128]

#: The drums in the estimate's column order and their rotation sense sigma
#: (left counter-clockwise, +1; right clockwise, -1; sim/_kernels.py DRUM_SIGN).
DRUMS: tuple[str, str] = ("left", "right")
#: The force columns of each drum, by the quantity they hold.
FORCES_OF: dict[str, dict[str, str]] = {
    "left": {"F_n": "F_nl", "F_x": "F_xl", "F_y": "F_yl", "T_c": "T_cl"},
    "right": {"F_n": "F_nr", "F_x": "F_xr", "F_y": "F_yr", "T_c": "T_cr"},
}
THETA_OF = {"left": "theta_dl", "right": "theta_dr"}


@dataclass(frozen=True, slots=True)
class Revolutions:
    """Whole turns of one drum (arrays of shape ``(n,)`` unless stated).

    Attributes
    ----------
    drum : str
        ``left`` or ``right``.
    first, last : int arrays
        Sample rows of the estimate the turn spans (``last`` inclusive).
    t_start_ns, t_end_ns : int arrays
        Times of the first and last sample [ns since epoch].
    face_m : float array
        Mean face position (odometry) over the turn [m].
    haul_m_s : float array
        Haulage speed over the turn from the face position, signed (+: towards +x) [m/s].
    speed_rad_s : float array
        Mean drum speed magnitude over the turn [rad/s].
    valid : bool array
        Whole turn at working speed, no estimator gap inside.
    mean, rms, peak : dict of float arrays
        Per quantity (``F_n``, ``F_x``, ``F_y``, ``T_c``): mean, RMS and largest
        magnitude over the turn [N or N m].
    coef : dict of complex arrays ``(n, n_orders + 1)``
        Drum-order coefficients ``c_0 .. c_K`` of ``F_x``, ``F_y``, ``T_c`` [N or N m].
    """

    drum: str
    first: IntArray
    last: IntArray
    t_start_ns: IntArray
    t_end_ns: IntArray
    face_m: FloatArray
    haul_m_s: FloatArray
    speed_rad_s: FloatArray
    valid: NDArray[np.bool_]
    mean: dict[str, FloatArray]
    rms: dict[str, FloatArray]
    peak: dict[str, FloatArray]
    coef: dict[str, ComplexArray]
    _t_mid: IntArray | None = field(default=None, repr=False, compare=False)

    @property
    def n(self) -> int:
        return int(self.first.shape[0])

    @property
    def t_mid_ns(self) -> IntArray:
        """Middle of each turn [ns] (computed once)."""
        cached = self._t_mid
        if cached is None or cached.shape[0] != self.n:
            cached = (self.t_start_ns + (self.t_end_ns - self.t_start_ns) // 2).astype(np.int64)
            object.__setattr__(self, "_t_mid", cached)
        return cached


def cut_revolutions(
    t_ns: IntArray,
    theta_wrapped: FloatArray,
    face_m: FloatArray,
    forces: dict[str, FloatArray],
    gap: NDArray[np.bool_],
    *,
    drum: str,
    nominal_speed_rad_s: float,
    n_orders: int = 6,
) -> Revolutions:
    """Split one drum's samples into whole turns and average each synchronously.

    Parameters
    ----------
    t_ns : (N,) int
        Sample times [ns].
    theta_wrapped : (N,) float
        The drum angle, wrapped to :math:`[0, 2\\pi)` [rad].
    face_m : (N,) float
        Face position [m].
    forces : dict of (N,) float
        ``F_n``, ``F_x``, ``F_y``, ``T_c`` of this drum [N, N m].
    gap : (N,) bool
        Estimator steps without measurements.
    drum : str
        ``left`` or ``right``.
    nominal_speed_rad_s : float
        Drum speed under load (params ``[drum].speed``); a turn counts as valid when its
        mean speed lies within 0.6-1.4 of it.
    n_orders : int
        Highest drum order kept.
    """
    n = t_ns.shape[0]
    empty_i = np.zeros(0, dtype=np.int64)
    if n < 3:
        z = np.zeros(0)
        return Revolutions(drum, empty_i, empty_i, empty_i, empty_i, z, z, z,
                           np.zeros(0, dtype=bool), dict.fromkeys(forces, z),
                           dict.fromkeys(forces, z), dict.fromkeys(forces, z),
                           {k: np.zeros((0, n_orders + 1), complex) for k in ("F_x", "F_y", "T_c")})
    theta = np.unwrap(theta_wrapped)
    # Angle each sample stands for (midpoint rule): half the step before and after it,
    # cut exactly at the whole turns, so that every revolution integrates over 2 pi.
    dth = np.abs(np.diff(theta))
    turned = np.concatenate(([0.0], np.cumsum(dth)))
    lo = turned - 0.5 * np.concatenate(([0.0], dth))
    hi = turned + 0.5 * np.concatenate((dth, [0.0]))
    two_pi = 2.0 * math.pi
    rev = np.floor(turned / two_pi).astype(np.int64)
    w_own = np.minimum(hi, (rev + 1) * two_pi) - np.maximum(lo, rev * two_pi)
    w_next = np.maximum(hi - (rev + 1) * two_pi, 0.0)
    w_prev = np.maximum(rev * two_pi - lo, 0.0)
    spill_next = np.flatnonzero(w_next > 0)
    spill_prev = np.flatnonzero(w_prev > 0)
    # Rows where a new revolution starts; segments [s_i, s_(i+1)) are the complete turns,
    # the last, incomplete one is dropped.
    bounds = np.flatnonzero(np.diff(rev, prepend=-1) != 0)
    m = max(bounds.shape[0] - 1, 0)
    starts = bounds[:m]
    ends = bounds[1:] - 1
    rev0 = int(rev[0])

    def per_rev(x: NDArray[Any]) -> NDArray[Any]:
        """Angle-weighted sum of ``x`` over each complete turn."""
        if not m:
            return np.zeros(0, dtype=x.dtype)
        out = np.add.reduceat(x * w_own, bounds)[:m]
        k = rev[spill_next] + 1 - rev0
        ok = k < m
        np.add.at(out, k[ok], (x[spill_next] * w_next[spill_next])[ok])
        k = rev[spill_prev] - 1 - rev0
        ok = (k >= 0) & (k < m)
        np.add.at(out, k[ok], (x[spill_prev] * w_prev[spill_prev])[ok])
        return out

    wsum = per_rev(np.ones(n))
    dt_s = (t_ns[ends] - t_ns[starts]).astype(float) * 1e-9
    span = (turned[ends] - turned[starts]) if m else np.zeros(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(dt_s > 0, span / dt_s, 0.0)
        haul = np.where(dt_s > 0, (face_m[ends] - face_m[starts]) / dt_s, 0.0)
    gap_any = (np.add.reduceat(gap.astype(np.float64), bounds)[:m] > 0 if m
               else np.zeros(0, dtype=bool))
    valid = ((speed > 0.6 * nominal_speed_rad_s) & (speed < 1.4 * nominal_speed_rad_s)
             & ~gap_any)
    safe = np.where(wsum > 0, wsum, 1.0)
    face_mean = per_rev(face_m) / safe
    mean: dict[str, FloatArray] = {}
    rms: dict[str, FloatArray] = {}
    peak: dict[str, FloatArray] = {}
    coef: dict[str, ComplexArray] = {}
    for name, y in forces.items():
        mean[name] = per_rev(y) / safe
        rms[name] = np.sqrt(per_rev(y * y) / safe)
        peak[name] = (np.maximum.reduceat(np.abs(y), bounds)[:m] if m else np.zeros(0))
        if name == "F_n":
            continue
        c = np.empty((m, n_orders + 1), dtype=complex)
        c[:, 0] = mean[name]
        base = np.exp(-1j * theta)
        e = np.ones(n, dtype=complex)
        for k in range(1, n_orders + 1):
            e = e * base
            c[:, k] = 2.0 * per_rev(y * e) / safe
        coef[name] = c
    return Revolutions(
        drum=drum, first=starts.astype(np.int64), last=ends.astype(np.int64),
        t_start_ns=t_ns[starts].astype(np.int64), t_end_ns=t_ns[ends].astype(np.int64),
        face_m=face_mean, haul_m_s=haul, speed_rad_s=speed, valid=valid,
        mean=mean, rms=rms, peak=peak, coef=coef)
