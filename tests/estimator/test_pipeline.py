"""`shearer estimate` end to end on synthetic MCAP logs: outputs, truth isolation, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from estimator.errors import MissingChannelError, NotAShearerLogError
from estimator.pipeline import EstimateOptions, estimate_log
from model.params import ShearerParams
from model.plant import FORCE_NAMES
from shearer_cli.main import app
from tests.estimator.logs import write_log
from tests.estimator.synthetic import generate


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory, params: ShearerParams):  # type: ignore[no-untyped-def]
    span, truth = generate(params, 8.0, 11)
    d = tmp_path_factory.mktemp("logs")
    with_truth = write_log(d / "with_truth.mcap", span, truth=truth)
    without = write_log(d / "without_truth.mcap", span)
    no_strain = write_log(d / "no_strain.mcap", span, skip=("/strain",))
    return with_truth, without, no_strain


def test_outputs_and_truth_never_read(tmp_path: Path, params: ShearerParams, logs) -> None:  # type: ignore[no-untyped-def]
    with_truth, without, _ = logs
    opts = EstimateOptions(design="harmonic7", chunk_s=3.0)
    a = estimate_log(with_truth, tmp_path / "a", params, opts)
    b = estimate_log(without, tmp_path / "b", params, opts)
    da, db = pd.read_parquet(a.parquet), pd.read_parquet(b.parquet)
    assert list(da.columns[:9]) == ["log_time_ns", *FORCE_NAMES]
    assert all(f"sigma_{f}" in da.columns for f in FORCE_NAMES)
    assert {"theta_dl", "theta_dr", "face_position_m", "gap", "nis"} <= set(da.columns)
    # identical estimates with the /truth channels removed (bit for bit)
    np.testing.assert_array_equal(da.to_numpy(), db.to_numpy())
    assert da["log_time_ns"].is_monotonic_increasing
    assert a.mcap.exists() and a.mcap.stat().st_size > 0


def test_missing_channel_is_named(tmp_path: Path, params: ShearerParams, logs) -> None:  # type: ignore[no-untyped-def]
    _, _, no_strain = logs
    with pytest.raises(MissingChannelError, match=r"no_strain\.mcap: missing channel /strain"):
        estimate_log(no_strain, tmp_path / "x", params, EstimateOptions())
    assert not list(tmp_path.iterdir())


def test_not_a_shearer_log(tmp_path: Path, params: ShearerParams) -> None:
    from formats import LogWriter

    path = tmp_path / "other.mcap"
    with LogWriter(path) as w:
        ch = w.add_channel("/chatter", "shearer_msgs/msg/Inclinometer")
        w.write_columns(ch, np.arange(10, dtype=np.int64), {"pitch_rad": np.zeros(10)})
    with pytest.raises(NotAShearerLogError, match="not a shearer log"):
        estimate_log(path, tmp_path / "x", params, EstimateOptions())


def test_cli_estimate_exit_codes(tmp_path: Path, logs) -> None:  # type: ignore[no-untyped-def]
    with_truth, _, no_strain = logs
    runner = CliRunner()
    out = tmp_path / "est"
    r = runner.invoke(app, ["estimate", str(with_truth), "-o", str(out), "--no-smoother", "-q"])
    assert r.exit_code == 0, r.output
    assert "nominal strain gains" in r.output
    r = runner.invoke(app, ["estimate", str(with_truth), "-o", str(out), "-q"])
    assert r.exit_code == 2 and "already exists" in r.output
    r = runner.invoke(app, ["estimate", str(no_strain), "-o", str(tmp_path / "y"), "-q"])
    assert r.exit_code == 3 and "missing channel /strain" in r.output
    assert "Traceback" not in r.output
    r = runner.invoke(app, ["estimate", str(tmp_path / "none.mcap"), "-q"])
    assert r.exit_code == 3 and "no such file" in r.output
    r = runner.invoke(app, ["estimate", str(with_truth), "--engine", "filterpy", "-q",
                            "-o", str(tmp_path / "z")])
    assert r.exit_code == 2 and "--no-smoother" in r.output
