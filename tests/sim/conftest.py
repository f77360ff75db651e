"""Shared simulator runs (session-scoped: each scenario is integrated once per session)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from model.params import ShearerParams, load_params
from sim import Machine, Scenario, build_scenario, run

#: Seed of the realism runs.
SEED = 20260105


def record(scenario: Scenario, params: ShearerParams, columns: list[str] | None = None,
           kernel: Callable[..., None] | None = None,
           machine: Machine | None = None) -> np.ndarray:
    """Run a scenario and keep its whole 1 kHz record (or the named columns), on
    ``machine`` (default: the default machine drawn from ``params``)."""
    from tests.sim.analysis import COL

    idx = None if columns is None else [COL[c] for c in columns]
    rows: list[np.ndarray] = []
    run(scenario, params,
        lambda b: rows.append(b.rec.copy() if idx is None else b.rec[:, idx].copy()),
        kernel=kernel, machine=machine)
    return np.concatenate(rows)


@pytest.fixture(scope="session")
def sim_params() -> ShearerParams:
    return load_params()


@pytest.fixture(scope="session")
def plain_coal(sim_params: ShearerParams) -> np.ndarray:
    """The first 120 s of the plain-coal scenario (start-up and steady cutting), full record."""
    return record(build_scenario("plain-coal", sim_params, SEED, 120.0), sim_params)


def with_changes(scenario: Scenario, **changes: object) -> Scenario:
    return dataclasses.replace(scenario, **changes)  # type: ignore[arg-type]
