"""Physics tests of the plant model, Eq. (1)-(13), errata applied."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from model import plant
from tests.conftest import assert_close
from tests.model.symbolic import derive

RNG_SEED = 20261213


def random_point(rng: np.random.Generator):  # type: ignore[no-untyped-def]
    theta_z = rng.uniform(-0.3, 0.3)
    beta_l = rng.uniform(-0.5, 0.8)
    beta_r = rng.uniform(-0.5, 0.8)
    x_p = rng.normal(0.0, [0.3, 0.1, 0.05, 0.2, 0.2, 5.0, 5.0])
    y_f = rng.normal(0.0, [3e5, 2e5, 3e4, 3e4, 4e4, 4e4, 5e4, 5e4])
    u = rng.normal(0.0, [1e5, 1e5, 5e4, 5e4, 1e5, 1e5])
    s_f = rng.uniform(-1.0, 1.0)
    return np.array([theta_z, beta_l, beta_r]), x_p, y_f, u, s_f


def test_mass_matrix_symmetric_positive_definite_over_range(pv: np.ndarray) -> None:
    for theta_z in np.linspace(-0.35, 0.35, 8):
        for beta_l in np.linspace(-0.6, 0.9, 8):
            for beta_r in np.linspace(-0.6, 0.9, 8):
                M = plant.mass_matrix(np.array([theta_z, beta_l, beta_r]), pv)
                assert_close(M, M.T, rtol=0, atol=0)
                eig = np.linalg.eigvalsh(M)
                assert eig.min() > 1e3, (theta_z, beta_l, beta_r, eig.min())


def test_exact_model_matches_independent_symbolic_derivation(pv: np.ndarray) -> None:
    fM, fR, _ = derive()
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(25):
        theta_p, x_p, y_f, u, s_f = random_point(rng)
        th, b_l, b_r = theta_p
        q = (1.0, 2.0, th, b_l - th, b_r + th, 0.3, 0.7)
        M_sym = np.array(fM(q, tuple(x_p), tuple(y_f), tuple(u), s_f, tuple(pv)), dtype=float)
        f_sym = np.array(fR(q, tuple(x_p), tuple(y_f), tuple(u), s_f, tuple(pv)),
                         dtype=float).ravel()
        M = plant.mass_matrix(theta_p, pv)
        f = plant.rhs(x_p, y_f, u, theta_p, pv, s_f, True)
        scale_M = np.abs(M_sym).max()
        assert_close(M, M_sym, rtol=1e-9, atol=1e-9 * scale_M)
        assert_close(f, f_sym, rtol=1e-9, atol=1e-9 * np.abs(f_sym).max())


def test_paper_variant_differs_only_by_haulage_velocity_terms(pv: np.ndarray) -> None:
    """With M_h = 0 the paper's Eq. (7) is the exact Lagrangian right-hand side."""
    rng = np.random.default_rng(RNG_SEED + 1)
    pv0 = pv.copy()
    pv0[plant.iM_h] = 0.0
    for _ in range(20):
        theta_p, x_p, y_f, u, s_f = random_point(rng)
        exact = plant.rhs(x_p, y_f, u, theta_p, pv0, s_f, True)
        paper = plant.rhs(x_p, y_f, u, theta_p, pv0, s_f, False)
        assert_close(paper, exact, rtol=1e-12, atol=1e-9)
    # ... and with M_h the two differ (the mismatch the estimator lives with).
    theta_p, x_p, y_f, u, s_f = random_point(rng)
    diff = plant.rhs(x_p, y_f, u, theta_p, pv, s_f, True) - plant.rhs(
        x_p, y_f, u, theta_p, pv, s_f, False)
    assert np.abs(diff[:3]).max() > 1.0


def test_kinetic_energy_conserved_without_gravity_and_forces(pv: np.ndarray) -> None:
    pv0 = pv.copy()
    pv0[plant.ig] = 0.0
    zeros_f, zeros_u = np.zeros(8), np.zeros(6)

    def ode(_t: float, z: np.ndarray) -> np.ndarray:
        q, v = z[:7], z[7:]
        theta_p = np.array([q[2], q[3] + q[2], q[4] - q[2]])
        return np.concatenate([v, plant.accelerations(v, zeros_f, zeros_u, theta_p, pv0,
                                                      0.0, True)])

    def energy(z: np.ndarray) -> float:
        q, v = z[:7], z[7:]
        theta_p = np.array([q[2], q[3] + q[2], q[4] - q[2]])
        return 0.5 * float(v @ plant.mass_matrix(theta_p, pv0) @ v)

    z0 = np.array([0, 0, 0.05, 0.2, 0.3, 0, 0, 0.4, -0.2, 0.3, 0.8, -0.6, 4.6, -4.6])
    sol = solve_ivp(ode, (0.0, 10.0), z0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=np.linspace(0, 10, 51))
    assert sol.success
    E = np.array([energy(z) for z in sol.y.T])
    drift = np.abs(E - E[0]).max() / E[0]
    assert drift < 1e-6, drift
    # The motion is not trivial: the arms swing through a range of angles.
    assert np.ptp(sol.y[3]) > 1.0


