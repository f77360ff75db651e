"""Fault signatures: lost pick (domain-facts 4.1) and out-of-seam cutting (2.4).

Each fault run is paired with a run of the same seed without the fault: the hardness
field and the chip-breakage draws are shared engagement by engagement, so differences
isolate the fault.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from model.lacing import build_lacing
from model.params import ShearerParams
from sim import Band, PickFailure, build_scenario
from sim import _kernels as kern
from tests.sim.analysis import COL, order_fit, sync_average
from tests.sim.conftest import SEED, record, with_changes

DT = 1e-3


def drum_x(rec: np.ndarray, t_s: float, pv: np.ndarray) -> tuple[float, float]:
    """Global x of the left and right drum axes at time ``t_s`` of a record."""
    z = np.zeros(kern.NZ)
    z[:7] = rec[round(t_s / DT), :7]
    X_l, _, X_r, _ = kern.drum_centres(z, pv)
    return X_l, X_r


@pytest.fixture(scope="module")
def lost_pick_runs(sim_params: ShearerParams) -> tuple[np.ndarray, np.ndarray, int]:
    base = build_scenario("plain-coal", sim_params, SEED, 110.0)
    pick = 12  # a vane pick of the leading (right) drum
    fault = with_changes(base, pick_failures=(PickFailure(50.0, "right", pick),))
    cols = ["theta_dr", "T_cr", "F_xr", "F_yr"]
    return record(base, sim_params, cols), record(fault, sim_params, cols), pick


def test_lost_pick_adds_once_per_revolution_torque(lost_pick_runs, sim_params) -> None:  # type: ignore[no-untyped-def]
    healthy, faulty, pick = lost_pick_runs
    t = np.arange(healthy.shape[0]) * DT
    after = t > 55.0
    theta = healthy[after, 0]
    d_torque = np.abs(faulty[after, 1]) - np.abs(healthy[after, 1])
    a, b, c = order_fit(d_torque, theta, 1)
    mean = np.abs(healthy[after, 1]).mean()
    lacing = build_lacing(sim_params.drum)
    s_j = lacing.line_width_m[lacing.line_of_pick[pick]]
    expected = math.pi / 2 * s_j / sim_params.drum.web   # (pi/2)/N_lines for equal spacing
    assert math.hypot(a, b) / mean == pytest.approx(expected, rel=0.30)
    # The mean torque is unchanged to first order (the same volume is cut).
    assert abs(c) / mean < 0.02
    # Delta|T| = -A cos(theta_d + phi_i) for a drum cutting towards +x: the phase
    # locates the pick.
    phi = math.pi - math.atan2(b, a)
    err = (phi - lacing.phase_rad[pick] + math.pi) % (2 * math.pi) - math.pi
    # 0.4 rad: harder plies shift the cut's centre of action off mid-height.
    assert abs(err) < 0.4, (phi, lacing.phase_rad[pick])


def test_lost_pick_shows_in_synchronous_average_before_and_after(lost_pick_runs) -> None:  # type: ignore[no-untyped-def]
    """Within the faulty run alone: the 1x part of the synchronous average appears."""
    _, faulty, _ = lost_pick_runs
    t = np.arange(faulty.shape[0]) * DT
    amps = []
    for window in ((20.0, 50.0), (60.0, 110.0)):
        m = (t >= window[0]) & (t < window[1])
        avg = sync_average(np.abs(faulty[m, 1]), faulty[m, 0])
        amps.append(2.0 * np.abs(np.fft.rfft(avg)[1]) / avg.size / avg.mean())
    assert amps[1] > 2.0 * amps[0], amps
    assert amps[1] > 0.05, amps


def test_lost_pick_puts_odd_orders_into_drum_forces(lost_pick_runs) -> None:  # type: ignore[no-untyped-def]
    healthy, faulty, _ = lost_pick_runs
    t = np.arange(healthy.shape[0]) * DT
    after = t > 55.0
    theta = healthy[after, 0]
    for col in (2, 3):
        diff = faulty[after, col] - healthy[after, col]
        a1, b1, _ = order_fit(diff, theta, 1)
        a2, b2, _ = order_fit(diff, theta, 2)
        assert math.hypot(a1, b1) > 2.0 * math.hypot(a2, b2)


@pytest.fixture(scope="module")
def band_runs(sim_params: ShearerParams) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """A 0.2 m sandstone roof band for the leading drum, a 0.15 m shale floor band for the
    trailing one; load control off so both runs cut at the same speed."""
    params = sim_params.replace("haulage", load_control_gain=0.0)
    base = build_scenario("plain-coal", params, SEED, 170.0)
    healthy = record(base, params)
    pv = params.plant_vector()
    roof0, roof1 = drum_x(healthy, 55.0, pv)[1], drum_x(healthy, 105.0, pv)[1]
    floor0, floor1 = drum_x(healthy, 115.0, pv)[0], drum_x(healthy, 160.0, pv)[0]
    bands = (Band(roof0, roof1, "roof", 0.2, "sandstone"),
             Band(floor0, floor1, "floor", 0.15, "shale"))
    banded = record(with_changes(base, bands=bands), params)
    return healthy, banded, {"params": 0.0}


def window_mean(rec: np.ndarray, name: str, t0: float, t1: float) -> float:
    t = np.arange(rec.shape[0]) * DT
    return float(rec[(t >= t0) & (t < t1), COL[name]].mean())


def test_sandstone_overcut_raises_torque_by_the_rock_share(band_runs, sim_params) -> None:  # type: ignore[no-untyped-def]
    healthy, banded, _ = band_runs
    # The drum is fully in the band (tapers 0.5 m) from about 62 s to 98 s.
    t_h = abs(window_mean(healthy, "T_cr", 65.0, 95.0))
    t_b = abs(window_mean(banded, "T_cr", 65.0, 95.0))
    cut = sim_params.cutting
    expected = 0.2 / sim_params.drum.diameter * (cut.ratio_sandstone - 1.0)
    assert t_b / t_h - 1.0 == pytest.approx(expected, rel=0.30)
    # The rock really is in the record: penetration about 0.2 m, sandstone.
    t = np.arange(banded.shape[0]) * DT
    m = (t >= 65.0) & (t < 95.0)
    assert banded[m, COL["roof_depth_r"]].max() == pytest.approx(0.2, abs=0.03)
    assert banded[m, COL["roof_mat_r"]].max() == 2.0


def test_roof_and_floor_contact_change_F_y_in_opposite_senses(band_runs) -> None:  # type: ignore[no-untyped-def]
    healthy, banded, _ = band_runs
    d_roof = window_mean(banded, "F_yr", 65.0, 95.0) - window_mean(healthy, "F_yr", 65.0, 95.0)
    d_floor = (window_mean(banded, "F_yl", 122.0, 152.0)
               - window_mean(healthy, "F_yl", 122.0, 152.0))
    # Roof contact on the leading drum pushes it down; floor contact on the trailing one up.
    assert d_roof < 0.0 < d_floor, (d_roof, d_floor)
    # The trailing drum's torque rises too (shale, 0.15 m of its 1.3 m cut).
    assert abs(window_mean(banded, "T_cl", 122.0, 152.0)) > 1.05 * abs(
        window_mean(healthy, "T_cl", 122.0, 152.0))
