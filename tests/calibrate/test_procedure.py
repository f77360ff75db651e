"""The calibration procedure end to end on simulated machines with off-nominal gains.

Acceptance (issue 5): each recovered gain within 0.5 % of the machine's true gain and
within 3 of its own standard deviations, on machines the procedure was not tuned on
(tests/calibrate/conftest.py), with the /truth channels and truth metadata unreadable,
and with a few bad samples in one of the logs.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from calibrate.calibration_file import read_calibration
from calibrate.errors import ManoeuvreMissingError
from calibrate.procedure import calibrate_log, fit_log
from formats.errors import OutputExistsError
from model.params import ShearerParams
from shearer_cli.main import app
from tests.calibrate.conftest import (
    SEEDS,
    SLOW_SEEDS,
    SPIKED_SEED,
    Calibrated,
    strip_truth,
    truth_gains,
)

NAMES = ("K_eps_c", "K_eps_l", "K_eps_r")
Get = Callable[[int], Calibrated]


def _acceptance(c: Calibrated, params: ShearerParams, *, off_nominal: float) -> None:
    result = c.result
    true = truth_gains(c.path)
    nominal = params.strain.as_array()
    got = np.array(result.calibration.gains)
    sigma = np.array(result.calibration.sigma)
    assert np.abs(true / nominal - 1).max() > off_nominal   # the machine is off nominal
    rel = got / true - 1
    assert np.all(np.abs(rel) < 0.005), dict(zip(NAMES, rel, strict=True))
    z = (got - true) / sigma
    assert np.all(np.abs(z) < 3.0), dict(zip(NAMES, z, strict=True))
    # honest, not inflated: the uncertainty is below the 0.5 % the acceptance allows
    assert np.all(sigma / true < 0.0025)
    # it ran with every /truth read failing, and read the sensors
    assert not any(t.startswith("/truth") for t in c.topics)
    assert {"/strain", "/haulage", "/cutter", "/hydraulics"} <= set(c.topics)


@pytest.mark.parametrize("seed", SEEDS)
def test_gains_within_half_a_percent_and_three_sigma(seed: int, calibrated: Get,
                                                     cal_params: ShearerParams) -> None:
    _acceptance(calibrated(seed), cal_params, off_nominal=0.12)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SLOW_SEEDS)
def test_more_machines(seed: int, calibrated: Get, cal_params: ShearerParams) -> None:
    _acceptance(calibrated(seed), cal_params, off_nominal=0.01)


def test_segments_found_from_the_sensors(calibrated: Get) -> None:
    result = calibrated(SEEDS[0]).result
    levels = [s for s in result.segments if s.kind == "level" and s.used]
    # F_hr - F_hl = 2 x the bias steps 0, +40, 0, -40, +80, -80, 0, +160, -160, 0 kN
    np.testing.assert_allclose([s.level_n for s in levels],
                               [0.0, 80e3, 0.0, -80e3, 160e3, -160e3, 0.0, 320e3, -320e3, 0.0],
                               atol=1.5e3)
    assert all(s.duration_s >= 8.0 for s in levels)
    assert result.chassis.sigma / result.chassis.gain < 3e-4
    cuts = [s for s in result.segments if s.kind == "cutting" and s.used]
    assert [s.direction for s in cuts] == [-1, 1]        # one cut each way
    assert all(s.duration_s > 140.0 for s in cuts)
    flits = [s for s in result.segments if s.kind == "flitting" and s.used]
    assert len(flits) == 1 and flits[0].duration_s > 110.0
    doc = result.to_json()
    assert [d["kind"] for d in doc["segments"]].count("level") >= 10
    json.dumps(doc)


def test_bad_samples_are_rejected_and_reported(calibrated: Get) -> None:
    """The spiked log (conftest.make_spikes): the spikes are rejected and counted, and
    the gains still pass the acceptance test above."""
    result = calibrated(SPIKED_SEED).result
    assert result.chassis.n_rejected >= 1
    assert result.left.n_rejected >= 8 and result.right.n_rejected >= 8
    src = result.calibration.source
    assert src["rejected_samples_l"] == result.left.n_rejected
    # a clean log loses at most a handful of its ~60000 samples per arm (tails of the
    # estimation error), and no flitting window
    clean = calibrated(SEEDS[0]).result
    for fit in (clean.left, clean.right):
        assert fit.n_rejected < 1e-3 * fit.n_used
    assert clean.chassis.n_rejected == 0


def test_provenance(calibrated: Get, cal_params: ShearerParams) -> None:
    c = calibrated(SEEDS[0])
    src = c.result.calibration.source
    assert src["log"] == str(c.path)
    assert src["params_format_version"] == cal_params.format_version
    assert src["params_digest"] == cal_params.digest
    assert src["span_start"].startswith("2026-01-05T06:00:") and src["span_end"] > src[
        "span_start"]
    assert 15.0 < src["span_start_s"] < 25.0 and src["span_end_s"] > 565.0
    assert src["date"].endswith("Z")
    for k in ("residual_rms_c_n", "residual_rms_l_n", "residual_rms_r_n"):
        assert 0.0 < src[k] < 5e3          # [N]: noise and estimation error, not a bias


def test_identical_without_truth_channels_via_cli(tmp_path: Path, calibrated: Get) -> None:
    """`shearer calibrate` on the log rewritten without /truth gives the same numbers as
    the library on the original, bit for bit; the TOML reads back; --json parses."""
    c = calibrated(SEEDS[0])
    bare = strip_truth(c.path, tmp_path / "bare.mcap")
    out = tmp_path / "cal.toml"
    res = CliRunner().invoke(app, ["calibrate", str(bare), "-o", str(out), "--json", "-q"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    expected = c.result.calibration
    cal = read_calibration(out)
    assert cal.gains == expected.gains and cal.sigma == expected.sigma
    assert tuple(doc["gains"][n] for n in NAMES) == expected.gains
    assert doc["schema_version"] == 1 and doc["output"] == str(out)
    assert cal.source["log"] == str(bare)
    assert "[gains]" in out.read_text() and "[sigma]" in out.read_text()


@pytest.mark.parametrize(("log", "missing", "present"), [
    ("plain-coal", ["flitting with both drums stopped", "load-share steps",
                    "steady cutting towards -x as well", "right arm"], ["with both drums ("]),
    ("one-level", ["load-share steps", "steady cutting"], ["flitting with"]),
    ("flitting", ["steady cutting with both drums"], ["flitting with", "load-share"]),
])
def test_missing_manoeuvre_is_named(short_logs: dict[str, Path], cal_params: ShearerParams,
                                    log: str, missing: list[str], present: list[str]) -> None:
    with pytest.raises(ManoeuvreMissingError, match="missing manoeuvre") as err:
        fit_log(short_logs[log], cal_params)
    text = str(err.value)
    assert text.startswith(str(short_logs[log]))
    for m in missing:
        assert m in text
    for p in present:
        assert p not in text


def test_existing_output_refused_before_the_fit(tmp_path: Path, short_logs: dict[str, Path],
                                                cal_params: ShearerParams) -> None:
    out = tmp_path / "cal.toml"
    out.write_text("keep me")
    with pytest.raises(OutputExistsError, match="already exists"):
        calibrate_log(short_logs["flitting"], out, cal_params)
    assert out.read_text() == "keep me"
    # with overwrite the fit runs (and here fails on the missing cut, leaving the file)
    with pytest.raises(ManoeuvreMissingError):
        calibrate_log(short_logs["flitting"], out, cal_params, overwrite=True)
    assert out.read_text() == "keep me"