def test_static_balance_on_skids_carries_the_weight(params, pv: np.ndarray) -> None:  # type: ignore[no-untyped-def]
    """Standing still (drums idle, arms held): solve f_p = 0 for the skid forces."""
    theta_p = np.array([0.02, 0.35, -0.15])
    x_p = np.zeros(7)
    _, dfdy, dfdu = plant.rhs_jacobians(x_p, theta_p, pv, 0.0, True)
    # Unknowns: F_nl, F_nr, M_rl, M_rr and a chassis-local longitudinal support force
    # (the haulage chain holds the machine on the slope).
    base = plant.rhs(x_p, np.zeros(8), np.zeros(6), theta_p, pv, 0.0, True)
    A = np.column_stack([dfdy[:5, 0], dfdy[:5, 1], dfdu[:5, 4], dfdu[:5, 5],
                         dfdu[:5, 0] + dfdu[:5, 1]])
    sol = np.linalg.solve(A, -base[:5])
    F_nl, F_nr = sol[0], sol[1]
    weight = (params.chassis.M_c + 2 * params.arm.M_a) * params.environment.g
    # On a slope the normal forces carry the weight component normal to the pans.
    assert_close(F_nl + F_nr, weight * np.cos(theta_p[0]), rtol=1e-9)
    assert F_nl > 0 and F_nr > 0
    # Arm weights hold the arms down: the cylinders push up.
    assert sol[2] > 0 and sol[3] > 0
    # Moment balance about the CM puts more load on the side of the heavier arm moment.
    assert_close(plant.rhs(x_p, np.array([F_nl, F_nr, 0, 0, 0, 0, 0, 0]),
                           np.array([sol[4], sol[4], 0, 0, sol[2], sol[3]]),
                           theta_p, pv, 0.0, True)[:5], np.zeros(5), rtol=0, atol=1e-6)


@pytest.mark.parametrize("exact", [False, True])
def test_jacobians_match_central_differences(pv: np.ndarray, exact: bool) -> None:
    rng = np.random.default_rng(RNG_SEED + 2)
    for _ in range(10):
        theta_p, x_p, y_f, u, s_f = random_point(rng)
        A, B, G = plant.state_jacobians(x_p, theta_p, pv, s_f, exact)

        def fx(xp: np.ndarray, yf: np.ndarray, uu: np.ndarray,
               theta_p: np.ndarray = theta_p, s_f: float = s_f) -> np.ndarray:
            return plant.accelerations(xp, yf, uu, theta_p, pv, s_f, exact)

        for J, arg, h in ((A, 0, 1e-5), (B, 1, 1.0), (G, 2, 1.0)):
            base = [x_p, y_f, u]
            num = np.zeros_like(J)
            for k in range(J.shape[1]):
                plus = [b.copy() for b in base]
                minus = [b.copy() for b in base]
                step = h * max(1.0, abs(base[arg][k]))
                plus[arg][k] += step
                minus[arg][k] -= step
                num[:, k] = (fx(*plus) - fx(*minus)) / (2 * step)
            assert_close(J, num, rtol=1e-6, atol=1e-6 * np.abs(num).max())


def test_compiled_kernels_match_numpy_twin(pv: np.ndarray) -> None:
    rng = np.random.default_rng(RNG_SEED + 3)
    for _ in range(10):
        theta_p, x_p, y_f, u, s_f = random_point(rng)
        for exact in (False, True):
            assert_close(plant.rhs.py_func(x_p, y_f, u, theta_p, pv, s_f, exact),
                         plant.rhs(x_p, y_f, u, theta_p, pv, s_f, exact), rtol=1e-13, atol=1e-9)
            for a, b in zip(plant.rhs_jacobians.py_func(x_p, theta_p, pv, s_f, exact),
                            plant.rhs_jacobians(x_p, theta_p, pv, s_f, exact), strict=True):
                assert_close(a, b, rtol=1e-13, atol=1e-9)
        assert_close(plant.mass_matrix.py_func(theta_p, pv), plant.mass_matrix(theta_p, pv),
                     rtol=1e-14)
