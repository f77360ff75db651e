"""Shared test helpers: tolerances are explicit at every call."""

from __future__ import annotations

import numpy as np
import pytest

from model.params import ShearerParams, load_params


@pytest.fixture(scope="session")
def params() -> ShearerParams:
    return load_params()


@pytest.fixture(scope="session")
def pv(params: ShearerParams) -> np.ndarray:
    return params.plant_vector()


def assert_close(actual: object, desired: object, *, rtol: float, atol: float = 0.0,
                 err_msg: str = "") -> None:
    """``assert_allclose`` with the tolerances spelled out at every call site."""
    np.testing.assert_allclose(np.asarray(actual), np.asarray(desired), rtol=rtol, atol=atol,
                               err_msg=err_msg)
