"""Lost-pick templates and feed coupling against a brute-force sum over the picks.

The oracle sums every pick's force at each drum angle, independently of the Fourier
algebra of :mod:`report.signature`: the chip law of ``sim/_kernels.py`` :func:`cut_drum`
(feed times the cosine from the travel direction in the uncut front half; for the
trailing drum faded to the bench by the simulator's own :func:`bench_chip`) plus the
edge force, or the plain law (the chip alone, cut off at the bench) the feed coupling is
derived from.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from model.cutting import BREAKOUT_CHIPS, EDGE_FULL_CHIP_M, bench_chip
from model.lacing import build_lacing
from model.params import ShearerParams
from report.signature import feed_coupling, lacing_picks, templates
from tests.conftest import assert_close

N = 7200
_BENCH = np.frompyfunc(bench_chip, 5, 1)


def _drum_torque(params: ShearerParams, *, drum: str, direction: float, leading: bool,
                 lost: tuple[int, ...] = (), wobble: complex = 0.0, plain: bool = False,
                 feed_ratio: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Torque of a drum over one turn (``theta``, ``T``), picks summed one by one.

    ``wobble``: the drum axis speed is ``1 + Re(wobble e^{i chi})`` (``chi`` the angle
    turned); each pick's feed is its advance over the half turn before it enters.
    ``plain``: the chip alone, cut off at the bench (no breakout, no edge force).
    """
    cut = params.cutting
    metres_per_rad = feed_ratio * params.haulage.cut_speed / params.drum.speed
    lac = build_lacing(params.drum)
    sigma = 1.0 if drum == "left" else -1.0
    R = params.drum.radius
    s_b = (params.seam.height - params.drum.diameter - R) / R
    chi = (np.arange(N) + 0.5) * 2 * math.pi / N      # angle turned
    theta = sigma * chi                                 # the drum's own angle
    T = np.zeros(N)
    for i in range(lac.n_picks):
        if i in lost:
            continue
        j = lac.line_of_pick[i]
        partner_lost = any(lac.line_of_pick[q] == j for q in lost if q != i)
        psi = theta + lac.phase_rad[i]
        c = direction * np.cos(psi)
        # the pick entered the front half where c last turned positive: the turned angle
        # of that entry, chi_e, for each sample
        cross = np.flatnonzero((c > 0) & (np.roll(c, 1) <= 0))
        last = np.full(N, -1)
        last[cross] = cross
        last = np.maximum.accumulate(last)
        entry_chi = np.where(last >= 0, chi[np.maximum(last, 0)],
                             chi[cross[-1]] - 2 * math.pi)
        half = math.pi * (2.0 if partner_lost else 1.0)
        # feed = integral of the speed over the turned angle before entry
        feed = half + np.real(
            wobble * (np.exp(1j * entry_chi) - np.exp(1j * (entry_chi - half))) / 1j)
        h = metres_per_rad * feed * np.maximum(c, 0.0)
        if plain:
            if not leading:
                h = h * (np.sin(psi) < s_b)
            T += sigma * R * lac.line_width_m[j] * h
            continue
        if not leading:
            h = np.where(h > 0, _BENCH(R * (s_b - np.sin(psi)), h, np.sin(psi), c,
                                       BREAKOUT_CHIPS).astype(float), 0.0)
        F_c = cut.K_c_coal * lac.line_width_m[j] * h + cut.F_edge * np.minimum(
            h / EDGE_FULL_CHIP_M, 1.0)
        T += sigma * R * F_c
    return theta, T


def _c(theta: np.ndarray, y: np.ndarray, k: int) -> complex:
    return complex(2.0 * np.mean(y * np.exp(-1j * k * theta)))


@pytest.mark.parametrize(("drum", "direction", "leading"), [
    ("right", 1.0, True), ("left", -1.0, True), ("left", 1.0, False), ("right", -1.0, False)])
def test_lost_pick_imbalance_is_its_share_at_its_angle(params: ShearerParams, drum: str,
                                                       direction: float, leading: bool) -> None:
    picks = lacing_picks(params)
    # two vane picks and an end-ring pick cutting, a vane pick at the sump-in's half speed
    for feed_ratio, lost in ((1.0, 12), (1.0, 23), (1.0, 37), (0.5, 12)):
        S1 = templates(params, drum=drum, direction=direction, leading=leading,
                       share=float(picks.share[lost]), feed_ratio=feed_ratio).T_c[1]
        theta, T = _drum_torque(params, drum=drum, direction=direction, leading=leading,
                                lost=(lost,), feed_ratio=feed_ratio)
        z = _c(theta, T, 1) / float(np.mean(T)) / S1
        expected = picks.share[lost] * np.exp(1j * picks.angle_rad[lost])
        # exact but for the discretisation and the mean torque (which the lost pick's
        # partner keeps but for the edge force: the same volume is cut)
        assert_close(z, expected, rtol=0, atol=2e-3 * abs(expected) + 2e-4,
                     err_msg=f"pick {lost} at {feed_ratio} of the feed")


@pytest.mark.parametrize(("drum", "direction", "leading"), [
    ("right", 1.0, True), ("left", -1.0, True), ("left", 1.0, False), ("right", -1.0, False)])
