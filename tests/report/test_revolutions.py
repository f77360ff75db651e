"""Synchronous averaging on drum angle: coefficients of known signals, turn bookkeeping."""

from __future__ import annotations

import math

import numpy as np

from report.revolutions import cut_revolutions
from tests.conftest import assert_close

SPEED = 4.65


def _signal(n_rev: float, *, speed_wobble: float = 0.0, direction: float = 1.0):  # type: ignore[no-untyped-def]
    dt = 0.02
    t = np.arange(int(n_rev * 2 * math.pi / SPEED / dt)) * dt
    # drum angle with a 5 % speed wobble: the coefficients must not care (midpoint rule
    # in angle, not in time)
    theta = direction * (SPEED * t + speed_wobble * np.sin(0.3 * t))
    c1, c2, c3 = 0.1 * np.exp(0.7j), 0.3 * np.exp(-1.2j), 0.05 * np.exp(2.0j)
    y = 1.0 + np.real(c1 * np.exp(1j * theta) + c2 * np.exp(2j * theta)
                      + c3 * np.exp(3j * theta))
    t_ns = (t * 1e9).astype(np.int64) + 1_700_000_000_000_000_000
    return t_ns, np.mod(theta, 2 * math.pi), y, (c1, c2, c3)


def test_coefficients_of_a_known_periodic_signal() -> None:
    t_ns, theta, y, (c1, c2, c3) = _signal(20.5, speed_wobble=0.3)
    n = t_ns.shape[0]
    forces = {"F_n": y, "F_x": y, "F_y": y, "T_c": 2.0 * y}
    r = cut_revolutions(t_ns, theta, np.zeros(n), forces, np.zeros(n, dtype=bool),
                        drum="left", nominal_speed_rad_s=SPEED, n_orders=4)
    assert r.n == 20  # the incomplete last turn is dropped
    assert r.valid.all()
    c = r.coef["F_x"]
    # 67 samples a turn, midpoint rule: errors of order (dtheta)^2
    assert_close(c[:, 0], 1.0, rtol=0, atol=2e-3)
    assert_close(c[:, 1], c1, rtol=0, atol=3e-3)
    assert_close(c[:, 2], c2, rtol=0, atol=3e-3)
    assert_close(c[:, 3], c3, rtol=0, atol=3e-3)
    assert_close(np.abs(c[:, 4]), 0.0, rtol=0, atol=3e-3)
    assert_close(r.mean["T_c"], 2.0, rtol=0, atol=4e-3)
    assert_close(r.speed_rad_s, SPEED, rtol=0.08)
    assert (r.peak["T_c"] <= 2.0 * 1.46).all()


def test_clockwise_drum_gives_the_same_coefficients_in_its_angle() -> None:
    t_ns, theta, y, (c1, _, _) = _signal(10.5, direction=-1.0)
    n = t_ns.shape[0]
    forces = {"F_n": y, "F_x": y, "F_y": y, "T_c": y}
    r = cut_revolutions(t_ns, theta, np.zeros(n), forces, np.zeros(n, dtype=bool),
                        drum="right", nominal_speed_rad_s=SPEED, n_orders=2)
    assert r.n == 10
    assert_close(r.coef["T_c"][:, 1], c1, rtol=0, atol=3e-3)


def test_turns_at_the_wrong_speed_or_with_gaps_are_not_valid() -> None:
    t_ns, theta, y, _ = _signal(12.5)
    n = t_ns.shape[0]
    gap = np.zeros(n, dtype=bool)
    gap[n // 2] = True
    forces = {"F_n": y, "F_x": y, "F_y": y, "T_c": y}
    r = cut_revolutions(t_ns, theta, np.linspace(0, 5, n), forces, gap, drum="left",
                        nominal_speed_rad_s=SPEED)
    assert r.valid.sum() == r.n - 1
    slow = cut_revolutions(t_ns, theta, np.zeros(n), forces, np.zeros(n, dtype=bool),
                           drum="left", nominal_speed_rad_s=2.0 * SPEED)
    assert not slow.valid.any()
    assert_close(r.haul_m_s, 5.0 / ((t_ns[-1] - t_ns[0]) * 1e-9), rtol=0.03)


def test_too_short_input_gives_no_revolution() -> None:
    z = np.zeros(2)
    r = cut_revolutions(np.array([0, 1], dtype=np.int64), z, z,
                        {"F_n": z, "F_x": z, "F_y": z, "T_c": z}, np.zeros(2, dtype=bool),
                        drum="left", nominal_speed_rad_s=SPEED)
    assert r.n == 0
