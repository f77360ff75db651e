"""The pick-failure detector on synthetic imbalance series (fixed seeds).

The imbalance of a drum is its lost picks' shares (times their templates' gains) at
their angles plus noise (:mod:`report.signature`); the noise here is white, complex
Gaussian, of the size the estimator gives (2.5 % of the web per revolution).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from model.params import ShearerParams
from report.picks import (
    PickFailure,
    PickSettings,
    _Kappa,
    _relabel,
    _sump_in,
    detect_pick_failures,
    unengaged,
)
from report.signature import LacingPicks, lacing_picks
from tests.conftest import assert_close
from tests.report.helpers import complex_noise

SD = 0.025


@pytest.fixture(scope="module")
def picks(params: ShearerParams) -> LacingPicks:
    return lacing_picks(params)


def _lost(picks: LacingPicks, j: int, order: int = 1) -> complex:
    return complex(picks.step(order)[j])


def _run(z: np.ndarray, picks: LacingPicks, segment: np.ndarray | None = None,
         z3: np.ndarray | None = None, **settings: float):  # type: ignore[no-untyped-def]
    usable = np.ones(z.shape[0], dtype=bool)
    seg = np.zeros(z.shape[0], dtype=np.int64) if segment is None else segment
    return detect_pick_failures(z, usable, seg, "right", picks, z3=z3,
                                settings=PickSettings(**settings))  # type: ignore[arg-type]


def test_no_alarm_on_a_healthy_drum(picks: LacingPicks) -> None:
    # 20 000 revolutions: an 8-hour shift of cutting
    z = complex_noise(np.random.default_rng(11), 20_000, SD)
    events, sigma = _run(z, picks)
    assert events == []
    assert sigma == pytest.approx(SD, rel=0.05)


def test_vane_pick_found_within_a_few_revolutions(picks: LacingPicks) -> None:
    rng = np.random.default_rng(12)
    z = complex_noise(rng, 600, SD)
    z[300:] += _lost(picks, 12)
    events, _ = _run(z, picks)
    assert len(events) == 1
    e = events[0]
    assert abs(e.onset_rev - 300) <= 2
    assert e.detect_rev - 300 <= 8          # latency in revolutions
    assert e.pick_index == 12
    assert abs(math.remainder(e.angle_rad - picks.angle_rad[12], 2 * math.pi)) < 0.05
    assert e.share == pytest.approx(picks.share[12], rel=0.1)
    assert e.confidence > 0.99


def test_end_ring_pick_needs_longer_but_is_found(picks: LacingPicks) -> None:
    # 1/64 of the web: ten times below the noise of one revolution
    rng = np.random.default_rng(13)
    z = complex_noise(rng, 1500, SD)
    z[500:] += _lost(picks, 37)
    events, _ = _run(z, picks)
    assert len(events) == 1
    assert abs(events[0].onset_rev - 500) <= 40
    assert 500 < events[0].detect_rev < 800        # within 300 revolutions
    assert picks.share[events[0].pick_index] == pytest.approx(picks.share[37])


def test_second_loss_on_an_imbalanced_drum(picks: LacingPicks) -> None:
    rng = np.random.default_rng(14)
    z = complex_noise(rng, 900, SD)
    z[200:] += _lost(picks, 5)
    z[600:] += _lost(picks, 20)
    events, _ = _run(z, picks)
    assert [e.pick_index for e in events] == [5, 20]
    assert all(abs(e.onset_rev - t) <= 2 for e, t in zip(events, (200, 600), strict=True))


def test_end_ring_picks_between_frequent_vane_losses(picks: LacingPicks) -> None:
    # A drum losing a pick every 200-250 revolutions in one pass, at the estimator's
    # imbalance noise on a real shift (0.5 % of the web per revolution): its staircase
    # must not pass for slow wander, which would hide the small end-ring steps (the
    # last one was missed on 5 of 6 seeds when the wander was measured with the steps).
    rng = np.random.default_rng(21)
    z = complex_noise(rng, 1700, 0.005)
    losses = {250: 5, 500: 29, 750: 20, 1000: 37, 1250: 12, 1450: 31}
    for rev, j in losses.items():
        z[rev:] += _lost(picks, j)
    events, _ = _run(z, picks)
    assert len(events) == len(losses)
    for e, (rev, j) in zip(events, losses.items(), strict=True):
        assert abs(e.onset_rev - rev) <= 30
        assert picks.share[e.pick_index] == pytest.approx(picks.share[j])


def test_drum_already_imbalanced_when_the_log_starts(picks: LacingPicks) -> None:
    # lost while the machine sumped in: the first full-web level is not zero
    rng = np.random.default_rng(15)
    z = complex_noise(rng, 300, SD) + _lost(picks, 9)
    events, _ = _run(z, picks)
    assert len(events) == 1
    assert events[0].onset_rev == 0
    assert events[0].pick_index == 9


def test_level_kept_across_a_role_change_is_no_event(picks: LacingPicks) -> None:
    # a pass boundary: the same lost pick, the level off by 15 % (template mismatch)
    rng = np.random.default_rng(16)
    z = complex_noise(rng, 800, SD)
    z[100:] += _lost(picks, 12)
    z[400:] *= 1.0
    z[400:] += 0.15 * _lost(picks, 12) * np.exp(0.1j)
    seg = np.zeros(800, dtype=np.int64)
    seg[400:] = 1
    events, _ = _run(z, picks, seg)
    assert [e.pick_index for e in events] == [12]


def test_loss_during_a_turnaround_is_found_at_the_next_pass(picks: LacingPicks) -> None:
    rng = np.random.default_rng(17)
    z = complex_noise(rng, 800, SD)
    z[400:] += _lost(picks, 30 - 10)
    seg = np.zeros(800, dtype=np.int64)
    seg[400:] = 1
    events, _ = _run(z, picks, seg)
    assert len(events) == 1
    assert events[0].onset_rev == 400


def _role_change(picks: LacingPicks, before: tuple[int, ...], stop: tuple[int, ...],
                 mismatch: complex, rng: np.random.Generator) -> np.ndarray:
    """Two passes of 500 revolutions: ``before`` lost in the first (200 apart), ``stop`` in the stop
    between them; the second pass sees the first's level off by ``mismatch`` of it (the
    change of role)."""
    z = complex_noise(rng, 1000, 0.006)
    for k, j in enumerate(before):
        z[100 + 200 * k:] += _lost(picks, j)
    z[500:] += (mismatch * sum((_lost(picks, j) for j in before), 0j)
                + sum((_lost(picks, j) for j in stop), 0j))
    return z


def test_two_end_ring_picks_lost_in_a_stop_on_an_imbalanced_drum(
        picks: LacingPicks) -> None:
    # Development shift 29's right drum: pick 20 (vane) and 38 (end ring) lost before,
    # a level of 0.078 of the web; end-ring picks 30 and 43 lost in the stop at the face
    # end, a step of 0.029 across the change of role, whose 10 % of the level (0.008)
    # makes it 3.7 standard deviations: under the scan's threshold (22 for its square),
    # over the head test's (12). A role change off by twice its allowance, whichever
    # way, is no event.
    seg = np.zeros(1000, dtype=np.int64)
    seg[500:] = 1
    for seed in range(4):
        rng = np.random.default_rng(90 + seed)
        z = _role_change(picks, (20, 38), (30, 43), 0j, rng)
        events, _ = _run(z, picks, seg)
        assert [e.pick_index for e in events][:2] == [20, 38], f"seed {seed}"
        later = events[2:]
        # found at the head; which end-ring picks two of them are, one step cannot say
        assert later and all(e.onset_rev == 500 and picks.width[e.pick_index] < 0.02
                             for e in later), f"seed {seed}"
        # with the scan's threshold at the head too, they are not seen
        events, _ = _run(z, picks, seg, head_threshold=22.0)
        assert [e.pick_index for e in events] == [20, 38], f"seed {seed}"
        z = _role_change(picks, (20, 38), (), 0.2 * np.exp(0.5j * math.pi * seed), rng)
        events, _ = _run(z, picks, seg)
        assert [e.pick_index for e in events] == [20, 38], f"seed {seed}"


def _face_end(picks: LacingPicks, first: int, stop: int, sump: int,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, np.ndarray, dict[int, int]]:
    """A pass with pick ``first`` lost, then pick ``stop`` lost in the stop at the face
    end and pick ``sump`` in the late sump-in of the next pass (the shift logs' case).

    Returns ``z, usable, sump_mask, segment, engagement, t_loss``: 500 full-web
    revolutions, 100 of the sump-in (engagement 0.8 to 1, the picks of lines not yet
    engaged missing from the imbalance) and 500 full-web ones; noise of the estimate's
    size (0.006 of the web per revolution).
    """
    n_full, n_sump = 500, 100
    n = 2 * n_full + n_sump
    e = np.ones(n)
    e[n_full:n_full + n_sump] = np.linspace(0.8, 1.0, n_sump, endpoint=False)
    lost_at = {first: 200, stop: n_full, sump: n_full + 50}
    z = complex_noise(rng, n, 0.006)
    seen = 1.0 - unengaged(picks, e)
    for j, k in lost_at.items():
        z[k:] += _lost(picks, j) * seen[k:, j]
    seg = np.zeros(n, dtype=np.int64)
    seg[n_full:] = 1
    sump_mask = np.zeros(n, dtype=bool)
    sump_mask[n_full:n_full + n_sump] = True
    return z, ~sump_mask, sump_mask, seg, e, lost_at


def test_picks_lost_at_a_face_end_told_apart_in_the_sump_in(picks: LacingPicks) -> None:
    # Picks 13 and 6 nearly cancel at order 1 (their sum is half a pick): across the
    # change of pass they are one small step; in the sump-in, one is lost before it
    # (seen at its head) and one during it.
    z, usable, sump, seg, e, lost_at = _face_end(picks, 12, 13, 6,
                                                 np.random.default_rng(52))
    events, _ = detect_pick_failures(z, usable, seg, "right", picks, sump=sump,
                                     engagement=e)
    assert [ev.pick_index for ev in events] == [12, 13, 6]
    assert abs(events[1].onset_rev - lost_at[13]) <= 2
    assert abs(events[2].onset_rev - lost_at[6]) <= 3
    # the full web alone sees one step of half a pick's share between the passes
    events, _ = detect_pick_failures(z, usable, seg, "right", picks)
    assert [ev.pick_index for ev in events][:1] == [12]
    assert not {13, 6} <= {ev.pick_index for ev in events}


def test_sump_in_adds_back_the_found_picks_of_lines_not_yet_engaged(
        picks: LacingPicks) -> None:
    # Pick 26 (the deepest vane line, engaged from 0.94 of the web) found lost before:
    # the raw sump-in imbalance lacks it until its line engages, a ramp of a pick's
    # share; with it added back only pick 6's step remains.
    rng = np.random.default_rng(53)
    n = 100
    e = np.linspace(0.8, 1.0, n, endpoint=False)
    seen = 1.0 - unengaged(picks, e)
    z = complex_noise(rng, n, 0.006) + _lost(picks, 26) * seen[:, 26]
    z[50:] += _lost(picks, 6)
    known = [PickFailure("right", 0, 0, _lost(picks, 26), 100.0, 0.01, 1.0, 26, 1.0,
                         [(26, 1.0)])]
    st = PickSettings()
    kappa = _Kappa(np.concatenate(([0j], np.cumsum(z))), 0.006 ** 2, st)
    found = _sump_in(z, None, e, picks, known, 0.006 ** 2, kappa, st)
    assert found is not None
    use, xs, _, _, steps = found
    assert use.size == n
    assert len(steps) == 1 and abs(steps[0].onset - 50) <= 2
    assert_close(steps[0].step, _lost(picks, 6), rtol=0, atol=0.01)
    assert_close(xs[:40].mean(), _lost(picks, 26), rtol=0, atol=0.005)
    # A found pick whose candidates sit on two lines (24 engages at 0.88-0.94 of the
    # web, 26 at 0.94-1.0): the sump-in's ramp tells which, even against the odds the
    # full web gave. Taken on the wrong line, its share would show as a ramp down at
    # 0.88 and up at 0.94: two steps of a pick's share that are no loss.
    for prior in (0.6, 0.4, 0.2):
        known[0].candidates = [(24, prior), (26, 1.0 - prior)]
        known[0].pick_index = 24 if prior > 0.5 else 26
        found = _sump_in(z, None, e, picks, known, 0.006 ** 2, kappa, st)
        assert found is not None, f"prior {prior}"
        _, xs, _, _, steps = found
        assert [abs(s.onset - 50) <= 2 for s in steps] == [True], f"prior {prior}"
        assert_close(xs[:40].mean(), _lost(picks, 26), rtol=0, atol=0.005)


def test_sump_in_tells_a_found_picks_line_for_the_report(picks: LacingPicks) -> None:
    # Found on the full web as pick 24 (0.6) or 26 (0.4), one line apart (0.88 and 0.94
    # of the web): a sump-in's raw imbalance grows by the pick's share where its line
    # engages, and the report takes the line it shows (the pick index right for 3 more
    # of the 148 losses of the tuning and development shifts, no detection changed).
    st = PickSettings()
    n = 100
    e = np.linspace(0.8, 1.0, n, endpoint=False)
    seen = 1.0 - unengaged(picks, e)
    for true in (26, 24):
        rng = np.random.default_rng(54 + true)
        z = complex_noise(rng, n, 0.006) + _lost(picks, true) * seen[:, true]
        known = [PickFailure("right", 0, 0, _lost(picks, 24), 100.0, 0.01, 1.0, 24, 0.6,
                             [(24, 0.6), (26, 0.4)])]
        lost = {24}
        kappa = _Kappa(np.concatenate(([0j], np.cumsum(z))), 0.006 ** 2, st)
        _relabel(z, e, picks, known, lost, 0.006 ** 2, kappa, st)
        assert known[0].pick_index == true and lost == {true}, true
        assert known[0].pick_index_probability > 0.99
        assert known[0].candidates[0][0] == true


def test_sump_in_adds_no_event_on_a_drum_with_a_deep_line_lost(picks: LacingPicks) -> None:
    # Pick 26 lost long before: its line engages at 0.94-1.0 of the web, a ramp of a
    # pick's share in the raw sump-in imbalance, which is no new loss (whether the
    # found pick's line is certain enough to add it back, or the sump-in is not used).
    for seed in range(6):
        z, usable, sump, seg, e, _ = _face_end(picks, 26, 13, 6,
                                               np.random.default_rng(60 + seed))
        lost = 1.0 - unengaged(picks, e)
        z -= _lost(picks, 13) * lost[:, 13] * (np.arange(z.shape[0]) >= 500)
        z -= _lost(picks, 6) * lost[:, 6] * (np.arange(z.shape[0]) >= 550)
        events, _ = detect_pick_failures(z, usable, seg, "right", picks, sump=sump,
                                         engagement=e)
        assert [ev.pick_index for ev in events] == [26], f"seed {seed}"


def test_pick_whose_line_is_still_engaging_as_the_sump_in_ends_is_one_event(
        picks: LacingPicks) -> None:
    # The first sump-in of a log (a healthy drum so far) on a drum that lost pick 27 on
    # the deepest vane line (0.94-1.0 of the web) in the stop before: its line engages
    # in the sump-in's last revolutions and is not whole when the full web starts (here
    # at 0.985 of the web). The sump-in finds it growing in; the rest of its line at the
    # full web's start is no second lost pick (fresh shift 27 reported an end-ring pick
    # there, 0.0235 of the web, before the full web's level counted that rest).
    for seed in range(4):
        rng = np.random.default_rng(70 + seed)
        n_sump, n_full = 60, 500
        n = n_sump + n_full
        e = np.ones(n)
        e[:n_sump] = np.linspace(0.8, 0.985, n_sump)
        z = complex_noise(rng, n, 0.006) + _lost(picks, 27) * (1.0 - unengaged(picks, e)[:, 27])
        sump = np.zeros(n, dtype=bool)
        sump[:n_sump] = True
        events, _ = detect_pick_failures(z, ~sump, np.zeros(n, dtype=np.int64), "left",
                                         picks, sump=sump, engagement=e)
        assert [ev.pick_index for ev in events] == [27], f"seed {seed}"


def test_pick_whose_line_engages_early_in_the_sump_in_is_one_event(
        picks: LacingPicks) -> None:
    # Pick 22 (its line at 0.81-0.88 of the web) lost in the stop before the sump-in: in
    # the late sump-in (from 0.8 of the web) its line engages over a third of the window
    # and the step search cut that ramp into pieces, each reported as a lost pick (fresh
    # shifts 30 and 33: two false picks each). The step the ramp shows is taken as the
    # pick lost before, and the sump-in read again with it known. With pick 13 lost in
    # the same stop (its line engaged all along) both are found.
    for seed in range(4):
        for lost in ((22,), (13, 26)):
            rng = np.random.default_rng(80 + seed)
            n_sump, n_full = 100, 400
            n = n_sump + n_full
            e = np.ones(n)
            e[:n_sump] = np.linspace(0.8, 1.0, n_sump, endpoint=False)
            seen = 1.0 - unengaged(picks, e)
            z = complex_noise(rng, n, 0.006)
            for j in lost:
                z += _lost(picks, j) * seen[:, j]
            sump = np.zeros(n, dtype=bool)
            sump[:n_sump] = True
            events, _ = detect_pick_failures(z, ~sump, np.zeros(n, dtype=np.int64), "left",
                                             picks, sump=sump, engagement=e)
            got = [ev.pick_index for ev in events]
            assert len(got) == len(lost), (seed, lost, got)
            # the line engaging is told by its shape; an engaged one only by its angle
            assert lost[-1] in got, (seed, lost, got)


def test_two_picks_lost_together_are_two_events(picks: LacingPicks) -> None:
    rng = np.random.default_rng(18)
    z = complex_noise(rng, 600, SD)
    z[300:] += _lost(picks, 2) + _lost(picks, 6)
    events, _ = _run(z, picks)
    assert len(events) == 2
    assert {e.onset_rev for e in events} == {events[0].onset_rev}
    assert abs(sum(e.step for e in events) - (_lost(picks, 2) + _lost(picks, 6))) < 0.01


def test_two_picks_lost_in_one_stop_told_apart_by_order_3(picks: LacingPicks) -> None:
    # Vane picks 13 and 26 sit 109 degrees apart: lost together (shift seed 19's right
    # drum lost them within one turnaround) their order-1 steps add up to 1.17 times one
    # pick's share, between them, which one pick explains within its template error.
    # At order 3 they are 327 degrees apart and add up to 1.9 shares.
    assert abs(math.remainder(picks.angle_rad[26] - picks.angle_rad[13], 2 * math.pi)) \
        == pytest.approx(1.9, abs=0.05)
    rng = np.random.default_rng(23)
    n = 900
    z = complex_noise(rng, n, 0.005)
    z3 = complex_noise(rng, n, 0.009)      # the order-3 imbalance's noise on the shifts
    for j in (13, 26):
        z[400:] += _lost(picks, j)
        z3[400:] += _lost(picks, j, order=3)
    alone, _ = _run(z, picks)
    assert len(alone) == 1
    both, _ = _run(z, picks, z3=z3)
    assert sorted(e.pick_index for e in both) == [13, 26]
    assert all(abs(e.onset_rev - 400) <= 2 for e in both)


def test_order_3_splits_no_single_loss(picks: LacingPicks) -> None:
    # every vane and end-ring pick lost alone, once each on its own drum: one event each
    rng = np.random.default_rng(24)
    for j in range(picks.n):
        z = complex_noise(rng, 600, 0.005)
        z3 = complex_noise(rng, 600, 0.009)
        z[300:] += _lost(picks, j)
        z3[300:] += _lost(picks, j, order=3)
        events, _ = _run(z, picks, z3=z3)
        assert len(events) == 1, (j, [e.pick_index for e in events])
        assert picks.share[events[0].pick_index] == pytest.approx(picks.share[j])


def test_transient_that_does_not_stay_is_no_event(picks: LacingPicks) -> None:
    rng = np.random.default_rng(19)
    z = complex_noise(rng, 600, SD)
    z[300:306] += 0.08          # a six-revolution disturbance (a stop, a bump)
    events, _ = _run(z, picks)
    assert events == []


def test_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="glr_threshold"):
        PickSettings(glr_threshold=0.0)
