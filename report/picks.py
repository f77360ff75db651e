r"""Pick-failure detection: steps in a drum's once-per-revolution imbalance.

A healthy two-start drum loads only even drum orders; a lost pick breaks the lacing's
two-fold symmetry and adds a once-per-revolution component (physics.md "Faults with
known signatures", domain-facts 4.1). :mod:`report.signature` turns each full-web
revolution's order-1 coefficients into the drum's imbalance
:math:`z_n = \sum_{\text{lost}} (s_j/w)\,e^{i\varphi_j}` + noise, whatever the drum's
role; a lost pick is a step of :math:`(s_j/w)\,e^{i\varphi_j}` in it that stays.

Detection is a generalised likelihood ratio test for a step in the mean of a complex
series (Willsky and Jones 1976; Basseville and Nikiforov 1993, sec. 2.4), run causally
over the revolutions: for every revolution ``n`` and window ``m`` of the last ``m``
revolutions against the (at most :attr:`PickSettings.baseline_revs`) revolutions before
them since the last step,

.. math::
    \Lambda_{n,m} = \frac{|\bar z_{post} - \bar z_{pre}|^2}
                         {\sigma^2 (1/m + 1/n_{pre})},

which is exponentially distributed with mean 1 when nothing changed (complex Gaussian
noise of variance :math:`\sigma^2 = E|z - \bar z|^2`, estimated robustly from successive
differences). An alarm needs :math:`\Lambda > h` *and* a step of at least
:attr:`PickSettings.min_step` (a third of the smallest pick's share). The threshold is
relative to the drum's own noise; the baseline is the drum's own level since its last
step, so a drum that lost picks earlier keeps being watched for the next one. After an
alarm the change point is the maximum-likelihood split, the step is re-estimated with
:attr:`PickSettings.refine_revs` revolutions after it (the report is offline) and the
detector re-arms on the new level.

References
----------
Willsky, A. S., Jones, H. L., "A generalized likelihood ratio approach to the detection
and estimation of jumps in linear systems", IEEE Trans. Autom. Control 21(1), 108-112
(1976). Basseville, M., Nikiforov, I. V., *Detection of Abrupt Changes*, Prentice Hall
(1993).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from model.params import ShearerParams

from .passes import RevolutionRoles
from .revolutions import Revolutions
from .signature import ANGLE_SD_RAD, LacingPicks, feed_coupling, templates

__all__ = ["PickFailure", "PickSettings", "detect_pick_failures", "imbalance", "imbalance3"]

ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True, slots=True)
class PickSettings:
    """Thresholds of the pick-failure detector (chosen on the tuning logs of docs/report.md)."""

    #: GLR threshold h: the false-alarm probability of one test is exp(-h).
    glr_threshold: float = 22.0
    #: Threshold of the one test at the head of each segment (a pass's full web, or its
    #: late sump-in) against the level the drum had before: one test per segment, not a
    #: scan over windows and positions. exp(-12) = 6e-6 per test, 7e-4 over the ~120 heads
    #: of an 8-hour shift; the heads of the tuning and development shifts with no loss
    #: before them gave at most 2.8 (88 heads).
    head_threshold: float = 12.0
    #: Smallest step that counts [share of the web]; the smallest pick (end ring) is
    #: 1/64 = 0.0156.
    min_step: float = 0.006
    #: Post-change windows tried [revolutions].
    windows: tuple[int, ...] = (2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
    #: Longest baseline before a change [revolutions].
    baseline_revs: int = 300
    #: Fewest baseline revolutions before the detector arms [revolutions].
    min_baseline_revs: int = 12
    #: Revolutions after the change point used to estimate the step [revolutions].
    refine_revs: int = 60
    #: A step must last this long to count [revolutions].
    min_persist_revs: int = 24
    #: Systematic relative error of the step amplitude (templates) [-].
    amplitude_sd: float = 0.2
    #: A step must keep this share of the threshold once re-estimated with the
    #: revolutions after it (confirmation) [-].
    confirm_fraction: float = 0.5
    #: Uncertainty of the imbalance level across a change of drum role (the coal's
    #: layering loads the roof and floor sweeps differently) [share of the level]:
    #: 0.10 rms over the 14 passes with no loss between them of the tuning and
    #: development shift seeds (0.25 with the plain chip law's templates).
    role_change_sd: float = 0.10
    #: Imbalance a healthy drum may show (pick-to-pick differences, estimator bias)
    #: [share of the web].
    healthy_sd: float = 0.002
    #: Sump-in revolutions count from this engaged share of the web on [-] ...
    sump_engagement: float = 0.8
    #: ... when there are at least this many before the full web [revolutions].
    min_sump_revs: int = 24
    #: Uncertainty of the imbalance level between the late sump-in and the full web of
    #: one pass (feed and engagement change, the role does not) [share of the level]:
    #: 0.09 rms over 13 such passes of the tuning and development shift seeds.
    sump_change_sd: float = 0.09

    def __post_init__(self) -> None:
        if (self.glr_threshold <= 0 or self.head_threshold <= 0 or self.min_step < 0
                or not self.windows):
            raise ValueError("glr_threshold > 0, head_threshold > 0, min_step >= 0 and some "
                             "windows are needed")


@dataclass(slots=True)
class PickFailure:
    """One detected lost pick (indices refer to the drum's revolutions)."""

    drum: str
    onset_rev: int
    detect_rev: int
    step: complex
    glr: float
    sigma_step: float
    confidence: float
    pick_index: int
    pick_index_probability: float
    candidates: list[tuple[int, float]] = field(default_factory=list)

    @property
    def angle_rad(self) -> float:
        return float(np.mod(np.angle(self.step), 2.0 * math.pi))

    @property
    def share(self) -> float:
        return float(abs(self.step))


def imbalance(revs: Revolutions, roles: RevolutionRoles,
              params: ShearerParams) -> ComplexArray:
    r"""The drum's imbalance :math:`z_n` per revolution (NaN where it does not cut).

    .. math::
        z_n = e_n\,\frac{c_1^{T}/\bar T_c - \beta\,\epsilon - \beta_2\,\bar\epsilon}{S_1^{T}},
        \qquad \epsilon = c_1^{v}/\bar v,

    the torque's order-1 coefficient over the mean torque, less what the drum axis's
    own once-per-revolution wobble along the face puts there (``c^v``, the coefficients
    of the axis speed ``v``; :func:`report.signature.feed_coupling`), divided by the
    template of the drum's role (:mod:`report.signature`). The torque is the estimate's
    best-determined load (the drive torque measures it nearly directly) and its template
    does not depend on the radial force ratio, which grows with wear.

    In a sump-in the drum engages the share :math:`e_n` of the web
    (:attr:`RevolutionRoles.engagement`), and the mean torque only that share's: the
    factor :math:`e_n` makes :math:`z_n` the lost picks' shares of the whole web, for
    the picks on the lines engaged (:func:`unengaged`). The template there is taken at
    the revolution's feed.
    """
    z = np.full(revs.n, complex(np.nan, np.nan))
    T = revs.mean["T_c"]
    c1 = revs.coef["T_c"][:, 1]
    wobble = np.zeros(revs.n, dtype=complex)
    if "v" in revs.coef:
        v_mean = revs.mean["v"]
        with np.errstate(divide="ignore", invalid="ignore"):
            wobble = np.where(np.abs(v_mean) > 1e-3, revs.coef["v"][:, 1] / v_mean, 0.0)
    for m, direction, lead in _role_masks(roles):
        S = _template(revs, roles, params, m, direction, lead, "T_c", 1)
        b, b2 = feed_coupling(params, drum=revs.drum, direction=direction, leading=lead)
        z[m] = (c1[m] / T[m] - b * wobble[m] - b2 * np.conj(wobble[m])) / S
    return np.asarray(z * roles.engagement, dtype=np.complex128)


def _template(revs: Revolutions, roles: RevolutionRoles, params: ShearerParams,
              m: NDArray[np.bool_], direction: float, lead: bool, quantity: str,
              order: int) -> NDArray[np.complex128]:
    """The template of ``quantity`` at drum order ``order`` for the revolutions ``m``.

    At the nominal feed at full web; in a sump-in interpolated in the feed between the
    sump-in's and the nominal one.
    """
    def at(feed_ratio: float) -> complex:
        t = templates(params, drum=revs.drum, direction=direction, leading=lead,
                      n_orders=order, feed_ratio=feed_ratio)
        return complex(t.of(quantity)[order])

    S1 = at(1.0)
    out = np.full(int(m.sum()), S1, dtype=complex)
    sump = ~roles.full_web[m]
    if sump.any():
        f0 = params.haulage.sump_speed_ratio
        S0 = at(f0)
        nominal = params.haulage.cut_speed / params.drum.speed
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.abs(revs.haul_m_s[m]) / np.abs(revs.speed_rad_s[m]) / nominal
        f = np.clip(np.nan_to_num(f, nan=1.0), f0, 1.0)
        w = (f - f0) / max(1.0 - f0, 1e-9)
        out[sump] = (S0 + w * (S1 - S0))[sump]
    return out


def unengaged(picks: LacingPicks, engagement: NDArray[np.float64]) -> NDArray[np.float64]:
    """Share of each pick's line not yet engaged, per revolution: ``(n, n_picks)``.

    The web engages from the face side (:mod:`model.lacing`): a line from ``a0`` to
    ``a0 + s`` is engaged by the part of the web engaged beyond ``a0``.
    """
    g = (engagement[:, None] - picks.start[None, :]) / picks.width[None, :]
    return np.asarray(1.0 - np.clip(g, 0.0, 1.0), dtype=np.float64)


def _role_masks(roles: RevolutionRoles) -> Iterator[tuple[NDArray[np.bool_], float, bool]]:
    """The cutting revolutions of each drum role (travel direction, leading or not)."""
    for direction in (1, -1):
        for lead in (True, False):
            m = roles.cutting & (roles.direction == direction) & (roles.leading == lead)
            if m.any():
                yield m, float(direction), lead


#: Systematic error of the order-3 phase of a lost pick's step [rad] (tuning logs,
#: 0.27 rad rms over 17 losses).
ANGLE3_SD_RAD = 0.3
#: Uncertainty of the order-3 imbalance level across a change of drum role [share of
#: the level]: far more than order 1's (the tuning and development seeds' passes with
#: no loss between them: 0.33 rms; 0.39 with the plain chip law's templates).
ROLE_CHANGE3_SD = 0.35
#: Least fall of the two-order normalised residual for which one more lost pick
#: explains a step better (:func:`_match`) [-].
SPLIT_GAIN = 8.0


def imbalance3(revs: Revolutions, roles: RevolutionRoles,
               params: ShearerParams) -> ComplexArray:
    r"""The drum's order-3 imbalance per revolution (NaN where it does not cut).

    .. math::
        z^{(3)}_n = \frac{c_3^{F_x}/\bar T_c}{S_3^{F_x}}
                 = \sum_{\text{lost}} (s_j/w)\,e^{3i\varphi_j} + \text{noise},

    from the horizontal force's order-3 coefficient: the torque's vanishes for the
    leading drum (its chip law, a half-wave cosine, has no order 3), the horizontal
    force's does not (:mod:`report.signature`). It tells which picks a step means, it
    does not find steps: it needs a design with order 3 (``harmonic7-odd``) and is
    noisier than the order-1 imbalance.
    """
    z = np.full(revs.n, complex(np.nan, np.nan))
    T = revs.mean["T_c"]
    c3 = revs.coef["F_x"][:, 3]
    for m, direction, lead in _role_masks(roles):
        z[m] = c3[m] / T[m] / _template(revs, roles, params, m, direction, lead, "F_x", 3)
    return np.asarray(z * roles.engagement, dtype=np.complex128)


def _noise_var(z: ComplexArray) -> float:
    """Robust :math:`E|z - \bar z|^2` from successive differences (median, Gaussian)."""
    d = np.abs(np.diff(z)) ** 2
    if d.size < 4:
        return 1.0
    # |z_n - z_(n-1)|^2 is 2 sigma^2 Exp(1) for white noise: median 2 sigma^2 ln 2.
    return float(np.median(d) / (2.0 * math.log(2.0)))


#: Quantile of the two-sample statistic used for the variance (robust to steps).
_KAPPA_QUANTILE = 0.3
#: Largest variance inflation allowed (a guard for short logs).
_KAPPA_MAX = 100.0


def _inflation(C: ComplexArray, var: float, scales: NDArray[np.int64]) -> NDArray[np.float64]:
    """How much more an m-revolution mean wanders than white noise would (1 to 4).

    The two-sample (Allan) variance at scale ``m``:
    :math:`|\bar z_{[n, n+m)} - \bar z_{[n-m, n)}|^2` is :math:`V_m` Exp(1) distributed,
    with :math:`V_m = 2\\sigma^2/m` for white noise; slow changes of the cutting conditions
    make it larger at long scales. :math:`V_m` comes from the 30 % quantile (positions
    straddling a real step only add large values) and only from scales that fit eight
    times into the series.
    """
    n = C.shape[0] - 1
    out = np.ones(scales.shape[0])
    q = -math.log(1.0 - _KAPPA_QUANTILE)
    for i, m in enumerate(scales):
        if n < 8 * m:
            out[i] = out[i - 1] if i else 1.0
            continue
        a = np.arange(m, n - m + 1)
        d = (C[a + m] - C[a]) / m - (C[a] - C[a - m]) / m
        v = float(np.quantile(np.abs(d) ** 2, _KAPPA_QUANTILE) / q)
        out[i] = min(max(1.0, v / (2.0 * var / m)), _KAPPA_MAX)
    return np.maximum.accumulate(out)


class _Kappa:
    """Variance inflation by averaging length, interpolated between the scales."""

    def __init__(self, C: ComplexArray, var: float, st: PickSettings,
                 floor: _Kappa | None = None) -> None:
        self.scales = np.unique(np.array([*st.windows, st.baseline_revs], dtype=np.int64))
        self.values = _inflation(C, var, self.scales)
        if floor is not None:
            self.values = np.maximum(self.values, floor.values)

    def __call__(self, m: int | NDArray[np.int64]) -> NDArray[np.float64]:
        return np.asarray(np.interp(m, self.scales, self.values), dtype=np.float64)


def _first_alarm(C: ComplexArray, s: int, n_tot: int, var: float, st: PickSettings,
                 kappa: _Kappa, n0: int = 0) -> tuple[int, int] | None:
    """First revolution ``n >= max(s, n0)`` where some window alarms; ``(n, window)``.

    ``s`` starts the current level (the baseline never reaches before it), ``n_tot``
    ends the segment.
    """
    best_n = n_tot
    best_m = 0
    n = np.arange(max(s, n0), n_tot)
    for m in st.windows:
        hi = n + 1 - m
        lo = np.maximum(s, hi - st.baseline_revs)
        npre = hi - lo
        ok = npre >= st.min_baseline_revs
        if not ok.any():
            continue
        nn, hh, ll, npp = n[ok], hi[ok], lo[ok], npre[ok]
        post = (C[nn + 1] - C[hh]) / m
        pre = (C[hh] - C[ll]) / npp
        d = post - pre
        lam = np.abs(d) ** 2 / (var * (kappa(m) / m + kappa(npp) / npp))
        hit = np.flatnonzero((lam > st.glr_threshold) & (np.abs(d) > st.min_step))
        if hit.size and nn[hit[0]] < best_n:
            best_n = int(nn[hit[0]])
            best_m = m
    return None if best_n >= n_tot else (best_n, best_m)


def _change_point(z: ComplexArray, s: int, n_alarm: int, st: PickSettings) -> int:
    """Maximum-likelihood split of ``z[s .. n_alarm]`` into a baseline and a new level."""
    k_lo = max(s + st.min_baseline_revs, n_alarm - max(st.windows) + 1)
    if k_lo > n_alarm:
        return n_alarm
    k = np.arange(k_lo, n_alarm + 1)
    lo = np.maximum(s, k - st.baseline_revs)
    a = int(lo[0])
    C = np.concatenate(([0.0 + 0.0j], np.cumsum(z[a:n_alarm + 1])))
    n_pre, n_post = k - lo, n_alarm + 1 - k
    pre = (C[k - a] - C[lo - a]) / n_pre
    post = (C[n_alarm + 1 - a] - C[k - a]) / n_post
    score = np.abs(post - pre) ** 2 / (1.0 / n_post + 1.0 / n_pre)
    return int(k[int(np.argmax(score))])


@dataclass(slots=True)
class _Step:
    onset: int          # index into the usable series
    detect: int
    step: complex
    var: float
    pre: slice          # the revolutions the step was estimated from, before and after
    post: slice


def _segment_steps(C: ComplexArray, x: ComplexArray, a: int, b: int, var: float,
                   kappa: _Kappa, st: PickSettings) -> list[_Step]:
    """Confirmed steps inside one segment ``x[a:b]`` (one pass: one drum role)."""
    out: list[_Step] = []
    s, n0 = a, a
    while True:
        alarm = _first_alarm(C, s, b, var, st, kappa, n0)
        if alarm is None:
            return out
        n_alarm, m_alarm = alarm
        k = _change_point(x, s, n_alarm, st)
        nxt = _first_alarm(C, k + 1, b, var, st, kappa)
        end = b if nxt is None else _change_point(x, k + 1, nxt[0], st)
        pre = x[max(s, k - st.baseline_revs):k]
        # Skip revolution k: the pick was lost during it, so it holds part of each level.
        # A small step, found with a long window, is estimated over a long one too; a
        # step must stay for at least min_persist_revs whatever follows it.
        n_post = max(st.refine_revs, 2 * m_alarm)
        stop = min(b, max(min(end, k + 1 + n_post), k + 1 + st.min_persist_revs))
        post = x[k + 1:stop]
        if pre.size == 0 or post.size < 2:
            return out
        step = complex(post.mean() - pre.mean())
        v = var * (float(kappa(post.size)) / post.size + float(kappa(pre.size)) / pre.size)
        # Confirmed with the revolutions after the alarm (the report is offline): the
        # step is significant over the whole window and its later half still shows it
        # (a transient that does not stay is no lost pick).
        late = post[post.size // 2:]
        kept = float(np.real(np.conj(step) * (late.mean() - pre.mean()))) / max(abs(step) ** 2,
                                                                               1e-30)
        if (abs(step) ** 2 / v < st.confirm_fraction * st.glr_threshold
                or abs(step) < st.min_step or kept < 0.5):
            n0 = n_alarm + 1
            continue
        out.append(_Step(k, n_alarm, step, v, slice(max(s, k - st.baseline_revs), k),
                         slice(k + 1, stop)))
        s, n0 = k + 1, k + 1


#: Rounds of re-measuring the wander without the steps found (they converge in two).
_WANDER_ROUNDS = 3


def _steps_and_wander(C: ComplexArray, x: ComplexArray, cuts: list[tuple[int, int]],
                      var: float, st: PickSettings) -> tuple[list[_Kappa], list[list[_Step]]]:
    """Steps of every segment and the wander (variance inflation) they were found with.

    The wander is measured on the series less the steps found so far, then the steps
    are looked for again, until they no longer change. A drum that loses picks often
    (several per pass) otherwise has its own staircase taken for slow wander: the
    two-sample statistic straddles a step at most positions once steps are a few
    hundred revolutions apart, and the small end-ring picks then no longer stand out.
    A drum with no step keeps the wander of its raw series.
    """
    resid = x
    found: list[tuple[int, ...]] | None = None
    for _ in range(_WANDER_ROUNDS):
        Cr = np.concatenate(([0.0 + 0.0j], np.cumsum(resid)))
        kappa_all = _Kappa(Cr, var, st)
        # The wander of the imbalance depends on how much the machine shakes (how
        # imbalanced the other drum is): measured per pass, never below the whole log's.
        kappas = [_Kappa(Cr[a:b + 1] - Cr[a], var, st, floor=kappa_all) for a, b in cuts]
        seg_steps = [_segment_steps(C, x, a, b, var, k, st)
                     for (a, b), k in zip(cuts, kappas, strict=True)]
        onsets = [tuple(s.onset for s in steps) for steps in seg_steps]
        if onsets == found or not any(onsets):
            break
        found = onsets
        level = np.zeros_like(x)
        for steps in seg_steps:
            for s in steps:
                # revolution s.onset holds part of each level
                level[s.onset] += s.step / 2.0
                level[s.onset + 1:_segment_end(cuts, s.onset)] += s.step
        resid = x - level
    return kappas, seg_steps


def _segment_end(cuts: list[tuple[int, int]], k: int) -> int:
    """End of the segment holding index ``k``."""
    return next(b for a, b in cuts if a <= k < b)


def detect_pick_failures(z: ComplexArray, usable: NDArray[np.bool_],
                         segment: NDArray[np.int64], drum: str, picks: LacingPicks, *,
                         z3: ComplexArray | None = None,
                         sump: NDArray[np.bool_] | None = None,
                         engagement: NDArray[np.float64] | None = None,
                         settings: PickSettings | None = None,
                         ) -> tuple[list[PickFailure], float]:
    """Detect lost picks of one drum.

    The usable revolutions split into segments, one per pass (the drum's role changes
    at every pass, and with it the template). Within a segment the GLR detector looks
    for steps. Where a segment starts, its first level is compared with the level the
    previous segment ended on (with :attr:`PickSettings.role_change_sd` of that level
    as the uncertainty the change of role adds) or, for the first segment, with zero:
    a healthy drum, so a drum that lost picks before it first cut the full web is found
    too.

    Parameters
    ----------
    z : (n,) complex
        Imbalance per revolution (:func:`imbalance`).
    usable : (n,) bool
        Revolutions the detector may use (full web, steady, not in an out-of-seam
        episode).
    segment : (n,) int
        Pass index of every revolution.
    drum : str
    picks : LacingPicks
        The drum's lacing, for the matching pick.
    sump, engagement : (n,) bool, (n,) float, optional
        Sump-in revolutions the detector may use besides (late in the sump-in, the
        speed even) and every revolution's engaged share of the web
        (:attr:`RevolutionRoles.engagement`); ``z`` there on the full web's scale
        (:func:`imbalance`). Picks lost just before a pass's full web are then told
        apart by their time (:func:`_sump_in`).
    z3 : (n,) complex, optional
        The order-3 imbalance (:func:`imbalance3`): not for detecting, for telling which
        picks a step means (two picks lost in one stop can add up to one pick's step
        at order 1, not at order 3).

    Returns
    -------
    events, sigma
        The detections in time order and the imbalance noise per revolution.
    """
    st = settings or PickSettings()
    idx = np.flatnonzero(usable & np.isfinite(z))
    sump_idx = (np.flatnonzero(sump & ~usable & np.isfinite(z)) if sump is not None
                else np.zeros(0, dtype=np.int64))
    x = z[idx]
    x3 = None if z3 is None else z3[idx]
    if x3 is not None and not np.isfinite(x3).all():
        x3 = None
    var3 = 1.0 if x3 is None else _noise_var(x3)
    seg = segment[idx]
    n_tot = x.shape[0]
    var = _noise_var(x)
    sigma = math.sqrt(var)
    events: list[PickFailure] = []
    if n_tot < st.min_baseline_revs + 2:
        return events, sigma
    C = np.concatenate(([0.0 + 0.0j], np.cumsum(x)))
    n_tests = max(1.0, float(n_tot * len(st.windows)))
    lost: set[int] = set()
    cuts = [(int(a), int(b)) for a, b in itertools.pairwise(np.concatenate(
        ([0], np.flatnonzero(np.diff(seg) != 0) + 1, [n_tot])))]
    # one head test per pass's full web and one per its late sump-in
    n_heads = 2.0 * len(cuts)
    kappas, seg_steps = _steps_and_wander(C, x, cuts, var, st)
    prev = _Level()
    first = True
    for (a, b), kappa, steps in zip(cuts, kappas, seg_steps, strict=True):
        change_sd = st.role_change_sd
        ks = sump_idx[(segment[sump_idx] == seg[a]) & (sump_idx < idx[a])]
        if ks.size >= st.min_sump_revs and engagement is not None:
            zs3 = None if z3 is None else z3[ks]
            if zs3 is not None and not np.isfinite(zs3).all():
                zs3 = None
            late = _late_sump_in(z[ks], zs3, engagement[ks], ks, picks, events, lost, var,
                                 var3, kappa, drum, (n_tests, n_heads),
                                 prev.head(st.role_change_sd, first, st), st)
            if late is not None:
                # The late sump-in is a segment of its own: its first level against the
                # previous pass's last, its steps, and its last level is what the full
                # web starts from (same role: only feed and engagement change).
                s_events, prev = late
                events += s_events
                first = False
                change_sd = st.sump_change_sd
        head = prev.head(change_sd, first, st)
        events += head.events(x, x3, a, steps[0].onset if steps else b, idx, var, var3, kappa,
                              drum, picks, lost, n_heads, st)
        for stp in steps:
            events += _step_events(stp, x3, var3, kappa, idx, drum, picks, lost, n_tests, st)
        last = steps[-1].onset + 1 if steps else a
        tail_at = slice(max(last, b - st.refine_revs), b)
        if b > tail_at.start:
            prev = prev.of_tail(x, x3, tail_at, var, var3, kappa)
            first = False
    events.sort(key=lambda e: e.onset_rev)
    return events, sigma


@dataclass(frozen=True, slots=True)
class _Level:
    """The level a segment ended on at orders 1 and 3 (the mean of its tail), with the
    variances of those means."""

    z: complex = 0j
    var: float = 0.0
    z3: complex = 0j
    var3: float = 0.0

    def of_tail(self, x: ComplexArray, x3: ComplexArray | None, tail: slice, var: float,
                var3: float, kappa: _Kappa, add: complex = 0j, add3: complex = 0j) -> _Level:
        """The level of ``x[tail]`` (plus ``add``); order 3 kept when there is none."""
        n = x[tail].size
        if x3 is None:
            return _Level(complex(x[tail].mean() + add), var * float(kappa(n)) / n,
                          self.z3, self.var3)
        return _Level(complex(x[tail].mean() + add), var * float(kappa(n)) / n,
                      complex(x3[tail].mean() + add3), var3 * float(kappa(n)) / n)

    def head(self, change_sd: float, first: bool, st: PickSettings) -> _Head:
        """The next segment's start: this level, and what a change of role (of share
        ``change_sd`` of the level) or, before any level, a healthy drum allows."""
        return _Head(self.z, self.var, self.z3, self.var3,
                     (change_sd * abs(self.z)) ** 2 + st.healthy_sd ** 2 * first,
                     (ROLE_CHANGE3_SD * abs(self.z3)) ** 2 + st.healthy_sd ** 2 * first)


@dataclass(frozen=True, slots=True)
class _Head:
    """The level a segment starts from: the previous one's, and what the change of
    role (or of engagement) adds to its uncertainty, at orders 1 and 3."""

    level: complex
    level_var: float
    level3: complex
    level3_var: float
    sys_var: float
    sys3_var: float

    def events(self, x: ComplexArray, x3: ComplexArray | None, a: int, first_step: int,
               idx: NDArray[np.int64], var: float, var3: float, kappa: _Kappa, drum: str,
               picks: LacingPicks, lost: set[int], n_tests: float,
               st: PickSettings) -> list[PickFailure]:
        """Lost picks between the previous level and the head of ``x[a:]``, which ends at
        its first step ``first_step`` (``idx`` maps to revolutions)."""
        head_end = min(first_step, a + st.refine_revs)
        head = x[a:head_end]
        if head.size < st.min_baseline_revs:
            return []
        # The segment's first level: the later half of its head (what follows the
        # start of a pass is least settled), confirmed by the earlier half.
        late = head[head.size // 2:]
        d = complex(late.mean() - self.level)
        v = var * float(kappa(late.size)) / late.size + self.level_var + self.sys_var
        early = complex(head[:head.size // 2].mean() - self.level)
        kept = float(np.real(np.conj(d) * early)) / max(abs(d) ** 2, 1e-30)
        if not (abs(d) ** 2 / v > st.head_threshold and abs(d) > st.min_step and kept > 0.5):
            return []
        m = np.arange(1, head.size + 1)
        v_m = var * kappa(m) / m + self.level_var + self.sys_var
        lam_m = np.abs(np.cumsum(head) / m - self.level) ** 2 / v_m
        hit = np.flatnonzero((lam_m > st.head_threshold) & (m >= 2))
        det = a + (int(hit[0]) if hit.size else head.size - 1)
        obs3 = None
        if x3 is not None:
            late3 = x3[a + head.size // 2:head_end]
            obs3 = (complex(late3.mean() - self.level3),
                    var3 * float(kappa(late3.size)) / late3.size + self.level3_var
                    + self.sys3_var)
        return _events(drum, int(idx[a]), int(idx[det]), d, v, obs3, picks, lost, n_tests, st)


def _step_events(stp: _Step, x3: ComplexArray | None, var3: float, kappa: _Kappa,
                 idx: NDArray[np.int64], drum: str, picks: LacingPicks, lost: set[int],
                 n_tests: float, st: PickSettings) -> list[PickFailure]:
    """The lost picks of one step found inside a segment."""
    obs3 = None
    if x3 is not None:
        n_pre, n_post = stp.pre.stop - stp.pre.start, stp.post.stop - stp.post.start
        obs3 = (complex(x3[stp.post].mean() - x3[stp.pre].mean()),
                var3 * (float(kappa(n_post)) / n_post + float(kappa(n_pre)) / n_pre))
    return _events(drum, int(idx[stp.onset]), int(idx[stp.detect]), stp.step, stp.var, obs3,
                   picks, lost, n_tests, st)


def _late_sump_in(zs: ComplexArray, zs3: ComplexArray | None, e: NDArray[np.float64],
                  ks: NDArray[np.int64], picks: LacingPicks, known: list[PickFailure],
                  lost: set[int], var: float, var3: float, kappa: _Kappa, drum: str,
                  n_tests: tuple[float, float], head: _Head, st: PickSettings,
                  ) -> tuple[list[PickFailure], _Level] | None:
    """The late sump-in's events and the level the full web starts from (None: not used).

    ``ks``: the sump-in's revolutions, ``e`` their engagement (:func:`_sump_in`);
    ``head``: the previous level its head is compared with; ``n_tests``: the tests of the
    step search and of the heads (for the confidence). A pick lost before the
    window on a line that engages within it does not step at its loss: it grows in with
    its line, which the step search cuts into pieces, each passing for a lost pick. So a
    step whose shape is its line's engagement ramp (:func:`_line_by_engagement`) is
    taken as that pick, lost before the window: the sump-in is read again with it known
    (what its line does not yet engage added back, on the line the shape showed) and its
    share added to the level the head is compared with, until no step is such a ramp.
    (A head event's line is known from its angle only, a line either way: it is not
    taken so, tuning shift 2.) Where a line is not whole at the sump-in's end, the level
    the full web starts from adds the rest for the picks found here.
    """
    # what the sump-in tells of the found picks' lines is the report's too
    keep = e >= st.sump_engagement
    if int(keep.sum()) >= st.min_sump_revs:
        _relabel(zs[keep], e[keep], picks, known, lost, var, kappa, st)
    before: list[PickFailure] = []       # lost before the window, lines engaging in it
    for _ in range(4):
        found = _sump_in(zs, zs3, e, picks, known + before, var, kappa, st,
                         need_steps=not before)
        if found is None:
            return None
        use, xs, xs3, var_s, s_steps = found
        at = ks[use]
        trial = set(lost) | {pf.pick_index for pf in before}
        j0 = np.array([pf.pick_index for pf in before], dtype=np.int64)
        shifted = dataclasses.replace(head, level=head.level + complex(np.sum(picks.step(1)[j0])),
                                      level3=head.level3 + complex(np.sum(picks.step(3)[j0])))
        head_end = s_steps[0].onset if s_steps else xs.shape[0]
        events = shifted.events(xs, xs3, 0, head_end, at, var_s, var3, kappa, drum, picks,
                                trial, n_tests[1], st)
        grown = None
        for stp in s_steps:
            here = _step_events(stp, xs3, var3, kappa, at, drum, picks, trial, n_tests[0], st)
            # (a pair's step has no one pick's shape)
            if (len(here) == 1 and grown is None
                    and _line_by_engagement(here[0], stp, xs, e[use], picks, trial, var_s)):
                grown = here[0]
            events += here
        if grown is None:
            break
        # the step was a line engaging, its pick lost before the window: read again with
        # it known, the line the shape showed
        before.append(dataclasses.replace(grown, candidates=[(grown.pick_index, 1.0)]))
    else:
        return None
    lost.update(trial)
    last = s_steps[-1].onset + 1 if s_steps else 0
    tail_at = slice(max(last, xs.shape[0] - st.refine_revs), xs.shape[0])
    j = np.array([pf.pick_index for pf in events], dtype=np.int64)
    rest = unengaged(picks, e[use][tail_at])[:, j].mean(axis=0)
    prev = _Level(head.level, head.level_var, head.level3, head.level3_var)
    return before + events, prev.of_tail(xs, xs3, tail_at, var_s, var3, kappa,
                                         complex(rest @ picks.step(1)[j]),
                                         complex(rest @ picks.step(3)[j]))


def _line_by_engagement(pf: PickFailure, stp: _Step, xs: ComplexArray,
                        e: NDArray[np.float64], picks: LacingPicks, lost: set[int],
                        var: float) -> bool:
    """Choose among a sump-in step's candidate picks by how the step came in; True when
    the pick chosen was lost before, its line engaging at the step.

    A pick lost during the sump-in on a line already engaged is a sharp step at its
    loss; one lost before it on a line engaging there grows in with its line's
    engagement (:func:`unengaged`). Neighbouring vane lines are 0.18 rad apart, within
    the angle's uncertainty, and engage a sixteenth of the web apart: the series around
    the step, fitted with each candidate's own shape (its level before the step, its
    template step), tells which. ``pf`` is updated in place (and ``lost``).
    """
    cands = [c for c, _ in pf.candidates] or [pf.pick_index]
    span = slice(stp.pre.start, stp.post.stop)
    k = np.arange(span.start, span.stop)
    before = complex(xs[stp.pre].mean())
    e_on = float(e[stp.onset])
    seen = 1.0 - unengaged(picks, e[span])
    step = picks.step(1)
    logl = []
    for c in cands:
        if e_on >= picks.start[c] + picks.width[c]:
            shape = (k >= stp.onset).astype(float)        # lost here, its line engaged
        else:
            shape = seen[:, c]                            # lost before, its line engaging
        logl.append(-float(np.sum(np.abs(xs[span] - before - step[c] * shape) ** 2)) / var)
    w = np.exp(np.array(logl) - max(logl))
    w /= w.sum()
    best = cands[int(np.argmax(w))]
    if best != pf.pick_index and best not in lost:
        lost.discard(pf.pick_index)
        lost.add(best)
        pf.pick_index = best
    if best == pf.pick_index:
        pf.pick_index_probability = float(w.max())
    pf.candidates = sorted(zip(cands, w.tolist(), strict=True), key=lambda cw: -cw[1])
    return bool(e_on < picks.start[pf.pick_index] + picks.width[pf.pick_index])


def _sump_in(zs: ComplexArray, zs3: ComplexArray | None, e: NDArray[np.float64],
             picks: LacingPicks, known: list[PickFailure], var: float, kappa: _Kappa,
             st: PickSettings, need_steps: bool = True,
             ) -> tuple[NDArray[np.int64], ComplexArray, ComplexArray | None, float,
                        list[_Step]] | None:
    """The late sump-in before a pass's full web, if it shows steps of the imbalance.

    A pick lost there, or during the stop at the face end before it, would otherwise
    add to another in one step across the change of role, where two picks can cancel
    or pass for one; in the sump-in it shows at its own time.

    A drum that cuts part of the web shows only the lost picks of the lines it engages
    (:func:`imbalance`): the picks already found lost (``known``) add what their lines
    do not yet engage, so the series is on the full web's scale. That needs their
    lines: where a found pick's candidates sit on different lines, the sump-in itself
    tells which (:func:`_known_lines`). The sump-in's noise is its own (a slower feed),
    never below half the full web's (a guard for a short series).

    Returns the revolutions used (indices into ``zs``), the corrected series there at
    orders 1 and 3, its noise variance and its steps.
    """
    use = np.flatnonzero(e >= st.sump_engagement)
    if use.size < st.min_sump_revs:
        return None
    j = _known_lines(zs[use], e[use], picks, known, var, kappa, st)
    miss = unengaged(picks, e[use])[:, j]
    xs = zs[use] + miss @ picks.step(1)[j]
    xs3 = None if zs3 is None else zs3[use] + miss @ picks.step(3)[j]
    var_s = max(_noise_var(xs), 0.5 * var)
    C = np.concatenate(([0.0 + 0.0j], np.cumsum(xs)))
    steps = _segment_steps(C, xs, 0, xs.shape[0], var_s, kappa, st)
    if not steps and need_steps:
        return None
    return use, xs, xs3, var_s, steps


def _piecewise_cost(x: ComplexArray, var: float, kappa: _Kappa, st: PickSettings) -> float:
    """How well steps explain ``x``: residual about its levels between the steps found,
    over the noise variance, plus the GLR threshold for each step (a penalised fit)."""
    C = np.concatenate(([0.0 + 0.0j], np.cumsum(x)))
    steps = _segment_steps(C, x, 0, x.shape[0], var, kappa, st)
    keep = np.ones(x.shape[0], dtype=bool)
    bounds = [0]
    for s in steps:
        keep[s.onset] = False        # holds part of each level
        bounds.append(s.onset)
    bounds.append(x.shape[0])
    rss = 0.0
    for a, b in itertools.pairwise(bounds):
        seg = x[a:b][keep[a:b]]
        if seg.size:
            rss += float(np.sum(np.abs(seg - seg.mean()) ** 2))
    return rss / var + st.glr_threshold * len(steps)


#: Most found picks of uncertain line whose lines a sump-in chooses among together.
_MAX_UNCERTAIN_LINES = 3


def _known_lines(zs: ComplexArray, e: NDArray[np.float64], picks: LacingPicks,
                 known: list[PickFailure], var: float, kappa: _Kappa, st: PickSettings,
                 lines: dict[int, list[tuple[int, float]]] | None = None,
                 ) -> NDArray[np.int64]:
    """The picks (so the lines) the found picks ``known`` stand for in a sump-in.

    A found pick's line is uncertain where its candidates sit on different lines (vane
    lines 0.18 rad apart, within the angle's uncertainty). Added back on the wrong line,
    its share appears as a ramp down where that line engages and up where its own does;
    on the right one the series is flat but for the sump-in's own steps. So each
    combination of candidates (whose lines engage within the sump-in) is tried and the
    one whose corrected series steps explain best, weighed with the candidates'
    probabilities, is used. ``lines``, when given, receives each uncertain pick's
    candidates with their probabilities given the sump-in (by its place in ``known``).
    """
    chosen = [pf.pick_index for pf in known]
    options: list[list[tuple[int, float]]] = []
    where: list[int] = []
    for i, pf in enumerate(known):
        cands = [(c, p) for c, p in pf.candidates] or [(pf.pick_index, 1.0)]
        starts = {float(picks.start[c]) for c, _ in cands}
        ends = max(float(picks.start[c] + picks.width[c]) for c, _ in cands)
        if len(starts) > 1 and ends > float(e.min()):
            options.append(cands)
            where.append(i)
    if not options:
        return np.array(chosen, dtype=np.int64)
    # the least certain first when there are too many to try together
    order = np.argsort([max(p for _, p in o) for o in options])[:_MAX_UNCERTAIN_LINES]
    options = [options[k] for k in order]
    where = [where[k] for k in order]
    var_s = max(_noise_var(zs), 0.5 * var)
    tried: list[tuple[list[int], float]] = []
    for combo in itertools.product(*options):
        trial = list(chosen)
        prior = 0.0
        for i, (c, p) in zip(where, combo, strict=True):
            trial[i] = c
            prior += math.log(max(p, 1e-6))
        if len(set(trial)) < len(trial):
            continue
        j = np.array(trial, dtype=np.int64)
        x = zs + unengaged(picks, e)[:, j] @ picks.step(1)[j]
        tried.append((trial, _piecewise_cost(x, var_s, kappa, st) - 2.0 * prior))
    if not tried:
        return np.array(chosen, dtype=np.int64)
    best = min(tried, key=lambda tc: tc[1])[0]
    if lines is not None:
        # each uncertain pick's candidates weighed by the combinations holding them
        # (the cost is -2 log of the likelihood times the prior, up to a constant)
        low = min(c for _, c in tried)
        w = [math.exp(-(c - low) / 2.0) for _, c in tried]
        total = sum(w)
        for i in where:
            mass: dict[int, float] = {}
            for (trial, _), wk in zip(tried, w, strict=True):
                mass[trial[i]] = mass.get(trial[i], 0.0) + wk / total
            lines[i] = sorted(mass.items(), key=lambda cp: -cp[1])
    return np.array(best, dtype=np.int64)


def _relabel(zs: ComplexArray, e: NDArray[np.float64], picks: LacingPicks,
             known: list[PickFailure], lost: set[int], var: float, kappa: _Kappa,
             st: PickSettings) -> None:
    """Update the found picks ``known`` whose line a sump-in told (:func:`_known_lines`):
    their candidates' probabilities, and the pick reported where the sump-in favours
    another candidate still on the drum (``lost`` updated)."""
    lines: dict[int, list[tuple[int, float]]] = {}
    _known_lines(zs, e, picks, known, var, kappa, st, lines)
    for i, cands in lines.items():
        pf = known[i]
        new, prob = cands[0]
        if new != pf.pick_index and new in lost:
            continue
        lost.discard(pf.pick_index)
        lost.add(new)
        pf.pick_index = new
        pf.pick_index_probability = prob
        pf.candidates = [(c, p) for c, p in cands[:3] if p > 0.01]


def _events(drum: str, onset: int, detect: int, step: complex, var_step: float,
            obs3: tuple[complex, float] | None, picks: LacingPicks, lost: set[int],
            n_tests: float, st: PickSettings) -> list[PickFailure]:
    """The lost picks that explain ``step`` (one, or up to three lost together)."""
    lam = abs(step) ** 2 / var_step
    # One minus the Bonferroni bound of the chance that noise alone gave this step.
    confidence = max(0.0, 1.0 - n_tests * math.exp(-min(lam, 700.0)))
    out = []
    for best, prob, cands, part in _match(step, var_step, obs3, picks, lost, st):
        lost.add(best)
        out.append(PickFailure(drum, onset, detect, part, lam, math.sqrt(var_step),
                               confidence, best, prob, cands))
    return out


def _match(step: complex, var_step: float, obs3: tuple[complex, float] | None,
           picks: LacingPicks, lost: set[int], st: PickSettings,
           ) -> list[tuple[int, float, list[tuple[int, float]], complex]]:
    r"""The picks whose loss best explains ``step`` (and its order-3 step ``obs3``).

    Each candidate ``j`` predicts :math:`g_j (s_j/w) e^{i\varphi_j}` at order 1 and
    :math:`g_j (s_j/w) e^{3i\varphi_j}` at order 3 (:meth:`LacingPicks.step`); each
    step's variance adds the templates' systematic angle and amplitude errors. With
    order 1 alone: one pick unless its normalised residual is beyond about three
    standard deviations, then the most likely pair, then triple (picks lost during one
    stop or sump-in). With order 3 too: the pair (triple) when it lowers the residual by
    :data:`SPLIT_GAIN` (twice that). Two picks 110 degrees apart add up to one pick
    between them at order 1; at order 3 they are 330 degrees apart and add up to twice
    the share. For each pick: index, posterior probability among the candidates, the
    three most likely candidates and its share of the step.
    """
    pred = picks.step(1)
    sys_var = np.abs(pred) ** 2 * (ANGLE_SD_RAD ** 2 + st.amplitude_sd ** 2)
    pred3 = picks.step(3)
    sys3 = np.abs(pred3) ** 2 * (ANGLE3_SD_RAD ** 2 + st.amplitude_sd ** 2)
    avail = np.array([j not in lost for j in range(picks.n)])
    if not avail.any():
        avail[:] = True
    cand = np.flatnonzero(avail)

    def resid(combos: NDArray[np.int64], t1: complex, t3: complex) -> NDArray[np.float64]:
        """Normalised residual of each combination (rows of pick indices)."""
        r = np.abs(t1 - pred[combos].sum(axis=1)) ** 2 / (var_step + sys_var[combos].sum(axis=1))
        if obs3 is not None:
            r = r + (np.abs(t3 - pred3[combos].sum(axis=1)) ** 2
                     / (obs3[1] + sys3[combos].sum(axis=1)))
        return np.asarray(r, dtype=np.float64)

    def posterior(t1: complex, t3: complex) -> tuple[int, float, list[tuple[int, float]]]:
        v = var_step + sys_var[cand]
        logl = -resid(cand[:, None], t1, t3) - np.log(v)
        if obs3 is not None:
            logl = logl - np.log(obs3[1] + sys3[cand])
        p = np.exp(logl - logl.max())
        p /= p.sum()
        order = np.argsort(-p)
        cands = [(int(cand[j]), float(p[j])) for j in order[:3] if p[j] > 0.01]
        return int(cand[order[0]]), float(p[order[0]]), cands

    s3 = obs3[0] if obs3 is not None else 0j
    best1 = posterior(step, s3)
    j1 = best1[0]
    best_combo: tuple[int, ...] = (j1,)
    best_r = float(resid(np.array([[j1]]), step, s3)[0])
    if cand.size < 2:
        return [(*best1, step)]
    if obs3 is None:
        # One pick unless it is off by more than three standard deviations (chi^2_2 / 2),
        # then the pair, then the triple, with the least normalised residual.
        tol = 9.0
        if best_r <= tol:
            return [(*best1, step)]
        for k in range(2, min(3, cand.size) + 1):
            combos = _combinations(cand, k)
            r = resid(combos, step, s3)
            i = int(np.argmin(r))
            if r[i] < best_r:
                best_combo, best_r = tuple(int(j) for j in combos[i]), float(r[i])
            if best_r <= tol:
                break
    else:
        # With both orders, each further pick must lower the residual by SPLIT_GAIN: a
        # pick that fits gives a residual of Gamma(2, 1), beyond 8 only 0.3 % of the
        # time, and the best of the ~10^3 pairs fits noise a little better still.
        score = best_r
        for k in range(2, min(3, cand.size) + 1):
            combos = _combinations(cand, k)
            r = resid(combos, step, s3)
            i = int(np.argmin(r))
            if r[i] + SPLIT_GAIN * (k - 1) < score:
                best_combo, best_r = tuple(int(j) for j in combos[i]), float(r[i])
                score = best_r + SPLIT_GAIN * (k - 1)
        if len(best_combo) == 1:
            return [(*best1, step)]
    out = []
    for j in best_combo:
        rest = step - sum(pred[q] for q in best_combo if q != j)
        rest3 = s3 - sum(pred3[q] for q in best_combo if q != j)
        idx, prob, cands = posterior(complex(rest), complex(rest3))
        out.append((j, prob if idx == j else 1.0 / len(cand), cands, complex(pred[j])))
    return out


def _combinations(cand: NDArray[np.int64], k: int) -> NDArray[np.int64]:
    return np.array(list(itertools.combinations(cand.tolist(), k)), dtype=np.int64)
