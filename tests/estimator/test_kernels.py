"""Properties of the compiled kernels that their speed relies on."""

from __future__ import annotations

import numpy as np
import pytest

from estimator import _kernels as K
from model.shaping import DESIGNS
from tests.conftest import assert_close


@pytest.mark.parametrize("n", [20, 57, 99, 111, 127, 141])
def test_downdate_keeps_the_covariance_exactly_symmetric(n: int) -> None:
    # P - W W^T, with W W^T by a BLAS product whose two mirrored entries may round apart
    # (they do on some OpenBLAS kernels): P stays exactly symmetric, and equals the
    # product's result to rounding.
    rng = np.random.default_rng(n)
    for m in range(1, K.MAX_ROWS + 1):
        R = rng.standard_normal((n, n))
        P = R @ R.T
        P = 0.5 * (P + P.T)
        WT = 0.1 * rng.standard_normal((K.MAX_ROWS, n))
        expected = P - WT[:m].T @ WT[:m]
        K.downdate(P, WT, m, np.empty((n, n)))
        assert np.array_equal(P, P.T), (n, m)
        assert_close(P, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_repaired_covariance_is_exactly_symmetric_and_positive_definite() -> None:
    rng = np.random.default_rng(5)
    n = 111
    V = np.linalg.qr(rng.standard_normal((n, n)))[0]
    w = rng.uniform(-0.5, 2.0, n)             # a few negative eigenvalues
    P = (V * w) @ V.T
    P[3, 7] += 1e-9                            # and an antisymmetric part
    assert K.repair_covariance(P)
    assert np.array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0.0


def test_common_step_noise_is_exactly_symmetric() -> None:
    rng = np.random.default_rng(9)
    x_f = 1e4 * rng.standard_normal(30)
    q_f = rng.uniform(1.0, 50.0, 30)
    common_idx = np.array([[2, 11], [5, 17]], dtype=np.int64)
    Qd = np.zeros((2, 2, 2))
    assert K.common_step_noise(x_f, q_f, common_idx, np.array([0.7, 1e3]), Qd)
    for g in range(2):
        assert np.array_equal(Qd[g], Qd[g].T)
    # with diag(q_f) added back the block is positive semidefinite (|u| < 1)
    blk = Qd[1] + np.diag(q_f[common_idx[1]])
    assert np.linalg.eigvalsh(blk).min() > -1e-9 * q_f.max()


@pytest.mark.parametrize("design", sorted(DESIGNS))
def test_add_by_force_sums_each_force_in_state_order(design: str) -> None:
    # bit for bit the scatter-add it replaces: y[force_of[s]] += h[s] x[s], s ascending
    force_of = DESIGNS[design].layout()[0].astype(np.int64)
    rng = np.random.default_rng(11)
    h, x = rng.standard_normal(force_of.size), 1e4 * rng.standard_normal(force_of.size)
    expected = np.zeros(8)
    for s in range(force_of.size):
        expected[force_of[s]] += h[s] * x[s]
    y = np.zeros(8)
    K.add_by_force(h, x, force_of, y)
    assert np.array_equal(y, expected)
