r"""Force statistics per revolution, per face-position bin, per pass and per shift.

Per revolution of a drum (:mod:`report.revolutions`): mean, RMS and peak of
:math:`F_n, F_x, F_y, T_c`, the drum-order amplitudes and phases of :math:`F_x, F_y, T_c`
and the specific energy, the work done per volume cut,

.. math::
    E_s = \frac{|\bar T_c\,\omega_d|}{w\,h_c\,|v|},

with :math:`\omega_d` the drum speed (from the estimate's drum angle), ``w`` the web,
``v`` the haulage speed (from the face position) and :math:`h_c` the height the drum
cuts: the leading drum cuts a drum diameter below the roof, the trailing drum the rest
of the seam, :math:`h_c = H - D` (``[drum]``, ``[seam]`` of the parameter file). In coal
:math:`E_s` comes close to the coal's specific cutting coefficient (1.5 MJ/m^3 for the
default machine). During a sump-in the drums cut less than the full web and :math:`E_s`
reads low.

Bins, passes and the shift aggregate the cutting revolutions: means of the per-revolution
means (each revolution weighs the same), RMS over the revolutions' mean squares, the
largest peak; drum orders by synchronous averaging over the pass (the complex mean of the
revolutions' coefficients, so only components locked to the drum angle survive).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from model.params import ShearerParams

from .passes import Pass, RevolutionRoles
from .revolutions import Revolutions

__all__ = ["QUANTITIES", "RevolutionStats", "aggregate", "face_bins", "revolution_stats"]

QUANTITIES = ("F_n", "F_x", "F_y", "T_c")
ORDER_QUANTITIES = ("F_x", "F_y", "T_c")


@dataclass(frozen=True, slots=True)
class RevolutionStats:
    """Derived per-revolution quantities of one drum (arrays ``(n,)``)."""

    power_w: NDArray[np.float64]
    cut_height_m: NDArray[np.float64]
    specific_energy_j_m3: NDArray[np.float64]


def cut_height(params: ShearerParams, leading: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Height each drum cuts [m]: a diameter (leading), the rest of the seam (trailing)."""
    H, D = params.seam.height, params.drum.diameter
    lead_h = min(D, H)
    trail_h = max(H - D, 0.1 * H)
    return np.where(leading, lead_h, trail_h)


def revolution_stats(revs: Revolutions, roles: RevolutionRoles,
                     params: ShearerParams) -> RevolutionStats:
    power = np.abs(revs.mean["T_c"]) * revs.speed_rad_s
    h = cut_height(params, roles.leading)
    rate = params.drum.web * h * np.abs(revs.haul_m_s)
    with np.errstate(divide="ignore", invalid="ignore"):
        se = np.where(roles.cutting & (rate > 0), power / rate, np.nan)
    return RevolutionStats(power, h, se)


def _summary(revs: Revolutions, rs: RevolutionStats, m: NDArray[np.bool_],
             n_orders: int) -> dict[str, Any]:
    """Statistics of the revolutions ``m`` of one drum (JSON-ready)."""
    n = int(m.sum())
    out: dict[str, Any] = {"revolutions": n}
    if n == 0:
        return out
    dt = (revs.t_end_ns[m] - revs.t_start_ns[m]).sum() * 1e-9
    out["cutting_time_s"] = round(float(dt), 1)
    for q in QUANTITIES:
        mean = revs.mean[q][m]
        out[q] = {
            "mean": _r(float(np.mean(mean))),
            "rms": _r(float(np.sqrt(np.mean(revs.rms[q][m] ** 2)))),
            "peak": _r(float(np.max(revs.peak[q][m]))),
            "unit": "N m" if q == "T_c" else "N",
        }
    orders: dict[str, Any] = {}
    for q in ORDER_QUANTITIES:
        c = revs.coef[q][m]
        avg = c.mean(axis=0)
        orders[q] = [{"order": k, "amplitude": _r(float(abs(avg[k]))),
                      "phase_rad": round(float(np.angle(avg[k])), 4)}
                     for k in range(1, min(n_orders, c.shape[1] - 1) + 1)]
    out["drum_orders"] = orders
    se = rs.specific_energy_j_m3[m]
    se = se[np.isfinite(se)]
    if se.size:
        out["specific_energy_mj_m3"] = {"mean": round(float(np.mean(se)) / 1e6, 4),
                                        "p95": round(float(np.percentile(se, 95)) / 1e6, 4)}
    out["power_kw"] = round(float(np.mean(rs.power_w[m])) / 1e3, 2)
    return out


