"""The out-of-seam detector on synthetic load-direction series (fixed seeds)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from report.passes import RevolutionRoles
from report.revolutions import Revolutions
from report.seam import SeamFeatures, SeamSettings, detect_out_of_seam, rock_direction

REV_NS = 1_350_000_000
#: Coal baselines of the default machine (x = d F_x / L, y = F_y / L).
COAL = {True: (0.41, 0.765), False: (0.72, -0.64)}
NOISE = 0.012


def _drum(drum: str, n: int, leading: bool) -> tuple[Revolutions, RevolutionRoles]:
    z = np.zeros(n)
    t0 = np.arange(n, dtype=np.int64) * REV_NS
    face = np.arange(n, dtype=np.float64) * 0.135
    r = Revolutions(drum, np.arange(n), np.arange(n), t0, t0 + REV_NS - 1, face,
                    np.full(n, 0.1), np.full(n, 4.65), np.ones(n, dtype=bool),
                    dict.fromkeys(("F_n", "F_x", "F_y", "T_c"), z),
                    dict.fromkeys(("F_n", "F_x", "F_y", "T_c"), z),
                    dict.fromkeys(("F_n", "F_x", "F_y", "T_c"), z),
                    {q: np.zeros((n, 2), complex) for q in ("F_x", "F_y", "T_c")})
    ones = np.ones(n, dtype=bool)
    roles = RevolutionRoles(np.zeros(n, dtype=np.int64), np.ones(n, dtype=np.int64),
                            ones if leading else ~ones, ones, ones, ones, ones, ~ones,
                            np.ones(n))
    return r, roles


def _features(rng: np.random.Generator, n: int, leading: bool,
              episodes: list[tuple[int, int, str, float]]) -> SeamFeatures:
    """Coal with hardness changes (the load scales, its direction does not) and rock."""
    bx, by = COAL[leading]
    hardness = np.exp(0.2 * np.cumsum(rng.standard_normal(n)) / np.sqrt(n))
    load = 50e3 * hardness
    rho = np.zeros(n)
    rx, ry = np.zeros(n), np.zeros(n)
    for a, b, contact, share in episodes:
        rho[a:b] = share
        rx[a:b], ry[a:b] = rock_direction(leading, contact)
    x = (bx + rho * rx) / (1 + rho) + NOISE * rng.standard_normal(n)
    y = (by + rho * ry) / (1 + rho) + NOISE * rng.standard_normal(n)
    return SeamFeatures(x, y, load * (1 + rho))


def test_roof_and_floor_episodes_found_with_their_contact() -> None:
    rng = np.random.default_rng(21)
    n = 1200
    eps_r = [(300, 340, "roof", 0.15), (800, 830, "roof", 0.06)]
    eps_l = [(500, 560, "floor", 0.10)]
    revs, roles, feats = {}, {}, {}
    for drum, lead, eps in (("right", True, eps_r), ("left", False, eps_l)):
        revs[drum], roles[drum] = _drum(drum, n, lead)
        feats[drum] = _features(rng, n, lead, eps)
    found, score = detect_out_of_seam(revs, roles, feats)
    got = sorted((e.drum, e.contact, e.first_rev, e.last_rev) for e in found)
    assert [(d, c) for d, c, _, _ in got] == [("left", "floor"), ("right", "roof"),
                                              ("right", "roof")]
    want = sorted([("left", a, b) for a, b, _, _ in eps_l]
                  + [("right", a, b) for a, b, _, _ in eps_r])
    for (_, _, f, l_), (_, a, b) in zip(got, want, strict=True):
        assert abs(f - a) <= 2 and abs(l_ - (b - 1)) <= 3
    sev = {(e.drum, e.first_rev // 100): e.severity for e in found}
    assert sev[("right", 3)] == pytest.approx(0.15, rel=0.25)
    assert np.isfinite(score["left"]).sum() > n - 30


def test_no_episode_in_coal_of_varying_hardness() -> None:
    rng = np.random.default_rng(22)
    n = 20_000
    revs, roles, feats = {}, {}, {}
    for drum, lead in (("right", True), ("left", False)):
        revs[drum], roles[drum] = _drum(drum, n, lead)
        feats[drum] = _features(rng, n, lead, [])
    found, _ = detect_out_of_seam(revs, roles, feats)
    assert found == []


def test_hysteresis_keeps_a_flickering_episode_whole() -> None:
    rng = np.random.default_rng(23)
    n = 600
    eps = [(200, 215, "roof", 0.2), (217, 230, "roof", 0.2)]  # a one-revolution dip
    r, ro = _drum("right", n, True)
    found, _ = detect_out_of_seam({"right": r}, {"right": ro},
                                  {"right": _features(rng, n, True, eps)})
    assert len(found) == 1
    assert abs(found[0].first_rev - 200) <= 2 and abs(found[0].last_rev - 229) <= 3


def test_stricter_threshold_misses_a_shallow_episode() -> None:
    rng = np.random.default_rng(24)
    n = 600
    r, ro = _drum("right", n, True)
    feats = {"right": _features(rng, n, True, [(300, 330, "roof", 0.08)])}
    assert len(detect_out_of_seam({"right": r}, {"right": ro}, feats)[0]) == 1
    strict = SeamSettings(on_score=40.0)
    assert detect_out_of_seam({"right": r}, {"right": ro}, feats, settings=strict)[0] == []


def test_episode_resumed_after_a_stop_starts_after_it() -> None:
    # Rock from revolution 300 to 800; the machine stops in it (drums turning, no
    # cutting) from 340 to 760, longer than max_episode_revs. The stop ends the episode;
    # the one after the stop starts after it (it once reused the first one's start, so
    # three overlapping episodes shared it and the cap of max_episode_revs, counted from
    # that start, restarted the baseline inside the rock, which then went unreported).
    rng = np.random.default_rng(25)
    n = 1200
    r, ro = _drum("right", n, True)
    f = _features(rng, n, True, [(300, 800, "roof", 0.2)])
    stop = slice(340, 761)
    ro.even_speed[stop] = False
    f.x[stop] = np.nan
    f.y[stop] = np.nan
    found, _ = detect_out_of_seam({"right": r}, {"right": ro}, {"right": f})
    got = [(e.first_rev, e.last_rev) for e in found]
    assert len(got) == 2, got
    (a0, b0), (a1, b1) = got
    assert abs(a0 - 300) <= 2 and b0 == 339
    assert a1 == 761 and abs(b1 - 799) <= 3


def _two_passes(rng: np.random.Generator, n: int, drum: str, rock: tuple[int, int, str] | None,
                offset: float, sump: int = 0) -> tuple[Revolutions, RevolutionRoles,
                                                       SeamFeatures]:
    """The right drum leads in pass 0 (revolutions < n/2), the left in pass 1, which
    starts with ``sump`` revolutions of sump-in."""
    r, ro = _drum(drum, n, True)
    k = np.arange(n)
    half = k >= n // 2
    lead = ~half if drum == "right" else half
    ro = dataclasses.replace(ro, leading=lead, pass_index=half.astype(np.int64),
                             direction=np.where(half, -1, 1).astype(np.int64),
                             slow=half & (k < n // 2 + sump))
    x = np.where(lead, COAL[True][0], COAL[False][0]) + offset
    y = np.where(lead, COAL[True][1], COAL[False][1]) - offset
    if rock is not None:
        a, b, contact = rock
        rx, ry = rock_direction(bool(lead[a]), contact)
        x[a:b] = (x[a:b] + 0.12 * rx) / 1.12
        y[a:b] = (y[a:b] + 0.12 * ry) / 1.12
    f = SeamFeatures(x + NOISE * rng.standard_normal(n), y + NOISE * rng.standard_normal(n),
                     np.full(n, 50e3))
    return r, ro, f


def test_rock_from_a_sump_in_into_a_drums_first_full_speed_role_is_found_whole() -> None:
    # Both drums change role at the new pass (revolution 600), which starts with a
    # sump-in (to 700); both meet rock in it (from 670), and the rock goes on when the
    # machine speeds up (seed 15 of the evaluation). Neither drum has cut at full speed in
    # its new role before: it is scored against the other drum's baseline of that role
    # (which led, or trailed, in pass 0), so the episode goes on to the rock's end and
    # the rock never becomes the baseline. Without the stand-in (carry_scale so wide it
    # says nothing) the episode ends where the sump-in does.
    rng = np.random.default_rng(26)
    n = 1200
    rock = {"left": (670, 780, "roof"), "right": (670, 760, "floor")}
    revs, roles, feats = {}, {}, {}
    for drum, off in (("left", 0.006), ("right", -0.006)):
        revs[drum], roles[drum], feats[drum] = _two_passes(rng, n, drum, rock[drum], off,
                                                           sump=100)
    found, _ = detect_out_of_seam(revs, roles, feats)
    got = {(e.drum, e.contact): (e.first_rev, e.last_rev) for e in found}
    assert sorted(got) == [("left", "roof"), ("right", "floor")], got
    for drum, (a, b, contact) in rock.items():
        first, last = got[(drum, contact)]
        assert abs(first - a) <= 6 and abs(last - (b - 1)) <= 3, (drum, first, last)
    blind, _ = detect_out_of_seam(revs, roles, feats, settings=SeamSettings(carry_scale=1.0))
    assert len(blind) == 2 and all(e.last_rev < 705 for e in blind), blind


def test_no_episode_when_drums_change_role_in_coal() -> None:
    # The two drums' coal baselines of a role differ (they cut it in different passes:
    # up to 0.055 on the tuning seeds): carried over to the other drum they raise no
    # episode.
    rng = np.random.default_rng(27)
    n = 1200
    revs, roles, feats = {}, {}, {}
    for drum, off in (("left", 0.025), ("right", -0.025)):
        revs[drum], roles[drum], feats[drum] = _two_passes(rng, n, drum, None, off, sump=100)
    assert detect_out_of_seam(revs, roles, feats)[0] == []


def test_episode_in_a_sump_in_ends_with_the_rock_though_the_ratios_drift() -> None:
    # A long sump-in (slow all along) whose load direction drifts as the web engages
    # (x from 0.405 to 0.43, as the leading drum of shift seed 18 did), rock from
    # revolution 170 to 300. The sump-in's baseline was learned before the rock; its
    # long average adds the drift up to a score above off_score after the rock, so
    # without the end on the short score's fall the episode ran on for 220 revolutions
    # (14.8 m on seed 18) and took the floor for its contact.
    rng = np.random.default_rng(28)
    n = 500
    r, ro = _drum("right", n, True)
    ro = dataclasses.replace(ro, slow=np.ones(n, dtype=bool))
    k = np.arange(n)
    x = 0.405 + 0.025 * k / n
    y = np.full(n, COAL[True][1])
    rx, ry = rock_direction(True, "roof")
    x[170:300] = (x[170:300] + 0.12 * rx) / 1.12
    y[170:300] = (y[170:300] + 0.12 * ry) / 1.12
    sd = 0.005      # the sump-in's scatter per revolution on seed 18
    f = SeamFeatures(x + sd * rng.standard_normal(n), y + sd * rng.standard_normal(n),
                     np.linspace(8e3, 25e3, n))
    found, _ = detect_out_of_seam({"right": r}, {"right": ro}, {"right": f})
    got = [(e.contact, e.first_rev, e.last_rev) for e in found]
    assert len(got) == 1, got
    contact, first, last = got[0]
    assert contact == "roof"
    assert abs(first - 170) <= 3 and abs(last - 299) <= 3


def test_episode_in_a_sump_in_starts_where_its_score_first_rose() -> None:
    # A shallow band met in a sump-in: its long-averaged score stays between the two
    # thresholds until the band deepens 40 revolutions later. The episode starts where
    # the score first rose above the lower threshold (the hysteresis's rule), not at the
    # latest rise of the short score before it crossed the upper one (evaluation shift
    # 13's last episode started 2.28 m late that way).
    rng = np.random.default_rng(31)
    n = 400
    r, ro = _drum("right", n, True)
    ro = dataclasses.replace(ro, slow=np.ones(n, dtype=bool))
    x = np.full(n, COAL[True][0])
    y = np.full(n, COAL[True][1])
    rx, ry = rock_direction(True, "roof")
    rho = np.zeros(n)
    rho[150:300] = 0.007
    rho[190:300] = 0.04
    x = (x + rho * rx) / (1.0 + rho)
    y = (y + rho * ry) / (1.0 + rho)
    sd = 0.004
    f = SeamFeatures(x + sd * rng.standard_normal(n), y + sd * rng.standard_normal(n),
                     np.full(n, 8e3))
    found, smooth = detect_out_of_seam({"right": r}, {"right": ro}, {"right": f})
    got = [(e.contact, e.first_rev, e.last_rev) for e in found]
    assert len(got) == 1, got
    # the set-up: below the upper threshold until the band deepens
    assert np.nanmax(smooth["right"][150:188]) < SeamSettings().on_score
    assert got[0][0] == "roof"
    assert abs(got[0][1] - 150) <= 8 and abs(got[0][2] - 299) <= 3


def _sump_in(rng: np.random.Generator, n: int, leading: bool, first_lines: tuple[float, float],
             rock: tuple[int, float] | None) -> tuple[Revolutions, RevolutionRoles,
                                                     SeamFeatures]:
    """One pass's sump-in (slow all along) of a drum: coal whose ratios stray by
    ``first_lines`` (x, y) over the first 40 revolutions as the web engages, and rock of
    share ``rock[1]`` of the load from the first revolution to ``rock[0]``."""
    r, ro = _drum("left", n, leading)
    ro = dataclasses.replace(ro, slow=np.ones(n, dtype=bool))
    fade = np.clip(1.0 - np.arange(n) / 40.0, 0.0, 1.0)
    x = COAL[leading][0] + first_lines[0] * fade
    y = COAL[leading][1] + first_lines[1] * fade
    if rock is not None:
        b, share = rock
        rx, ry = rock_direction(leading, "roof" if leading else "floor")
        x[:b] = (x[:b] + share * rx) / (1 + share)
        y[:b] = (y[:b] + share * ry) / (1 + share)
    sd = 0.015      # a sump-in's first lines are light: noisy ratios
    f = SeamFeatures(x + sd * rng.standard_normal(n), y + sd * rng.standard_normal(n),
                     np.linspace(1e3, 10e3, n))
    return r, ro, f


def test_rock_from_a_sump_ins_first_lines_is_found_backwards() -> None:
    # Fresh shift 37's left drum (trailing) met a 0.30 m floor band from the first
    # lines of the log's first sump-in: its ratios moved by (0.14, 0.25), a rock share
    # of about 0.3. The forward scan learns the sump-in's baseline on the rock and sees
    # nothing; scanned backwards the baseline is the coal after it.
    for seed in range(3):
        rng = np.random.default_rng(40 + seed)
        r, ro, f = _sump_in(rng, 300, False, (0.0, 0.0), (120, 0.3))
        found, smooth = detect_out_of_seam({"left": r}, {"left": ro}, {"left": f})
        got = [(e.contact, e.first_rev, e.last_rev) for e in found]
        assert len(got) == 1, (seed, got)
        assert got[0][0] == "floor" and got[0][1] <= 2 and abs(got[0][2] - 119) <= 3, got
        assert np.nanmax(smooth["left"][:120]) > SeamSettings().on_score
        # a shallower band, a share of 0.1 (about 0.1 m)
        r, ro, f = _sump_in(rng, 300, False, (0.0, 0.0), (80, 0.1))
        found, _ = detect_out_of_seam({"left": r}, {"left": ro}, {"left": f})
        assert [(e.first_rev <= 2, abs(e.last_rev - 79) <= 4) for e in found] == [(True, True)]
        # with a second band later in the sump-in (the forward scan's), both
        r, ro, f = _sump_in(rng, 300, False, (0.0, 0.0), (80, 0.3))
        rx, ry = rock_direction(False, "floor")
        f.x[180:220] = (f.x[180:220] + 0.3 * rx) / 1.3
        f.y[180:220] = (f.y[180:220] + 0.3 * ry) / 1.3
        found, _ = detect_out_of_seam({"left": r}, {"left": ro}, {"left": f})
        got = sorted((e.first_rev, e.last_rev) for e in found)
        assert len(got) == 2 and got[0][0] <= 2 and abs(got[0][1] - 79) <= 3, got
        assert abs(got[1][0] - 180) <= 3 and abs(got[1][1] - 219) <= 3, got
        # blind without the backward scan (a scale so wide it says nothing)
        r, ro, f = _sump_in(rng, 300, False, (0.0, 0.0), (120, 0.3))
        wide = SeamSettings(backward_scale=10.0)
        assert detect_out_of_seam({"left": r}, {"left": ro}, {"left": f}, settings=wide)[0] == []


def test_first_lines_straying_in_coal_are_no_rock() -> None:
    # A sump-in's first lines (the end ring, then the vane taking their chips) load the
    # drum in another direction than the later ones: the trailing drum's y up to 0.05
    # lower and x higher (fresh shift 37). Freely scored backwards that is 1.7 scales a
    # revolution, an episode once averaged over nine; along the rock's direction it is
    # none, even at twice that.
    for seed in range(4):
        rng = np.random.default_rng(50 + seed)
        for stray in ((0.05, -0.05), (0.1, -0.1)):
            r, ro, f = _sump_in(rng, 300, False, stray, None)
            assert detect_out_of_seam({"left": r}, {"left": ro}, {"left": f})[0] == [], \
                (seed, stray)


def test_a_drifting_horizontal_force_error_is_no_rock() -> None:
    # The honest world's F_x carries skid friction the estimator does not know: x moves
    # by 0.05-0.1 within a few hundred revolutions (docs/report.md, issue 16). That is no
    # rock; a roof band (y down) in the same drift still is.
    rng = np.random.default_rng(26)
    n = 3000
    r, ro = _drum("right", n, True)
    f = _features(rng, n, True, [(2000, 2040, "roof", 0.15)])
    drift = 0.1 * np.sin(np.arange(n) * 2 * np.pi / 400.0)
    f.x[:] = f.x + drift
    found, _ = detect_out_of_seam({"right": r}, {"right": ro}, {"right": f})
    assert [(e.contact, abs(e.first_rev - 2000) <= 2, abs(e.last_rev - 2039) <= 3)
            for e in found] == [("roof", True, True)]


def test_light_revolutions_are_not_scored() -> None:
    # A drum entering the face: its load ramps up from zero and an additive force error
    # e moves y by e/L. Revolutions under min_load_share of the role's full-speed load
    # are not scored, whatever their ratios.
    rng = np.random.default_rng(27)
    n = 800
    r, ro = _drum("left", n, False)
    f = _features(rng, n, False, [])
    light = slice(300, 400)
    f.load_n[light] = 0.2 * float(np.median(f.load_n))
    f.y[light] = f.y[light] + 0.3                 # floor-like, from e/L alone
    found, score = detect_out_of_seam({"left": r}, {"left": ro}, {"left": f})
    assert found == []
    assert np.isnan(score["left"][light]).all()
    everything = SeamSettings(min_load_share=0.0)
    assert len(detect_out_of_seam({"left": r}, {"left": ro}, {"left": f},
                                  settings=everything)[0]) == 1
