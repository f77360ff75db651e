r"""What a lost pick does to a drum's drum-order coefficients, from the cutting geometry.

The milling model of the simulator (``sim/_kernels.py`` :func:`cut_drum`; physics.md
"Cutting mechanics", domain-facts 2.3 and 4.1): pick ``i`` of a drum sits at
:math:`\varphi_i` from the drum's reference angle, so at global angle
:math:`\psi = \theta_d + \varphi_i`. While it sweeps the uncut front half its tangential
force is :math:`F_c = A_i\,g(\psi)` with the chip law
:math:`g(\psi) = \max(d\cos\psi, 0)\,m(\psi)` (``d`` the travel direction, +1 towards
+x; ``m`` the engagement mask: the whole front half for the leading drum, the part below
the bench the leading drum left, :math:`\sin\psi < s_b`, for the trailing one), and
:math:`A_i \propto K_c s_j f` (``s_j`` the width of its cutting line, ``f`` the feed per
pick). The pick's force on the drum, chassis axes, per unit :math:`F_c`:

.. math::
    T_c = \sigma R, \qquad F_x = -\sigma\sin\psi + r_n\cos\psi, \qquad
    F_y = -\sigma\cos\psi - r_n\sin\psi,

with :math:`\sigma` the rotation sense (+1 left, -1 right). When pick ``i`` is lost its
partner on the same line (180 deg on) takes a double chip, so the drum's load changes by
:math:`A_i [q(\psi + \pi) - q(\psi)]`, :math:`q = (T_c, F_x, F_y)\,g`. Only the odd drum
orders survive, and the one-sided coefficient of order ``k`` changes by

.. math::
    \Delta c_k = -2 A_i\, Q_k\, e^{ik\varphi_i}, \qquad
    \frac{\Delta c_k}{\bar T_c} = \frac{s_j}{w}\, S_k\, e^{ik\varphi_i}, \qquad
    S_k = -\frac{Q_k}{\sigma R\, G_0},

(:math:`Q_k` the order-``k`` coefficient of ``q``, :math:`G_0` the mean of ``g``,
:math:`w` the web, :math:`\bar T_c = 2 a w \sigma R G_0` the drum's mean torque). So a
drum's pick imbalance

.. math::
    z = \sum_{\text{lost } i} \frac{s_{j(i)}}{w} e^{i\varphi_i}

is what the order-1 coefficients of :math:`T_c, F_x, F_y` over :math:`\bar T_c`, each
divided by its :math:`S_1`, measure, whatever the drum's role and travel direction; the
report estimates it per revolution (:func:`imbalance`), healthy drums giving zero. For
the leading drum :math:`S_1^{T} = -d\,\pi/2`: a lost vane pick (``s_j/w = 1/16``) moves
the torque's once-per-revolution coefficient by 9.8 % of the mean torque.

The chip law puts the centre of a pick's load at the travel direction; the coal's
layering (hardness by height) can move it by a few degrees, which is the systematic
part of the angle error (:data:`ANGLE_SD_RAD`, on the tuning logs of docs/report.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from model.cutting import BREAKOUT_CHIPS, EDGE_FULL_CHIP_M, bench_chip
from model.lacing import build_lacing
from model.params import ShearerParams

__all__ = ["ANGLE_SD_RAD", "LacingPicks", "Templates", "feed_coupling", "lacing_picks",
           "templates"]

#: Systematic error of the angle estimate [rad] (see the module docstring).
ANGLE_SD_RAD = 0.15
_N_GRID = 3600


@dataclass(frozen=True, slots=True)
class Templates:
    """:math:`S_k` of ``T_c``, ``F_x``, ``F_y`` for one drum role (complex, orders 0..K)."""

    T_c: NDArray[np.complex128]
    F_x: NDArray[np.complex128]
    F_y: NDArray[np.complex128]

    def of(self, quantity: str) -> NDArray[np.complex128]:
        out: NDArray[np.complex128] = getattr(self, quantity)
        return out


def templates(params: ShearerParams, *, drum: str, direction: float, leading: bool,
              n_orders: int = 6, share: float | None = None,
              feed_ratio: float = 1.0) -> Templates:
    r""":math:`S_k` for a drum in a role (``direction`` +1 towards +x, -1 back).

    ``R`` and the bench come from ``[drum]`` and ``[seam]``: the trailing drum's centre
    sits a radius above the floor, the bench the leading drum leaves a diameter below the
    roof, so :math:`s_b = (H - D - R)/R`.

    The pick's force is the simulator's (:func:`_pick_force`): the chip at the nominal
    feed, faded by breakout where the trailing drum's picks rise to the bench, plus the
    edge force, which does not grow with the chip once the tip is buried. Neither is
    linear in the feed, so the change a lost pick makes is computed as it happens (its
    partner's load at twice the feed less both picks' loads at the feed), not as
    :math:`q(\psi + \pi) - q(\psi)`; the plain chip law of the module docstring is the
    limit of no edge force and no breakout (``S_1^T = -d\,\pi/2`` for the leading
    drum). On the tuning logs (docs/report.md) the plain law put the imbalance of the trailing
    drum at 0.85 of its lost picks' share, 0.12 rad off their angle, and of the leading
    drum at 0.96.

    ``share``: the lost pick's line share :math:`s_j/w` (default: a vane pick's); the
    edge force makes the template depend on it a little. ``feed_ratio``: the feed over
    the nominal one (haulage over cutting speed at the nominal drum speed); the edge
    force weighs more at the sump-in's half speed.
    """
    R = params.drum.radius
    sigma = 1.0 if drum == "left" else -1.0
    r_n = params.cutting.r_n_coal
    psi = (np.arange(_N_GRID) + 0.5) * (2.0 * math.pi / _N_GRID)
    lac = build_lacing(params.drum)
    line_share = lac.line_width_m[lac.line_of_pick] / params.drum.web
    if share is None:
        share = float(np.max(line_share))
    feed = feed_ratio * params.haulage.cut_speed * math.pi / params.drum.speed
    width = share * params.drum.web
    # mean torque: every pick of the lacing at the nominal feed
    widths, count = np.unique(line_share * params.drum.web, return_counts=True)
    T_mean = sigma * R * sum(n * float(np.mean(_pick_force(params, direction, leading, psi,
                                                           feed, float(s))))
                             for s, n in zip(widths, count, strict=True))
    F1 = _pick_force(params, direction, leading, psi, feed, width)
    F2 = _pick_force(params, direction, leading, psi, feed * 2.0, width)
    half = _N_GRID // 2
    # lost pick at psi: its own load goes, its partner (at psi + pi) cuts twice the feed
    partner_change = np.roll(F2 - F1, -half)
    geo = {
        "T_c": (sigma * R * np.ones_like(psi), sigma * R * np.ones_like(psi)),
        "F_x": (-sigma * np.sin(psi) + r_n * np.cos(psi),
                sigma * np.sin(psi) - r_n * np.cos(psi)),
        "F_y": (-sigma * np.cos(psi) - r_n * np.sin(psi),
                sigma * np.cos(psi) + r_n * np.sin(psi)),
    }
    k = np.arange(n_orders + 1)
    basis = np.exp(-1j * np.outer(k, psi))
    # the mean torque the report divides by is the drum's with the pick lost (its
    # partner's chip does not make up for the edge force and the breakout exactly)
    T_lost = T_mean + float(np.mean(geo["T_c"][1] * partner_change - geo["T_c"][0] * F1))
    out = {}
    for name, (g_own, g_partner) in geo.items():
        dq = g_partner * partner_change - g_own * F1
        Q = 2.0 * (basis @ dq) / _N_GRID
        Q[0] = dq.mean()
        out[name] = Q / (T_lost * share)
    return Templates(out["T_c"], out["F_x"], out["F_y"])


#: The bench chip (a scalar kernel) over arrays.
_BENCH_CHIP = np.frompyfunc(bench_chip, 5, 1)


def _pick_force(params: ShearerParams, direction: float, leading: bool,
                psi: NDArray[np.floating[Any]], feed: float,
                width: float) -> NDArray[np.float64]:
    r"""Tangential force of one pick at global angle ``psi`` on a line ``width`` wide [N].

    The milling model of ``sim/_kernels.py`` :func:`cut_drum` in coal of unit hardness
    and mean chip breakage: chip :math:`h = f\max(d\cos\psi, 0)`, for the trailing
    drum faded to the bench by :func:`model.cutting.bench_chip`;
    :math:`F_c = K_c\,s\,h + F_{edge}\min(h/h_e, 1)`.
    """
    c = direction * np.cos(psi)
    h = feed * np.maximum(c, 0.0)
    if not leading:
        R = params.drum.radius
        s_b = (params.seam.height - params.drum.diameter - R) / R
        gap = R * (s_b - np.sin(psi))
        h = np.asarray(_BENCH_CHIP(gap, h, np.sin(psi), c, BREAKOUT_CHIPS), dtype=np.float64)
        h = np.where(c > 0.0, h, 0.0)
    cut = params.cutting
    return np.asarray(cut.K_c_coal * width * h
                      + cut.F_edge * np.minimum(h / EDGE_FULL_CHIP_M, 1.0), dtype=np.float64)


def _lobe(params: ShearerParams, direction: float, leading: bool,
          psi: NDArray[np.floating[Any]]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The chip law ``g`` and the front-half indicator on the angle grid ``psi``."""
    front = np.maximum(direction * np.cos(psi), 0.0)
    g = front
    if not leading:
        R = params.drum.radius
        s_b = (params.seam.height - params.drum.diameter - R) / R
        g = front * (np.sin(psi) < s_b)
    return g, front


