"""The pick-failure detector on synthetic imbalance series (fixed seeds).

The imbalance of a drum is its lost picks' shares at their angles plus noise
(:mod:`report.signature`); the noise here is white, complex Gaussian, of the size the
estimator gives (2.5 % of the web per revolution).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from model.params import ShearerParams
from report.picks import PickSettings, detect_pick_failures
from report.signature import LacingPicks, lacing_picks
from tests.report.helpers import complex_noise

SD = 0.025


@pytest.fixture(scope="module")
def picks(params: ShearerParams) -> LacingPicks:
    return lacing_picks(params)


def _lost(picks: LacingPicks, j: int, order: int = 1) -> complex:
    return complex(picks.share[j] * np.exp(1j * order * picks.angle_rad[j]))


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
