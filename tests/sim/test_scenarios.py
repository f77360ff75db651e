"""Scenario definitions: shift structure, calibration manoeuvres, a shift slice runs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from model.params import ShearerParams
from sim import SCENARIOS, ScenarioError, build_scenario, default_duration
from tests.sim.analysis import COL
from tests.sim.conftest import SEED, record

DT = 1e-3


def test_names_and_default_durations(sim_params: ShearerParams) -> None:
    assert SCENARIOS == ("plain-coal", "shift", "calibration", "demo")
    assert default_duration("shift", sim_params) == 8 * 3600.0
    assert default_duration("plain-coal", sim_params) == 600.0
    with pytest.raises(ScenarioError, match="unknown scenario 'x'"):
        build_scenario("x", sim_params, 1)


def test_shift_structure(sim_params: ShearerParams) -> None:
    sc = build_scenario("shift", sim_params, SEED)
    assert 6 <= len(sc.passes) <= 9
    directions = [p.direction for p in sc.passes]
    assert all(a == -b for a, b in itertools.pairwise(directions))
    assert all(p.snake_length_m == sim_params.shift.snake_length for p in sc.passes)
    # Turnarounds last 2-4 min: the machine stands from the pass start until it reverses.
    for p in sc.passes[1:]:
        moving = [c for c in sc.commands if c.t_s > p.t_start_s and c.v_cmd_m_s != 0.0]
        assert 120.0 <= moving[0].t_s - p.t_start_s <= 240.0 + 1e-9
        assert moving[0].v_cmd_m_s * p.direction > 0.0
    speeds = {abs(c.v_cmd_m_s) for c in sc.commands}
    cut = sim_params.haulage.cut_speed
    assert speeds == {0.0, cut, cut * sim_params.haulage.sump_speed_ratio}
    # A crib break with the drums off.
    assert any(not c.drum_left_on and c.t_s > 3600.0 for c in sc.commands)
    # Lost picks are Poisson: a handful per shift at most, on both drums over seeds.
    counts = [len(build_scenario("shift", sim_params, s).pick_failures) for s in range(20)]
    assert 0.5 <= np.mean(counts) <= 4.0


def test_shift_slice_runs_with_sump_taper(sim_params: ShearerParams) -> None:
    """The first 90 s of a shift: the drums spin up and the web tapers in."""
    rec = record(build_scenario("shift", sim_params, SEED, 90.0), sim_params)
    t = np.arange(rec.shape[0]) * DT
    assert rec[t > 30, COL["x_dot"]].mean() == pytest.approx(
        sim_params.haulage.cut_speed * sim_params.haulage.sump_speed_ratio, rel=0.1)
    torque = np.abs(rec[:, COL["T_cr"]])
    early = torque[(t > 20) & (t < 40)].mean()
    late = torque[(t > 70) & (t < 90)].mean()
    assert 0.0 < early < late   # engagement grows along the snake


def test_calibration_bias_steps_move_chassis_strain_force_only(
        sim_params: ShearerParams) -> None:
    """Flitting, drums off: the Eq. (24) chassis force follows F_hr - F_hl exactly, once
    the skids' friction difference (the face's friction varies under them) is taken out."""
    sc = build_scenario("calibration", sim_params, SEED, 110.0)
    rec = record(sc, sim_params)
    t = np.arange(rec.shape[0]) * DT
    levels = []
    for k in range(7):
        m = (t > 20.0 + 12 * k + 6) & (t < 20.0 + 12 * (k + 1))
        levels.append([rec[m, COL[c]].mean() for c in
                       ("eps_force_c", "F_hr", "F_hl", "x_dot", "F_fl", "F_fr", "T_cr")])
    lv = np.array(levels)
    bias = np.array([0, 40e3, 0, -40e3, 80e3, -80e3, 0])
    d_haul = (lv[:, 1] - lv[:, 2]) - (lv[0, 1] - lv[0, 2])
    np.testing.assert_allclose(d_haul, 2 * bias, atol=0.5e3)
    d_friction = (lv[:, 4] - lv[:, 5]) - (lv[0, 4] - lv[0, 5])
    np.testing.assert_allclose(lv[:, 0] - lv[0, 0] - d_friction, d_haul, atol=0.5e3)
    np.testing.assert_allclose(lv[:, 3], sim_params.haulage.flit_speed, rtol=0.01)
    assert np.abs(lv[:, 6]).max() == 0.0                        # no cutting


def test_skid_friction_stays_in_its_range_and_varies(sim_params: ShearerParams) -> None:
    """The friction under each skid while flitting 30 m: within physics.md's 0.15-0.30,
    and not constant (the face's friction field); the ideal machine's is the file's."""
    from sim import ideal_machine

    sc = build_scenario("calibration", sim_params, SEED, 110.0)
    rec = record(sc, sim_params, ["mu_l", "mu_r", "F_fl", "F_nl", "x_dot"])
    tol = sim_params.tolerance
    assert tol.mu_min <= rec[:, :2].min() and rec[:, :2].max() <= tol.mu_max
    assert np.ptp(rec[:, 0]) > 0.005
    moving = np.abs(rec[:, 4]) > 0.2
    ratio = np.abs(rec[moving, 2] / rec[moving, 3])     # |F_f| / F_n: tanh(v/v_s) = 1 here
    np.testing.assert_allclose(ratio, rec[moving, 0], rtol=1e-6)
    ideal = record(build_scenario("calibration", sim_params, SEED, 30.0), sim_params,
                   ["mu_l", "mu_r"], machine=ideal_machine(sim_params))
    assert np.all(ideal == sim_params.environment.mu)


def test_calibration_then_cuts_with_both_drums(sim_params: ShearerParams) -> None:
    sc = build_scenario("calibration", sim_params, SEED)
    rec = record(sc, sim_params, ["T_cl", "T_cr", "x_dot"])
    t = np.arange(rec.shape[0]) * DT
    steady = t > sc.duration_s - 60.0
    assert np.abs(rec[steady, 0]).mean() > 20e3
    assert np.abs(rec[steady, 1]).mean() > 30e3
    assert rec[steady, 2].mean() == pytest.approx(sim_params.haulage.cut_speed, rel=0.05)
