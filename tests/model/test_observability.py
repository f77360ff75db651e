"""Observability of the augmented system (paper Sec. 7)."""

from __future__ import annotations

import numpy as np
import pytest

from model import measurement as meas
from model.observability import augmented_system, observability_rank
from model.shaping import DESIGNS

THETA_P = np.array([0.01, 0.38, -0.15])  # theta_z, beta_l, beta_r [rad]
X_P = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 4.65, -4.65])
MINIMAL = (*meas.STATE_MEAS_NAMES, "eps_c")


def rank(design: str, measurements: tuple[str, ...], pv: np.ndarray) -> tuple[int, int]:
    d = DESIGNS[design]
    F, H = augmented_system(d, measurements, X_P, THETA_P, pv, drum_speed=(4.65, -4.65))
    scale = np.concatenate([np.ones(7), 1e4 * np.ones(d.n_states)])
    return observability_rank(F, H, state_scale=scale), F.shape[0]


def test_minimal_set_observable_for_step_design(pv: np.ndarray) -> None:
    r, n = rank("step", MINIMAL, pv)
    assert (r, n) == (15, 15)


def test_without_chassis_strain_rank_deficient(pv: np.ndarray) -> None:
    r, n = rank("step", meas.STATE_MEAS_NAMES, pv)
    assert r == n - 1


@pytest.mark.parametrize("design", sorted(DESIGNS))
def test_default_sensor_set_observable_for_every_design(pv: np.ndarray, design: str) -> None:
    r, n = rank(design, meas.MEASUREMENT_NAMES, pv)
    assert r == n


def test_rank_function_on_known_systems() -> None:
    # A chain of integrators observed at its end is observable; observed at its start not.
    n = 6
    F = np.diag(np.ones(n - 1), 1)
    H_end = np.zeros((1, n))
    H_end[0, 0] = 1.0
    H_start = np.zeros((1, n))
    H_start[0, -1] = 1.0
    assert observability_rank(F, H_end) == n
    assert observability_rank(F, H_start) == 1
    # Two identical decoupled oscillators summed into one output: one pair unobservable.
    w = 3.0
    R = np.array([[0.0, w], [-w, 0.0]])
    F2 = np.block([[R, np.zeros((2, 2))], [np.zeros((2, 2)), R]])
    H2 = np.array([[1.0, 0.0, 1.0, 0.0]])
    assert observability_rank(F2, H2) == 2
