"""Fixtures of the hardening tests: a synthetic span, its healthy log, a CLI runner."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from model.params import ShearerParams
from shearer_cli.main import app
from tests.estimator.synthetic import generate

from .logs import Span, write

#: Length of the synthetic logs [s] (the estimator runs at about 10x real time).
DURATION_S = 20.0
SEED = 20260107


@pytest.fixture(scope="session")
def span(params: ShearerParams) -> Span:
    """Sensor data of a healthy 20 s log (the estimator's own model, exact truth)."""
    data, _truth = generate(params, DURATION_S, SEED)
    return data


@pytest.fixture(scope="session")
def healthy_log(span: Span, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write(tmp_path_factory.mktemp("healthy") / "healthy.mcap", span)


Invoke = Callable[..., Result]


def invoke(*args: str | Path, code: int | None = None,
           env: dict[str, str] | None = None) -> Result:
    """Run ``shearer ARGS...`` in-process; fail on any exception but a normal exit,
    on a traceback in the output and, if given, on another exit code."""
    result = CliRunner().invoke(app, [str(a) for a in args], env=env)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise AssertionError(f"shearer {' '.join(map(str, args))} raised "
                             f"{result.exception!r}:\n{result.output}") from result.exception
    assert "Traceback" not in result.output
    if code is not None:
        assert result.exit_code == code, result.output
    return result


@pytest.fixture
def shearer() -> Invoke:
    return invoke


@pytest.fixture(scope="session")
def healthy_estimate(healthy_log: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``PREFIX`` of the causal estimate of the healthy log (PREFIX.parquet, .mcap)."""
    prefix = tmp_path_factory.mktemp("healthy_estimate") / "est"
    estimate(invoke, healthy_log, prefix)
    return prefix


def error_line(result: Result) -> str:
    """The one ``shearer: error:`` line of a failed command (asserting it is one)."""
    lines = [ln for ln in result.output.splitlines() if ln.startswith("shearer: error:")]
    assert len(lines) == 1, result.output
    return lines[0]


def warnings(result: Result) -> list[str]:
    return [ln for ln in result.output.splitlines() if ln.startswith("shearer: warning:")]


def estimate(shearer: Invoke, log: Path, out: Path, *extra: str, code: int = 0,
             args: Sequence[str] = ("--no-smoother",)) -> Result:
    """``shearer estimate LOG -o OUT -q`` (causal filter by default: half the time)."""
    return shearer("estimate", log, "-o", out, "-q", *args, *extra, code=code)


def same_estimates(a: Path, b: Path) -> None:
    """The Parquet outputs of prefixes ``a`` and ``b`` hold the same estimates, bit for bit."""
    import numpy as np
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(f"{a}.parquet"), pq.read_table(f"{b}.parquet")
    assert ta.column_names == tb.column_names
    for name in ta.column_names:
        np.testing.assert_array_equal(ta.column(name).to_numpy(), tb.column(name).to_numpy(),
                                      err_msg=name)
