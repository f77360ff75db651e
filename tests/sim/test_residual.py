"""Plain-coal forces carry little beyond the paper's internal model (Sec. 6, 8, Table 2).

The paper's fiducial forces are a steady offset plus harmonics of twice drum speed
(Fig. 6: peaks beyond the 7th harmonic under 5 % of the largest), and its harmonic-7
estimator tracks them to 0.2-1.3 % RMSE of their means (Table 2): what is neither
periodic in drum angle up to order 14 nor slow is about 1 % of the mean at most. Ours
comes from hardness heterogeneity, chip breakage and the pick-passing content of the
lacing; artificial steps (a chip cut off at the bench, an edge force switching with the
engagement, hardness looked up cell by cell) would add several per cent.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from model.cutting import bench_chip
from model.params import ShearerParams
from sim import build_scenario
from tests.sim.analysis import order_residual
from tests.sim.conftest import record

RESIDUAL_SEED = 1
RUN_S = 80.0
STEADY_S = 40.0          # drums fully engaged from about 20 s
WINDOW_S = 1.5           # about one drum revolution (1.35 s)
TOLERANCE = 0.015        # residual sd over |mean|, every force
FORCES = (("F_nl", "theta_dl"), ("F_nr", "theta_dr"), ("F_xl", "theta_dl"),
          ("F_xr", "theta_dr"), ("F_yl", "theta_dl"), ("F_yr", "theta_dr"),
          ("T_cl", "theta_dl"), ("T_cr", "theta_dr"))


@pytest.fixture(scope="module")
def truth_forces(sim_params: ShearerParams) -> tuple[dict[str, np.ndarray], float]:
    """Steady plain-coal forces and drum angles at the /truth/forces rate."""
    columns = [n for n, _ in FORCES] + ["theta_dl", "theta_dr"]
    rec = record(build_scenario("plain-coal", sim_params, RESIDUAL_SEED, RUN_S), sim_params,
                 columns)
    dt = sim_params.simulation.step
    every = round(1.0 / (sim_params.simulation.truth_rate * dt))
    first = round(STEADY_S / dt)
    return {c: rec[first::every, k] for k, c in enumerate(columns)}, every * dt


@pytest.mark.parametrize(("name", "angle"), FORCES)
def test_forces_are_offset_plus_drum_orders_up_to_14(
        truth_forces: tuple[dict[str, np.ndarray], float], name: str, angle: str) -> None:
    """Per 1.5 s window: constant + drum orders 2, 4, ..., 14 leave <= 1.5 % of the mean."""
    data, dt = truth_forces
    res = order_residual(data[name], data[angle], round(WINDOW_S / dt))
    assert res <= TOLERANCE, (name, res)


def test_bench_chip_fades_continuously_to_zero_at_the_bench() -> None:
    """The trailing drum's chip near the bench (model.cutting.bench_chip): full far below
    it, zero once the chip's inner edge is past it, continuous and monotone in between,
    and equal to the layer-by-layer integral it stands for."""
    h, breakout = 0.06, 4.0
    theta = math.radians(26.0)                        # a pick above the drum axis
    s_up, c_up = math.sin(theta), math.cos(theta)
    L = breakout * h * c_up
    gaps = np.linspace(-2.0 * h, 2.0 * L, 4001)
    he = np.array([bench_chip(g, h, s_up, c_up, breakout) for g in gaps])
    assert np.all(he[gaps >= L] == pytest.approx(h, rel=1e-12))
    assert np.all(he[gaps <= -h * s_up] == 0.0)
    step = gaps[1] - gaps[0]
    assert np.all(np.diff(he) >= -1e-15)
    assert np.abs(np.diff(he)).max() <= step * h / L * 1.0001   # slope at most h / L
    u = (np.arange(20000) + 0.5) / 20000 * h
    for g in (-0.5 * h * s_up, 0.3 * L, 0.9 * L):
        layers = np.clip((g + u * s_up) / L, 0.0, 1.0).mean() * h
        assert bench_chip(g, h, s_up, c_up, breakout) == pytest.approx(layers, rel=1e-6)
    # A pick level with the axis (no chip height): the tip's own taper.
    assert bench_chip(0.5 * breakout * h, h, 0.0, 1.0, breakout) == pytest.approx(
        0.5 * h, rel=1e-12)
