"""The out-of-seam detector on synthetic load-direction series (fixed seeds)."""

from __future__ import annotations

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
    r = Revolutions(drum, np.arange(n), np.arange(n), t0, t0 + REV_NS - 1, 0.135 * np.arange(n),
                    np.full(n, 0.1), np.full(n, 4.65), np.ones(n, dtype=bool),
                    dict.fromkeys(("F_n", "F_x", "F_y", "T_c"), z),
                    dict.fromkeys(("F_n", "F_x", "F_y", "T_c"), z),
                    dict.fromkeys(("F_n", "F_x", "F_y", "T_c"), z),
                    {q: np.zeros((n, 2), complex) for q in ("F_x", "F_y", "T_c")})
    ones = np.ones(n, dtype=bool)
    roles = RevolutionRoles(np.zeros(n, dtype=np.int64), np.ones(n, dtype=np.int64),
                            ones if leading else ~ones, ones, ones, ones, ones, ~ones)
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
    feats = {"right": _features(rng, n, True, [(300, 330, "roof", 0.05)])}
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
