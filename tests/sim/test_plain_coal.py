"""Plain-coal realism against the paper (Sec. 6, Fig. 5-6, Table 2); tolerances stated."""

from __future__ import annotations

import math

import numpy as np
import pytest

from model.params import ShearerParams
from tests.sim.analysis import (
    COL,
    harmonic_peaks,
    peak_deviation,
    smoothed_peak_deviation,
)

DT = 1e-3
STEADY_S = 40.0  # drums fully engaged from about 20 s (start-up as in Fig. 5)

#: Table 2 fiducial means [N, N m].
TABLE2 = {"F_nl": 305e3, "F_nr": 152e3, "F_xl": 28.4e3, "F_xr": 21.1e3, "F_yl": -29.3e3,
          "F_yr": 40.8e3, "T_cl": 38.3e3, "T_cr": -49.2e3}
CUTTING = (("F_xl", "theta_dl"), ("F_xr", "theta_dr"), ("F_yl", "theta_dl"),
           ("F_yr", "theta_dr"), ("T_cl", "theta_dl"), ("T_cr", "theta_dr"))


def steady(rec: np.ndarray, name: str) -> np.ndarray:
    t = np.arange(rec.shape[0]) * DT
    return np.asarray(rec[t >= STEADY_S, COL[name]])


@pytest.mark.parametrize("name", list(TABLE2))
def test_fiducial_means_within_25_percent_of_table2(plain_coal: np.ndarray, name: str) -> None:
    mean = steady(plain_coal, name).mean()
    assert mean / TABLE2[name] == pytest.approx(1.0, abs=0.25), (name, mean)


def test_start_from_standstill_then_engagement(plain_coal: np.ndarray) -> None:
    t = np.arange(plain_coal.shape[0]) * DT
    early = t < 1.0
    # Standing, drums stopped, no cutting.
    assert np.abs(plain_coal[early, COL["x_dot"]]).max() < 1e-3
    assert np.abs(plain_coal[early, COL["theta_dr_dot"]]).max() < 1e-6
    assert np.abs(plain_coal[early, COL["T_cr"]]).max() == 0.0
    # Drums at speed and machine at cut speed before the drums reach the coal ...
    spun = (t > 3.0) & (t < 4.0)
    assert np.abs(plain_coal[spun, COL["theta_dr_dot"]]).min() > 4.5
    engaged = np.flatnonzero(np.abs(plain_coal[:, COL["T_cr"]]) > 1e3)
    assert 5.0 < t[engaged[0]] < 15.0
    # ... and loads build up to steady cutting within 25 s.
    assert np.abs(plain_coal[(t > 25) & (t < 30), COL["T_cr"]]).mean() > 0.8 * np.abs(
        steady(plain_coal, "T_cr")).mean()


def test_right_drum_leads_and_does_more_of_the_cutting(plain_coal: np.ndarray,
                                                       sim_params: ShearerParams) -> None:
    assert steady(plain_coal, "x_dot").mean() == pytest.approx(
        sim_params.haulage.cut_speed, rel=0.05)
    assert steady(plain_coal, "beta_r").mean() > math.radians(15.0)   # ranged to the roof
    assert steady(plain_coal, "beta_l").mean() < math.radians(-5.0)   # ranged to the floor
    right = np.abs(steady(plain_coal, "T_cr").mean())
    left = np.abs(steady(plain_coal, "T_cl").mean())
    share = right / (right + left)
    assert 0.5 < share < 0.7, share   # Table 2: 56 %
    # Drums keep their sense: left counter-clockwise, right clockwise.
    assert steady(plain_coal, "theta_dl_dot").min() > 0.0
    assert steady(plain_coal, "theta_dr_dot").max() < 0.0


@pytest.mark.parametrize(("name", "angle"), CUTTING)
def test_periodic_part_of_cutting_loads_is_plausible(plain_coal: np.ndarray, name: str,
                                                     angle: str) -> None:
    """Paper: the periodic part deviates up to about 40 % from the mean."""
    dev = peak_deviation(steady(plain_coal, name), steady(plain_coal, angle))
    assert 0.15 <= dev <= 0.60, (name, dev)


def test_skid_forces_vary_only_a_few_percent(plain_coal: np.ndarray) -> None:
    """Paper: support forces vary between 2 % and 8 % from their mean (smoothed over one
    drum revolution; the rigid body on two skids is statically determinate, so F_n
    follows the drum loads' slow changes)."""
    omega = np.abs(steady(plain_coal, "theta_dr_dot")).mean()
    window = round(2.0 * math.pi / omega / DT)
    devs = [smoothed_peak_deviation(steady(plain_coal, n), window) for n in ("F_nl", "F_nr")]
    assert max(devs) >= 0.02, devs
    assert max(devs) <= 0.08, devs
    assert min(devs) >= 0.005, devs


@pytest.mark.parametrize("name", ["F_xr", "F_yr", "T_cr", "T_cl"])
def test_spectrum_peaks_at_multiples_of_twice_drum_speed(plain_coal: np.ndarray,
                                                         name: str) -> None:
    """Paper Fig. 6: harmonics of 2 x drum speed; beyond the 7th under 5 % of the largest."""
    omega = np.abs(steady(plain_coal, "theta_dr_dot")).mean()
    x = steady(plain_coal, name)
    peaks = harmonic_peaks(x, DT, 2.0 * omega, 12)
    assert peaks.argmax() < 7
    assert peaks[7:].max() < 0.05, peaks
    # The largest spectral line above 1 rad/s sits on a multiple of 2 x drum speed.
    y = (x - x.mean()) * np.hanning(x.size)
    w = 2.0 * math.pi * np.fft.rfftfreq(x.size, DT)
    spec = np.abs(np.fft.rfft(y))
    spec[w < 1.0] = 0.0
    w_peak = w[spec.argmax()]
    k = round(w_peak / (2.0 * omega))
    assert k >= 1
    assert abs(w_peak - k * 2.0 * omega) < 0.3, (w_peak, omega)