def _r(x: float) -> float:
    """Round to 4 significant figures (JSON readability; SI units)."""
    if not math.isfinite(x) or x == 0.0:
        return 0.0 if x == 0.0 else x
    return round(x, -math.floor(math.log10(abs(x))) + 3)


def aggregate(revs: dict[str, Revolutions], roles: dict[str, RevolutionRoles],
              rstats: dict[str, RevolutionStats], passes: list[Pass],
              n_orders: int = 6) -> dict[str, Any]:
    """Per-shift and per-pass statistics of both drums (JSON-ready)."""
    shift = {d: _summary(revs[d], rstats[d], roles[d].cutting, n_orders) for d in revs}
    per_pass: list[dict[str, Any]] = []
    for p in passes:
        entry: dict[str, Any] = {
            "index": p.index, "direction": p.direction, "leading_drum": p.leading,
            "start_time_ns": p.start_ns, "end_time_ns": p.end_ns,
            "face_start_m": round(p.face_start_m, 3), "face_end_m": round(p.face_end_m, 3),
            "full_web_from_m": round(p.full_web_face_m, 3),
            "drums": {},
        }
        for d, r in revs.items():
            m = roles[d].cutting & (roles[d].pass_index == p.index)
            entry["drums"][d] = _summary(r, rstats[d], m, n_orders)
        per_pass.append(entry)
    return {"shift": shift, "passes": per_pass}


def face_bins(revs: dict[str, Revolutions], roles: dict[str, RevolutionRoles],
              rstats: dict[str, RevolutionStats], bin_m: float) -> list[dict[str, Any]]:
    """Mean loads and specific energy of the cutting revolutions per face bin."""
    lo = min((float(np.nanmin(r.face_m[roles[d].cutting])) for d, r in revs.items()
              if roles[d].cutting.any()), default=0.0)
    hi = max((float(np.nanmax(r.face_m[roles[d].cutting])) for d, r in revs.items()
              if roles[d].cutting.any()), default=0.0)
    if hi <= lo:
        return []
    first = math.floor(lo / bin_m) * bin_m
    n_bins = max(1, math.ceil((hi - first) / bin_m))
    out: list[dict[str, Any]] = []
    idx = {d: np.floor((r.face_m - first) / bin_m).astype(np.int64) for d, r in revs.items()}
    for b in range(n_bins):
        entry: dict[str, Any] = {"face_from_m": round(first + b * bin_m, 3),
                                 "face_to_m": round(first + (b + 1) * bin_m, 3), "drums": {}}
        for d, r in revs.items():
            m = roles[d].cutting & (idx[d] == b)
            if not m.any():
                continue
            se = rstats[d].specific_energy_j_m3[m]
            se = se[np.isfinite(se)]
            entry["drums"][d] = {
                "revolutions": int(m.sum()),
                **{f"{q}_mean": _r(float(np.mean(r.mean[q][m]))) for q in QUANTITIES},
                "T_c_rms": _r(float(np.sqrt(np.mean(r.rms["T_c"][m] ** 2)))),
                "T_c_peak": _r(float(np.max(r.peak["T_c"][m]))),
                "specific_energy_mj_m3": (round(float(np.mean(se)) / 1e6, 4)
                                          if se.size else None),
            }
        if entry["drums"]:
            out.append(entry)
    return out
