"""`shearer evaluate`'s statistics: the mean error's sampling sd, and the command's output."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter
from typer.testing import CliRunner

from estimator.evaluate import batch_mean_sd
from model.params import ShearerParams
from model.plant import FORCE_NAMES
from shearer_cli.main import app
from sim import simulate


def test_batch_means_give_the_sd_of_a_white_mean() -> None:
    rng = np.random.default_rng(4)
    n, sigma = 200_000, 3.0
    err = sigma * rng.standard_normal((n, 2))
    sd = batch_mean_sd(err, 500)
    # 400 batches: the sd estimate itself scatters by 1/sqrt(2*399) = 3.5 %; 10 % is ~3 sd
    np.testing.assert_allclose(sd, sigma / np.sqrt(n), rtol=0.10)


def test_batch_means_see_the_correlation_a_naive_sd_misses() -> None:
    # AR(1), phi = 0.95 (correlation time 20 steps): the mean's sd is
    # sigma_x / sqrt(n) * sqrt((1 + phi) / (1 - phi)) = 6.2 times the white value.
    rng = np.random.default_rng(5)
    n, phi = 400_000, 0.95
    sigma_x = 1 / np.sqrt(1 - phi ** 2)
    e = rng.standard_normal(n)
    x = lfilter([1.0], [1.0, -phi], e, zi=[phi * sigma_x * rng.standard_normal()])[0]
    expected = sigma_x / np.sqrt(n) * np.sqrt((1 + phi) / (1 - phi))
    sd = batch_mean_sd(x[:, None], 2_000)[0]
    # 200 batches of 100 correlation times: 5 % scatter, 4 % low from the batch length
    assert sd == pytest.approx(expected, rel=0.15)
    assert sd > 4 * x.std() / np.sqrt(n)


def test_too_few_batches_is_an_error() -> None:
    with pytest.raises(ValueError, match="fewer than two batches"):
        batch_mean_sd(np.zeros((999, 8)), 500)


def test_cli_prints_table_with_the_mean_errors_sd(tmp_path: Path, params: ShearerParams) -> None:
    log = simulate("plain-coal", 60.0, 5, params, tmp_path / "pc.mcap").path
    runner = CliRunner()
    text = runner.invoke(app, ["evaluate", str(log), "--designs", "step", "--true-gains",
                               "--quiet"])
    assert text.exit_code == 0, text.output
    rows = [line.split() for line in text.output.splitlines()]
    labels = [r[:3] for r in rows if r[:1] == ["step"]]
    assert labels == [["step", "filter", "mean"], ["step", "smoother", "mean"]]
    assert sum(r[:2] == ["+-", "sd"] for r in rows) == 2

    doc = runner.invoke(app, ["evaluate", str(log), "--designs", "step", "--true-gains",
                              "--json"])
    assert doc.exit_code == 0, doc.output
    scores = json.loads(doc.output)["scores"]
    assert [s["variant"] for s in scores] == ["filter", "smoother"]
    for s in scores:
        sd = np.array([s["mean_error_sd_pct"][f] for f in FORCE_NAMES])
        # the 30 s span's noise moves every mean error by something, never by its RMSE
        rmse = np.array([s["rmse_pct"][f] for f in FORCE_NAMES])
        assert np.all(sd > 0) and np.all(sd < rmse), (sd, rmse)


def test_a_span_too_short_for_two_batches_has_no_sd(tmp_path: Path,
                                                    params: ShearerParams) -> None:
    # drums engaged at about 7 s: the span runs from about 27 s to 38 s, one 10 s batch
    log = simulate("plain-coal", 40.0, 5, params, tmp_path / "pc.mcap").path
    runner = CliRunner()
    doc = runner.invoke(app, ["evaluate", str(log), "--designs", "step", "--json"])
    assert doc.exit_code == 0, doc.output
    for s in json.loads(doc.output)["scores"]:
        assert set(s["mean_error_sd_pct"].values()) == {None}
        assert all(np.isfinite(v) for v in s["mean_error_pct"].values())
    text = runner.invoke(app, ["evaluate", str(log), "--designs", "step", "--quiet"])
    (sd_row, _) = [line.split() for line in text.output.splitlines() if "+-" in line]
    assert sd_row == ["+-", "sd", "%"] + ["-"] * len(FORCE_NAMES)