def test_what_a_lost_pick_adds_to_the_imbalance_the_report_reads(
        params: ShearerParams, drum: str, direction: float, leading: bool) -> None:
    # The report divides by a vane pick's template whichever pick is lost; an end-ring
    # pick (1/64 of the web) then moves the imbalance by its share times its gain, which
    # the brute-force drum gives to 1.5 % in every role (the gain is the four roles'
    # mean: 1.073 leading, 1.086 trailing).
    picks = lacing_picks(params)
    S1 = templates(params, drum=drum, direction=direction, leading=leading).T_c[1]
    for lost in (12, 37):
        theta, T = _drum_torque(params, drum=drum, direction=direction, leading=leading,
                                lost=(lost,))
        z = _c(theta, T, 1) / float(np.mean(T)) / S1
        expected = picks.step(1)[lost]
        assert_close(z, expected, rtol=0, atol=0.015 * abs(expected),
                     err_msg=f"pick {lost}")
    ring = picks.share < picks.share.max()
    assert_close(picks.gain1[ring], 1.08, rtol=0.01)
    assert_close(picks.gain1[~ring], 1.0, rtol=1e-12)
    # what a plain share would have missed, for the ring pick
    assert abs(z - picks.share[37] * np.exp(1j * picks.angle_rad[37])) > 0.05 * abs(expected)


@pytest.mark.parametrize(("drum", "direction", "leading"), [
    ("right", 1.0, True), ("left", 1.0, False)])
def test_edge_force_and_breakout_move_the_template(params: ShearerParams, drum: str,
                                                   direction: float, leading: bool) -> None:
    # The plain chip law (no edge force, a sharp bench) misreads a lost vane pick: the
    # simulator's drum shows 0.95 (leading) and 0.86 at 0.14 rad (trailing) of the
    # plain template's imbalance, as the tuning seeds' logs did (docs/report.md).
    plain = dataclasses.replace(params, cutting=dataclasses.replace(params.cutting,
                                                                    F_edge=0.0))
    theta, T = _drum_torque(params, drum=drum, direction=direction, leading=leading,
                            lost=(12,))
    z_sim = _c(theta, T, 1) / float(np.mean(T))
    theta, T = _drum_torque(params, drum=drum, direction=direction, leading=leading,
                            lost=(12,), plain=True)
    z_plain = _c(theta, T, 1) / float(np.mean(T))
    ratio = z_sim / z_plain
    if leading:
        assert_close(abs(ratio), 0.95, rtol=0.02)
        assert abs(np.angle(ratio)) < 0.01
        # without the edge force the leading template is the plain one
        S = templates(plain, drum=drum, direction=direction, leading=leading).T_c[1]
        assert_close(S, -direction * math.pi / 2, rtol=1e-6)
    else:
        assert_close(abs(ratio), 0.86, rtol=0.03)
        assert 0.10 < abs(np.angle(ratio)) < 0.18


def test_healthy_drum_has_no_odd_orders(params: ShearerParams) -> None:
    theta, T = _drum_torque(params, drum="right", direction=1.0, leading=True)
    for k in (1, 3, 5):
        assert abs(_c(theta, T, k)) < 1e-9 * abs(np.mean(T))
    theta, T = _drum_torque(params, drum="left", direction=1.0, leading=False)
    for k in (1, 3, 5):
        assert abs(_c(theta, T, k)) < 1e-9 * abs(np.mean(T))
    assert abs(_c(theta, T, 2)) > 1e-3 * abs(np.mean(T))


def test_leading_template_is_the_closed_form(params: ShearerParams) -> None:
    # leading drum, chip law max(d cos psi, 0) and no edge force: S_1 = -d pi / 2
    # (domain-facts 4.1)
    plain = dataclasses.replace(params, cutting=dataclasses.replace(params.cutting,
                                                                    F_edge=0.0))
    for d in (1.0, -1.0):
        S = templates(plain, drum="right", direction=d, leading=True).T_c[1]
        assert_close(S, -d * math.pi / 2, rtol=1e-6)
    assert_close(feed_coupling(params, drum="left", direction=1.0, leading=True)[0], -0.5,
                 rtol=1e-6)


@pytest.mark.parametrize(("drum", "direction", "leading"), [
    ("right", 1.0, True), ("left", 1.0, True), ("left", 1.0, False), ("right", -1.0, False)])
def test_feed_wobble_coupling(params: ShearerParams, drum: str, direction: float,
                              leading: bool) -> None:
    eps = 0.02 * np.exp(0.8j)
    theta, T = _drum_torque(params, drum=drum, direction=direction, leading=leading,
                            wobble=eps, plain=True)
    sigma = 1.0 if drum == "left" else -1.0
    # the wobble in the drum's own angle frame (conjugate for the clockwise drum)
    eps_theta = eps if sigma > 0 else np.conj(eps)
    beta, beta2 = feed_coupling(params, drum=drum, direction=direction, leading=leading)
    got = _c(theta, T, 1) / float(np.mean(T))
    want = beta * eps_theta + beta2 * np.conj(eps_theta)
    assert_close(got, want, rtol=0, atol=0.01 * abs(want))


def test_lacing_matches_the_simulator(params: ShearerParams) -> None:
    picks = lacing_picks(params)
    lac = build_lacing(params.drum)
    assert picks.n == 2 * (params.drum.vane_lines + params.drum.ring_lines)
    assert_close(picks.angle_rad, lac.phase_rad, rtol=0, atol=0)
    # two picks a line, the lines share the web
    assert_close(picks.share.sum(), 2.0, rtol=1e-12)