def feed_coupling(params: ShearerParams, *, drum: str, direction: float,
                  leading: bool) -> tuple[complex, complex]:
    r"""Order-1 torque per order-1 wobble of the drum's feed speed: :math:`(\beta, \beta_2)`.

    A pick's feed is the drum's advance over the half turn before it enters the front
    half (``sim/_kernels.py`` :func:`cut_drum`). With the drum axis moving along the face
    at :math:`v = \bar v\,[1 + \mathrm{Re}(\epsilon e^{i\chi})]` (:math:`\chi` the
    angle the drum has turned), pick ``i``, entering at :math:`\chi_e = \chi_{in} -
    \varphi_i`, takes :math:`f_i = \bar f\,[1 + (2/\pi)\,\mathrm{Re}(-i\epsilon
    e^{i\chi_e})]`. Its chip law's order-1 coefficient is :math:`G_1 e^{i\varphi_i}`;
    summed over the lacing,

    .. math::
        \frac{c_1^{T}}{\bar T_c} = \beta\,\epsilon + \beta_2\,\bar\epsilon, \qquad
        \beta = -\frac{i}{\pi}\frac{G_1}{G_0}e^{i\chi_{in}}, \qquad
        \beta_2 = \frac{i}{\pi}\frac{G_1}{G_0}e^{-i\chi_{in}}\,\Lambda_2,

    with :math:`G_k` the chip law's coefficients in :math:`\chi`, :math:`\chi_{in}` where
    the picks enter the front half and :math:`\Lambda_2 = \sum_i s_i e^{2i\varphi_i} /
    \sum_i s_i` the lacing's order-2 sum. For the leading drum :math:`\beta = -1/2`.
    Returned in the drum-angle frame of the estimate (complex conjugates for the
    clockwise right drum).
    """
    sigma = 1.0 if drum == "left" else -1.0
    psi = (np.arange(_N_GRID) + 0.5) * (2.0 * math.pi / _N_GRID)
    g, front = _lobe(params, direction, leading, psi)
    chi = sigma * psi
    G0 = float(g.mean())
    G1 = complex(2.0 * np.mean(g * np.exp(-1j * chi)))
    chi_in = float(np.angle(np.mean(front * np.exp(1j * chi)))) - math.pi / 2.0
    lac = build_lacing(params.drum)
    s = lac.line_width_m[lac.line_of_pick]
    lam2 = complex(np.sum(s * np.exp(2j * sigma * lac.phase_rad)) / np.sum(s))
    beta = -(1j / math.pi) * (G1 / G0) * np.exp(1j * chi_in)
    beta2 = (1j / math.pi) * (G1 / G0) * np.exp(-1j * chi_in) * lam2
    if sigma < 0:
        return complex(np.conj(beta)), complex(np.conj(beta2))
    return complex(beta), complex(beta2)


