"""Logs the report tests share, simulated once per module or session (fixed seeds)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from model.params import ShearerParams
from report import ReportOptions, make_report
from sim import simulate
from tests.report.helpers import estimate_from_truth

#: Seeds of the fast tests (the detectors' thresholds were tuned on seeds 1-3).
DEMO_SEED = 7
PLAIN_SEED = 8


@pytest.fixture(scope="session")
def demo_log(tmp_path_factory: pytest.TempPathFactory, params: ShearerParams) -> Path:
    """The demo scenario (180 s): lost pick, roof contact, floor contact."""
    path = tmp_path_factory.mktemp("logs") / "demo.mcap"
    simulate("demo", None, DEMO_SEED, params, path)
    return path


@pytest.fixture(scope="session")
def demo_estimate(tmp_path_factory: pytest.TempPathFactory, demo_log: Path) -> Path:
    out = tmp_path_factory.mktemp("est") / "demo.estimate.parquet"
    return estimate_from_truth(demo_log, out, np.random.default_rng(DEMO_SEED))


@pytest.fixture(scope="session")
def plain_log(tmp_path_factory: pytest.TempPathFactory, params: ShearerParams) -> Path:
    """Healthy plain-coal cutting, the scenario's full 600 s."""
    path = tmp_path_factory.mktemp("logs") / "plain.mcap"
    simulate("plain-coal", None, PLAIN_SEED, params, path)
    return path


@pytest.fixture(scope="session")
def plain_estimate(tmp_path_factory: pytest.TempPathFactory, plain_log: Path) -> Path:
    out = tmp_path_factory.mktemp("est") / "plain.estimate.parquet"
    return estimate_from_truth(plain_log, out, np.random.default_rng(PLAIN_SEED))


@pytest.fixture(scope="session")
def demo_report(tmp_path_factory: pytest.TempPathFactory, demo_estimate: Path,
                demo_log: Path) -> tuple[Path, dict[str, Any]]:
    """The demo's report (UTC, origin from the log's position system if it has one)."""
    out = tmp_path_factory.mktemp("report")
    res = make_report(demo_estimate, ReportOptions(out_dir=out, log=demo_log, tz="UTC"))
    return out, res.document
