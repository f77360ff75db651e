r"""Out-of-seam detection: where a drum cuts roof or floor rock.

Rock in a drum raises its load only where the picks reach the rock, near the top (roof)
or the bottom (floor) of the drum (domain-facts 2.4): the extra load is phase-locked to
the drum angle at which the picks pass the rock. What shows it, independent of how hard
the coal is, is where on the drum the load acts: the mean force of a revolution over its
mean tangential load,

.. math::
    x = \frac{d\,\bar F_x}{\bar L}, \qquad y = \frac{\bar F_y}{\bar L}, \qquad
    \bar L = \frac{|\bar T_c|}{R},

(``d`` the travel direction, so ``x`` is the share pushing back against the travel). In
coal they depend on the lacing and the drum's role only: harder or softer coal scales
every pick's force and leaves them unchanged. A pick at drum angle :math:`\psi` pushes,
per unit tangential force, :math:`(x, y) = (-\sigma_e\sin\psi + r_n\cos\psi,\;
-\sigma_e\cos\psi - r_n\sin\psi)` (:math:`\sigma_e = \sigma d`, -1 for the leading drum,
+1 for the trailing one; angles in the frame where the travel is +x). Rock near the top
(:math:`\psi \approx 75^\circ`, leading drum) pushes :math:`(1.15, -0.42)` and rock near
the bottom (:math:`\psi \approx -75^\circ`, trailing drum) :math:`(1.15, +0.42)` with
:math:`r_n` = 0.7 in rock, against about :math:`(0.41, 0.76)` and :math:`(0.72, -0.65)`
for coal; so rock moves ``x`` up, and ``y`` down for the roof, up for the floor: the
sign of the change in vertical force tells roof from floor (physics.md).

The detector compares each cutting revolution's :math:`(x, y)` with the drum role's
running baseline: the median of the last :attr:`SeamSettings.baseline_revs` clean
revolutions of that role, a guard of :attr:`SeamSettings.guard_revs` before it, scaled by
their median absolute deviation (floored at :attr:`SeamSettings.min_scale`). The leading
drum's top goes to the roof, the trailing drum's bottom to the floor, so each role meets
one rock only (:func:`contact_of`) and rock moves ``y`` one way only (:func:`rock_sign`):
the score is the standardised change ``v`` of ``y`` that way, :math:`s = \max(\pm v, 0)`
(in a sump-in only where ``x`` rose too: its first lines stray with ``y`` the rock's way
and ``x`` the other). ``x`` does not enter the score's size: the estimate's ``F_x``
carries the skid friction the parameter file does not know, an additive error that
drifts along the face and moves ``x`` by :math:`e/\bar L` as much as rock does
(docs/report.md). Revolutions loaded below :attr:`SeamSettings.min_load_share` of the
role's full-speed load are not scored at all. The score,
smoothed over :attr:`SeamSettings.smooth_revs`
revolutions, switches an episode on above :attr:`SeamSettings.on_score` and off after
:attr:`SeamSettings.off_revs` revolutions below :attr:`SeamSettings.off_score`
(hysteresis); its start and end are the first and last revolutions above the lower
threshold. Revolutions in an episode never enter the baseline. A drum in its first
full-speed revolutions in a role (no baseline of its own yet) carries on an open episode
against stand-ins, the other drum's baseline of that role and its own sump-in baseline of
the pass, taking the lesser score (:func:`_references`).

The severity is the rock's share of the drum's load, :math:`\rho` in
:math:`(x, y) = (b + \rho r)/(1 + \rho)` (``b`` the baseline, ``r`` the rock direction
above), largest over the episode; with :math:`\rho = (\delta/D_c)(K_{rock}/K_{coal} - 1)`
(domain-facts 2.4, :math:`D_c` the height the drum cuts) it corresponds to a depth.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from model.params import ShearerParams

from .passes import RevolutionRoles
from .revolutions import Revolutions

__all__ = ["SeamEpisode", "SeamFeatures", "SeamSettings", "detect_out_of_seam",
           "seam_features"]

#: Radial over tangential pick force in rock (the simulator's [cutting].r_n_rock is the
#: same figure; a machine file may lack it, so the detector keeps its own).
R_N_ROCK = 0.7
#: Drum angle from the travel direction at which rock is met [rad] (top or bottom).
CONTACT_ANGLE_RAD = math.radians(75.0)
#: Revolutions averaged in a sump-in before the score (light loads) [-].
SLOW_REVS = 9


@dataclass(frozen=True, slots=True)
class SeamSettings:
    """Thresholds of the out-of-seam detector (chosen on the tuning logs of docs/report.md)."""

    baseline_revs: int = 60
    guard_revs: int = 6
    min_baseline_revs: int = 15
    min_scale: float = 0.006
    smooth_revs: int = 3
    on_score: float = 7.0
    off_score: float = 3.0
    off_revs: int = 3
    #: In a sump-in an episode also ends once its short score (over
    #: :attr:`smooth_revs`) has fallen below this share of its peak. The sump-in's
    #: baseline is learned on its first, lighter revolutions, its ratios drift as the
    #: web engages, and an episode's revolutions never update it: the long average of
    #: the light revolutions (:data:`SLOW_REVS`) adds that drift up to a score above
    #: :attr:`off_score` after the rock has gone [-].
    end_fraction: float = 0.2
    #: A stop without cutting for longer than this ends an episode [s].
    max_gap_s: float = 8.0
    min_revs: int = 2
    #: Revolutions with a raised score that wait before they enter the baseline anyway
    #: (a slow drift of the cutting conditions is no rock) [-].
    max_pending_revs: int = 40
    #: An episode this long is a lasting change, not a rock band (band of 12 m at half
    #: speed: about 180 revolutions) [-].
    max_episode_revs: int = 400
    #: Least scale of the stand-ins for a full-speed baseline a drum has not yet formed
    #: in its role (its first pass in the role), used only to carry on an open episode:
    #: the other drum's baseline of the role and the drum's own sump-in baseline of the
    #: pass. A drum's sump-in ratios sit at most 0.042 from its full-speed ones on the
    #: tuning logs (a score of 2 at this scale), a 0.13 m band moves them by 0.15 [-].
    carry_scale: float = 0.03
    #: Least scale, along the rock's direction, of a sump-in's baseline learned
    #: backwards in time (:func:`_rock_from_the_start`): the first lines' ratios stray
    #: from the later ones by up to 0.05 across it on the tuning and development shifts,
    #: rock of 0.16-0.30 m moved them by 0.27 along it [-].
    backward_scale: float = 0.03
    #: Revolutions loaded below this share of the drum's median full-speed load in its
    #: role are not scored (nor baseline): the estimate's additive force errors (zeros
    #: of a few kN: docs/machine.md) over a light load move the ratios by ``e/L``, more
    #: than rock does, and ``L`` ramps up from zero as a drum enters the face. A
    #: sump-in's revolutions carry 0.37-0.65 of it (5-95 % on the tuning shifts); the
    #: ramps below, at 0.2-0.35, gave false episodes there [-].
    min_load_share: float = 0.35


@dataclass(frozen=True, slots=True)
class SeamFeatures:
    """Per revolution of one drum: load-direction ratios and the load itself."""

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    load_n: NDArray[np.float64]


@dataclass(slots=True)
class SeamEpisode:
    """One detected out-of-seam episode (revolution indices of the drum)."""

    drum: str
    contact: str
    first_rev: int
    last_rev: int
    open_end: bool
    peak_score: float
    severity: float
    load_rise: float
    dx: float
    dy: float
    confidence: float


def seam_features(revs: Revolutions, roles: RevolutionRoles,
                  params: ShearerParams) -> SeamFeatures:
    R = params.drum.radius
    L = np.abs(revs.mean["T_c"]) / R
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(L > 0, roles.direction * revs.mean["F_x"] / L, np.nan)
        y = np.where(L > 0, revs.mean["F_y"] / L, np.nan)
    return SeamFeatures(x, y, L)


def contact_of(leading: bool) -> str:
    """The rock a drum can meet in its role: the leading drum cuts the top of the seam
    (its top goes to the roof), the trailing one the bottom (its bottom to the floor)."""
    return "roof" if leading else "floor"


def rock_sign(leading: bool) -> float:
    """The sign of the change rock makes in ``y``: down for the roof, up for the floor."""
    return -1.0 if leading else 1.0


def rock_direction(leading: bool, contact: str) -> tuple[float, float]:
    """(x, y) per unit tangential load of a pick meeting rock at the top or bottom."""
    s_e = -1.0 if leading else 1.0
    psi = CONTACT_ANGLE_RAD if contact == "roof" else -CONTACT_ANGLE_RAD
    return (-s_e * math.sin(psi) + R_N_ROCK * math.cos(psi),
            -s_e * math.cos(psi) - R_N_ROCK * math.sin(psi))


@dataclass(slots=True)
class _Role:
    values: deque[tuple[float, float, float]]
    pending: deque[tuple[str, int, float, float, float]]
    version: int = 0
    cached: tuple[int, float, float, float, float, float] | None = None

    def baseline(self, st: SeamSettings) -> tuple[float, float, float, float, float]:
        """Median and scale of the baseline, recomputed every few new revolutions (the
        baseline spans :attr:`SeamSettings.baseline_revs`; a lag of a few is nothing)."""
        if self.cached is None or self.version - self.cached[0] >= _REFRESH:
            arr = np.asarray(self.values)
            bx, by, bl = np.median(arr, axis=0)
            sx = max(1.4826 * float(np.median(np.abs(arr[:, 0] - bx))), st.min_scale)
            sy = max(1.4826 * float(np.median(np.abs(arr[:, 1] - by))), st.min_scale)
            self.cached = (self.version, float(bx), float(by), float(bl), sx, sy)
        return self.cached[1:]


_REFRESH = 3


def detect_out_of_seam(
    revs: dict[str, Revolutions], roles: dict[str, RevolutionRoles],
    features: dict[str, SeamFeatures], *, settings: SeamSettings | None = None,
) -> tuple[list[SeamEpisode], dict[str, NDArray[np.float64]]]:
    """Detect out-of-seam episodes of both drums.

    One pass over the cutting revolutions in time order. Each drum in each role keeps
    its own baseline (the two drums' lacings are mirror images, not identical). A
    revolution enters its baseline :attr:`SeamSettings.guard_revs` revolutions later,
    unless an episode started meanwhile; revolutions with a raised score wait (up to
    :attr:`SeamSettings.max_pending_revs`) to see whether an episode follows. An episode
    longer than :attr:`SeamSettings.max_episode_revs` ends there and the baseline starts
    afresh: a lasting change of the cutting geometry is no rock band.

    Returns the episodes in time order and, per drum, the smoothed score of every
    revolution (NaN where the drum does not cut), for the figures.
    """
    st = settings or SeamSettings()
    rows: list[tuple[int, str, int]] = []
    for drum, r in revs.items():
        rows += [(int(r.t_mid_ns[i]), drum, int(i))
                 for i in np.flatnonzero(_scored(roles[drum], features[drum], st))]
    rows.sort()
    # a sump-in (slow, light, part of the web) cuts with other force ratios than full
    # speed: a baseline of its own
    keys = [(d, lead, slow) for d in revs for lead in (True, False) for slow in (True, False)]
    base = {k: _Role(deque(maxlen=st.baseline_revs), deque()) for k in keys}
    pass_of: dict[tuple[str, bool, bool], int] = {}
    n_of = {d: r.n for d, r in revs.items()}
    score = {d: np.full(n, np.nan) for d, n in n_of.items()}
    smooth = {d: np.full(n, np.nan) for d, n in n_of.items()}
    dxs = {d: np.full(n, np.nan) for d, n in n_of.items()}
    dys = {d: np.full(n, np.nan) for d, n in n_of.items()}
    rhos = {d: np.full(n, np.nan) for d, n in n_of.items()}
    dls = {d: np.full(n, np.nan) for d, n in n_of.items()}
    state = {d: _DrumState(recent=deque(maxlen=st.smooth_revs)) for d in revs}
    episodes: list[SeamEpisode] = []
    for _, drum, i in rows:
        ro = roles[drum]
        lead = bool(ro.leading[i])
        key = (drum, lead, bool(ro.slow[i]))
        role = base[key]
        if key[2] and pass_of.get(key) != int(ro.pass_index[i]):
            # a sump-in's ratios change as the web engages: only this pass's count
            role.values.clear()
            role.pending.clear()
            role.cached = None
            pass_of[key] = int(ro.pass_index[i])
        f = features[drum]
        ds = state[drum]
        xi, yi, li = float(f.x[i]), float(f.y[i]), float(f.load_n[i])
        t_i = int(revs[drum].t_mid_ns[i])
        # a pause or a new pass ends an episode (the truth's episodes end too)
        if ds.on and (ro.pass_index[i] != ro.pass_index[ds.last_hi]
                      or (t_i - ds.last_t) * 1e-9 > st.max_gap_s):
            episodes.append(ds.close(drum, revs[drum], False, score, dxs, dys, rhos, dls, st))
        if ds.last_t and (t_i - ds.last_t) * 1e-9 > st.max_gap_s:
            ds.forget()                             # nothing starts before a pause
        ds.last_t = t_i
        a = v = 0.0
        refs = _references(base, key, pass_of.get((drum, lead, True)), int(ro.pass_index[i]),
                           ds.on, st)
        if refs:
            sgn = rock_sign(lead)
            bx, by, bl, sx, sy = min(refs, key=lambda ref: _change(xi, yi, ref, sgn, key[2]))
            a = (xi - bx) / sx
            v = (yi - by) / sy
            score[drum][i] = max(sgn * v, 0.0) if a > 0 or not key[2] else 0.0
            dxs[drum][i] = xi - bx
            dys[drum][i] = yi - by
            dls[drum][i] = li / bl - 1.0 if bl > 0 else 0.0
            rx, ry = rock_direction(lead, contact_of(lead))
            qx, qy = rx - xi, ry - yi
            rhos[drum][i] = max(0.0, ((xi - bx) * qx + (yi - by) * qy)
                                / max(qx * qx + qy * qy, 1e-9))
        val = float(score[drum][i]) if np.isfinite(score[drum][i]) else 0.0
        ds.recent.append(val)
        sm = edge = sum(ds.recent) / len(ds.recent)
        if ro.slow[i]:
            # A sump-in cuts a part of the web at half speed: light loads, noisy ratios.
            # The standardised change averaged over SLOW_REVS revolutions first (a
            # lasting change gains the square root of their number over the noise).
            ds.slow_dev.append((a, v))
            ds.slow_rev.append(i)
            ds.slow_edge.append(edge)
            k = len(ds.slow_dev)
            mv = sum(p[1] for p in ds.slow_dev) / k
            ma = sum(p[0] for p in ds.slow_dev) / k
            sm = max(sm, math.sqrt(k) * max(rock_sign(lead) * mv, 0.0) if ma > 0 else 0.0)
        else:
            ds.slow_dev.clear()
            ds.slow_rev.clear()
            ds.slow_edge.clear()
        smooth[drum][i] = sm
        # where the present run of the score above the lower threshold began (in a
        # sump-in the long average can stay between the thresholds for many revolutions
        # before it crosses the upper one)
        if sm <= st.off_score:
            ds.above_from = None
        elif ds.above_from is None and not ds.on:
            ds.above_from = (ds.rising_from if ds.rising_from is not None
                             else (i if edge > st.off_score or not ro.slow[i]
                                   else _first_above(ds.slow_rev, ds.slow_edge,
                                                     st.off_score, i)))
        # --- hysteresis ---
        if not ds.on and sm > st.on_score:
            ds.on = True
            ds.below = 0
            ds.peak = edge
            # the episode started where the score first rose above the lower threshold
            ds.start = ds.above_from if ds.above_from is not None else i
            ds.last_hi = i
            role.pending.clear()                    # its onset is no baseline
        elif ds.on:
            ds.peak = max(ds.peak, edge)
            drift = (sm > st.off_score and bool(ro.slow[i])
                     and edge <= st.end_fraction * ds.peak)
            if sm > st.off_score and not drift:
                ds.last_hi = i
                ds.below = 0
            else:
                ds.below += 1
                if ds.below >= st.off_revs:
                    episodes.append(ds.close(drum, revs[drum], False, score, dxs, dys, rhos,
                                             dls, st))
                    if drift:
                        # the rock has gone but the score stays up against a stale
                        # reference: the sump-in's baseline is learned afresh from here
                        role.values.clear()
                        role.pending.clear()
                        role.cached = None
                        ds.forget()
            if ds.on and ds.last_hi - ds.start > st.max_episode_revs:
                episodes.append(ds.close(drum, revs[drum], False, score, dxs, dys, rhos,
                                         dls, st))
                role.values.clear()                 # start the baseline afresh
                role.pending.clear()
        # the start of an episode: where the short score (3 revolutions) first rose
        ds.rising_from = (None if edge <= st.off_score
                          else (ds.rising_from if ds.rising_from is not None else i))
        # --- baseline bookkeeping ---
        if ds.on:
            continue                                # rock: never baseline
        role.pending.append((drum, i, xi, yi, li))
        if sm > st.off_score and len(role.pending) <= st.max_pending_revs:
            continue                                # wait: an episode may follow
        while len(role.pending) > st.guard_revs:
            _, _, xj, yj, lj = role.pending.popleft()
            role.values.append((xj, yj, lj))
            role.version += 1
    for drum, ds in state.items():
        if ds.on:
            episodes.append(ds.close(drum, revs[drum], True, score, dxs, dys, rhos, dls, st))
    for drum, r in revs.items():
        episodes = _rock_from_the_start(drum, r, roles[drum], features[drum], episodes,
                                        score[drum], smooth[drum], dxs[drum], dys[drum],
                                        rhos[drum], dls[drum], st)
    episodes = [e for e in episodes if e.last_rev - e.first_rev + 1 >= st.min_revs]
    episodes.sort(key=lambda e: int(revs[e.drum].t_start_ns[e.first_rev]))
    return episodes, smooth


def _scored(ro: RevolutionRoles, f: SeamFeatures, st: SeamSettings) -> NDArray[np.bool_]:
    """The revolutions the detector scores: at an even drum speed, with finite ratios,
    and loaded at least :attr:`SeamSettings.min_load_share` of the drum's median
    full-speed load in its role (over the log)."""
    ok = ro.even_speed & np.isfinite(f.x)
    out = ok.copy()
    for lead in (True, False):
        role = ok & (ro.leading == lead)
        full = role & ~ro.slow
        if not full.any():
            continue
        floor = st.min_load_share * float(np.median(f.load_n[full]))
        out &= ~role | (f.load_n >= floor)
    return out


def _change(x: float, y: float, ref: tuple[float, float, float, float, float],
            sgn: float, slow: bool) -> float:
    """The score of ``(x, y)`` against a baseline (median and scale): the standardised
    change of ``y`` the way rock moves it (``sgn``, :func:`rock_sign`), zero the other
    way and, in a sump-in (``slow``), unless ``x`` rose too."""
    return max(sgn * (y - ref[1]) / ref[4], 0.0) if x > ref[0] or not slow else 0.0


def _references(base: dict[tuple[str, bool, bool], _Role], key: tuple[str, bool, bool],
                sump_pass: int | None, pass_now: int, in_episode: bool,
                st: SeamSettings) -> list[tuple[float, float, float, float, float]]:
    """The baselines a revolution is scored against (median and scale of each).

    The drum's own baseline of its role once it holds :attr:`SeamSettings.min_baseline_revs`
    revolutions. Before that, at full speed and only while an episode is open (rock met
    in the sump-in that goes on when the machine speeds up, in a drum's first pass in a
    role), stand-ins, their scale at least :attr:`SeamSettings.carry_scale`: the other
    drum's full-speed baseline of the same role (a role's cutting geometry is the same
    for both drums, their lacings mirror images) and the drum's own sump-in baseline of
    this pass (the same drum, role and place). The revolution's score is the least
    against them, so the episode goes on only while the rock shows against both, and the
    rock never becomes the baseline. Otherwise no baseline, no score.
    """
    own = base[key]
    if len(own.values) >= st.min_baseline_revs:
        return [own.baseline(st)]
    drum, lead, slow = key
    if slow or not in_episode:
        return []
    stand = [other for (d, ld, sl), other in base.items()
             if d != drum and ld == lead and not sl]
    sump = base.get((drum, lead, True))
    if sump is not None and sump_pass == pass_now:
        stand.append(sump)
    out = []
    for other in stand:
        if len(other.values) >= st.min_baseline_revs:
            bx, by, bl, sx, sy = other.baseline(st)
            out.append((bx, by, bl, max(sx, st.carry_scale), max(sy, st.carry_scale)))
    return out


def _rock_from_the_start(drum: str, r: Revolutions, ro: RevolutionRoles, f: SeamFeatures,
                         found: list[SeamEpisode], score: NDArray[np.float64],
                         smooth: NDArray[np.float64], dx: NDArray[np.float64],
                         dy: NDArray[np.float64], rho: NDArray[np.float64],
                         dl: NDArray[np.float64], st: SeamSettings) -> list[SeamEpisode]:
    """Rock a drum met from a sump-in's first lines on, found backwards in time.

    A sump-in's baseline is learned on its own first revolutions (its ratios are its
    own: part of the web, half speed), so rock met from the start is the baseline and
    the forward scan never sees it (development shift 31, fresh shifts 33, 35, 37:
    bands 0.16-0.30 m deep). The report is offline: each pass's sump-in is scanned
    again from its end back to its start, the baseline learned on its later, clean
    revolutions. Its first lines' ratios stray from the later ones as the web engages
    (the end ring, then the vane, take their chips), so the backward score is not the
    free change in ``(x, y)`` but its part along the direction rock moves them, towards
    :func:`rock_direction` of the drum's role (roof for the leading drum, which cuts the
    top of the seam, floor for the trailing one), over the baseline's scale along it
    (at least :attr:`SeamSettings.backward_scale`), averaged over :data:`SLOW_REVS`
    revolutions like the forward sump-in score. An episode counts only where the forward
    scan was blind, starting in the sump-in's first
    :attr:`SeamSettings.min_baseline_revs` revolutions, and where the forward scan did
    not find the band itself (an episode of the same contact over it); it replaces what
    the forward scan found of the other contact over it (the band's end against a
    baseline of rock). The revolutions' scores and changes in the figures and the
    episode are the backward ones. Returns ``found`` with the drum's episodes so
    amended.
    """
    cut = ro.slow & _scored(ro, f, st) & (ro.pass_index >= 0)
    out = list(found)
    for p in np.unique(ro.pass_index[cut]):
        idx = np.flatnonzero(cut & (ro.pass_index == p))
        if idx.size < 2 * st.min_baseline_revs:
            continue
        lead = bool(ro.leading[idx[0]])
        contact = contact_of(lead)
        rx, ry = rock_direction(lead, contact)
        vals: deque[tuple[float, float, float]] = deque(maxlen=st.baseline_revs)
        pending: deque[int] = deque()
        recent: deque[float] = deque(maxlen=SLOW_REVS)
        on = False
        first = last = -1
        below = 0
        run_from = -1       # where the present run of the short score above off began
        spans: list[tuple[int, int]] = []       # backward episodes, latest first
        base: dict[int, tuple[float, float, float, float, float, float]] = {}
        for k in idx[::-1]:
            sm = 0.0
            if len(vals) >= st.min_baseline_revs:
                arr = np.asarray(vals)
                bx, by, bl = np.median(arr, axis=0)
                ux, uy = rx - bx, ry - by
                norm = math.hypot(ux, uy)
                ux, uy = ux / norm, uy / norm
                proj = (arr[:, 0] - bx) * ux + (arr[:, 1] - by) * uy
                scale = max(1.4826 * float(np.median(np.abs(proj - np.median(proj)))),
                            st.backward_scale)
                recent.append(((f.x[k] - bx) * ux + (f.y[k] - by) * uy) / scale)
                sm = math.sqrt(len(recent)) * sum(recent) / len(recent)
                edge = sum(list(recent)[-st.smooth_revs:]) / min(len(recent), st.smooth_revs)
                run_from = -1 if edge <= st.off_score else (int(k) if run_from < 0 else run_from)
                base[int(k)] = (float(bx), float(by), float(bl), float(sm),
                                float(recent[-1]), scale)
            if not on and sm > st.on_score:
                # the episode ends (in time) where its run above the lower threshold began
                on, last, below = True, (run_from if run_from >= 0 else int(k)), 0
                pending.clear()
            elif on:
                if sm > st.off_score:
                    below = 0
                else:
                    below += 1
                    if below >= st.off_revs:
                        # a band later in the sump-in (the forward scan's): go on back
                        spans.append((first, last))
                        on = False
                        run_from = -1
                        recent.clear()
            if on:
                if sm > st.off_score:
                    first = int(k)
                continue
            pending.append(int(k))
            if sm > st.off_score and len(pending) <= st.max_pending_revs:
                continue
            while len(pending) > st.guard_revs:
                j = pending.popleft()
                vals.append((float(f.x[j]), float(f.y[j]), float(f.load_n[j])))
        if on:
            spans.append((first, last))
        if not spans or spans[-1][0] > idx[st.min_baseline_revs - 1]:
            continue
        # the earliest episode's revolutions: from the sump-in's first (or where the
        # score fell, going back) to where its run above the lower threshold began
        first, last = spans[-1]
        ks = idx[(idx >= first) & (idx <= last)]
        for k in ks:
            bx, by, bl, sm, one, _ = base[int(k)]
            xi, yi = float(f.x[k]), float(f.y[k])
            score[k] = max(one, 0.0)
            smooth[k] = max(sm, smooth[k]) if np.isfinite(smooth[k]) else sm
            dx[k], dy[k] = xi - bx, yi - by
            dl[k] = float(f.load_n[k]) / bl - 1.0 if bl > 0 else 0.0
            qx, qy = rx - xi, ry - yi
            rho[k] = max(0.0, ((xi - bx) * qx + (yi - by) * qy) / max(qx * qx + qy * qy, 1e-9))
        ep = _make(drum, r, int(ks[0]), int(ks[-1]), False, score, dx, dy, rho, dl, st)
        ep.contact = contact
        ep.peak_score = float(max(base[int(k)][3] for k in ks))
        ep.confidence = 1.0 - math.exp(-max(ep.peak_score - st.on_score, 0.0) / 2.0) * 0.5
        over = [e for e in out if e.drum == drum and e.last_rev >= ep.first_rev
                and e.first_rev <= ep.last_rev]
        if any(e.contact == contact for e in over):
            continue            # the forward scan saw this band: its extent stands
        # what the forward scan found there was this rock's end against a baseline of
        # rock (leaving a floor band looks like meeting roof rock): replaced
        out = [e for e in out if not any(e is o for o in over)] + [ep]
    return out


def _first_above(revs_: deque[int], edge: deque[float], level: float, default: int) -> int:
    """The latest run of revolutions whose short score is above ``level``: its first one.

    With the long average of a sump-in, an episode can start before the short score of
    its revolution shows it; its start is then the most recent rise of the short score
    (the middle of the long window when there is none).
    """
    for j in range(len(revs_) - 1, -1, -1):
        if edge[j] > level and (j == 0 or edge[j - 1] <= level):
            return revs_[j]
    return revs_[len(revs_) // 2] if revs_ else default


@dataclass(slots=True)
class _DrumState:
    """Hysteresis state of one drum."""

    on: bool = False
    start: int = 0
    last_hi: int = 0
    below: int = 0
    peak: float = 0.0
    last_t: int = 0
    rising_from: int | None = None
    above_from: int | None = None
    recent: deque[float] = field(default_factory=deque)
    slow_dev: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=SLOW_REVS))
    slow_rev: deque[int] = field(default_factory=lambda: deque(maxlen=SLOW_REVS))
    slow_edge: deque[float] = field(default_factory=lambda: deque(maxlen=SLOW_REVS))

    def forget(self) -> None:
        """Drop the scores of the revolutions so far (none carries into what follows)."""
        self.rising_from = None
        self.above_from = None
        self.recent.clear()
        self.slow_dev.clear()
        self.slow_rev.clear()
        self.slow_edge.clear()

    def close(self, drum: str, r: Revolutions, open_end: bool,
              score: dict[str, NDArray[np.float64]], dx: dict[str, NDArray[np.float64]],
              dy: dict[str, NDArray[np.float64]], rho: dict[str, NDArray[np.float64]],
              dl: dict[str, NDArray[np.float64]], st: SeamSettings) -> SeamEpisode:
        self.on = False
        self.below = 0
        # the next episode starts where its own score rises, never at this one's start
        # (a pause, a new pass or max_episode_revs closed it while the score stayed up)
        self.rising_from = None
        self.above_from = None
        return _make(drum, r, self.start, self.last_hi, open_end, score[drum], dx[drum],
                     dy[drum], rho[drum], dl[drum], st)


def _make(drum: str, r: Revolutions, first: int, last: int, open_end: bool,
          score: NDArray[np.float64], dx: NDArray[np.float64], dy: NDArray[np.float64],
          rho: NDArray[np.float64], dl: NDArray[np.float64], st: SeamSettings) -> SeamEpisode:
    sl = slice(first, last + 1)
    ddy = float(np.nanmedian(dy[sl]))
    peak = float(np.nanmax(score[sl]))
    conf = 1.0 - math.exp(-max(peak - st.on_score, 0.0) / 2.0) * 0.5
    return SeamEpisode(drum, "roof" if ddy < 0 else "floor", first, last, open_end, peak,
                       float(np.nanmax(rho[sl])), float(np.nanmedian(dl[sl])),
                       float(np.nanmedian(dx[sl])), ddy, conf)