@dataclass(frozen=True, slots=True)
class LacingPicks:
    """The drum's picks: angle from the reference angle [rad], line share ``s_j / w``,
    where the pick's line starts from the face side (a share of the web), and the gain
    of its template over a vane pick's at drum orders 1 and 3 (:func:`lacing_picks`)."""

    angle_rad: NDArray[np.float64]
    share: NDArray[np.float64]
    start: NDArray[np.float64]
    gain1: NDArray[np.float64]
    gain3: NDArray[np.float64]

    @property
    def width(self) -> NDArray[np.float64]:
        return self.share

    @property
    def n(self) -> int:
        return int(self.angle_rad.shape[0])

    def step(self, order: int = 1) -> NDArray[np.complex128]:
        r"""What each pick's loss adds to the drum's imbalance at ``order`` (1 or 3):
        :math:`g_j\,(s_j/w)\,e^{ikarphi_j}`."""
        gain = self.gain1 if order == 1 else self.gain3
        return np.asarray(gain * self.share * np.exp(1j * order * self.angle_rad),
                          dtype=np.complex128)


#: The quantity whose coefficient each order's imbalance reads (:mod:`report.picks`).
_IMBALANCE_QUANTITY = {1: "T_c", 3: "F_x"}


def lacing_picks(params: ShearerParams) -> LacingPicks:
    """Pick angles, line shares and template gains of the lacing
    (:func:`model.lacing.build_lacing`).

    The imbalance is normalised by a vane pick's template (:mod:`report.picks`), so a
    pick on a narrower line moves it by its share times the gain
    :math:`|S_k(s_j)/S_k(s_{vane})|` of its own template: the edge force weighs more on
    a narrow line. For an end-ring pick (1/64 of the web) that is 1.07-1.09 at order 1
    (torque) over the drum's four roles, 1.04 at order 3 (horizontal force); on the
    tuning and development shifts' found ring picks the step read 1.08 of the share
    against the vane picks' 0.98.
    """
    lac = build_lacing(params.drum)
    share = np.asarray(lac.line_width_m[lac.line_of_pick] / params.drum.web, dtype=float)
    start = np.asarray(lac.line_start_m[lac.line_of_pick] / params.drum.web, dtype=float)
    vane = float(np.max(share))
    roles = [(direction, leading) for direction in (1.0, -1.0) for leading in (True, False)]
    ref = [templates(params, drum="left", direction=d, leading=lead, n_orders=3, share=vane)
           for d, lead in roles]
    gains: dict[int, NDArray[np.float64]] = {1: np.ones_like(share), 3: np.ones_like(share)}
    for s in np.unique(share[share < vane]):
        own = [templates(params, drum="left", direction=d, leading=lead, n_orders=3,
                         share=float(s)) for d, lead in roles]
        for order, quantity in _IMBALANCE_QUANTITY.items():
            gains[order][share == s] = np.mean(
                [abs(o.of(quantity)[order] / r.of(quantity)[order])
                 for o, r in zip(own, ref, strict=True)])
    return LacingPicks(np.asarray(lac.phase_rad, dtype=float), share, start,
                       gains[1], gains[3])
