"""Properties of the compiled kernels that their speed relies on."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from estimator import _kernels as K
from model.shaping import DESIGNS


@njit(cache=True)
def _products(WT: np.ndarray, A: np.ndarray, B: np.ndarray, G: np.ndarray, X: np.ndarray,
              XT: np.ndarray) -> None:
    # the BLAS the kernels call (numba's np.dot), in the kernels' argument layouts
    np.dot(WT.T, WT, G)
    np.dot(A.T, B, X)
    np.dot(B.T, A, XT)


@pytest.mark.parametrize("n", [20, 57, 99, 100, 127, 141])
def test_blas_gram_products_are_exactly_symmetric(n: int) -> None:
    # downdate() subtracts W W^T whole and relies on it being exactly symmetric (so P
    # stays so); run_backward() relies on A^T B being exactly (B^T A)^T. Both hold when
    # the BLAS sums each entry over the rows in one order, whatever the entry.
    rng = np.random.default_rng(n)
    for m in range(1, K.MAX_ROWS + 1):
        WT, A, B = (rng.standard_normal((m, n)) for _ in range(3))
        G, X, XT = (np.empty((n, n)) for _ in range(3))
        _products(WT, A, B, G, X, XT)
        assert np.array_equal(G, G.T), (n, m)
        assert np.array_equal(X, XT.T), (n, m)


def test_downdate_keeps_the_covariance_exactly_symmetric() -> None:
    rng = np.random.default_rng(3)
    n, m = 99, 19
    R = rng.standard_normal((n, n))
    P = R @ R.T
    P = 0.5 * (P + P.T)
    WT = 0.1 * rng.standard_normal((K.MAX_ROWS, n))
    expected = P - WT[:m].T @ WT[:m]
    K.downdate(P, WT, m, np.empty((n, n)))
    assert np.array_equal(P, P.T)
    np.testing.assert_allclose(P, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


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
