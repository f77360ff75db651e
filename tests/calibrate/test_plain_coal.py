"""The calibration fixes the force estimates of a machine whose gains are off nominal.

Machine of seed 1000 (K_eps_c 9.4 % above nominal, K_eps_l 12.6 % below, K_eps_r 6.9 %
above): its plain-coal log estimated with the nominal gains shows the bias in the
strain-dependent forces (the drum forces F_x, F_y); with the gains fitted from its
calibration log every mean error of the paper's Table 2 is within 0.1 %. The estimator
runs as `shearer estimate` does (its default design, smoother).

On the other (slow) machines the bar is :data:`OTHER_LIMIT`: with physics.md's datasheet
noise on the haulage forces (0.75 % of full scale, three times the earlier figure) the
chassis gain fitted from the load-share steps is coarser, and machine 1002's F_xl kept
0.62 % (1004: 0.11 %; 1001, 1003, 1014 within 0.1 %). All in the matched world.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from estimator.evaluate import evaluate_log
from estimator.pipeline import EstimateOptions
from model.params import ShearerParams
from model.plant import FORCE_NAMES
from sim import simulate
from tests.calibrate.conftest import SLOW_SEEDS, Calibrated

Get = Callable[[int], Calibrated]
SEED = 1000
#: |mean error| bar after calibration on the slow machines [% of the fiducial mean]
OTHER_LIMIT = 0.75


def _mean_errors(log: Path, params: ShearerParams,
                 gains: tuple[float, float, float] | None) -> np.ndarray:
    design = EstimateOptions().design
    scores = evaluate_log(log, params, [design], strain_gains=gains)
    (smoother,) = [s for s in scores if s.variant == "smoother"]
    return np.array(smoother.mean_error_pct)


def test_plain_coal_bias_with_nominal_gains_gone_with_calibration(
        tmp_path: Path, calibrated: Get, cal_params: ShearerParams) -> None:
    log = simulate("plain-coal", None, SEED, cal_params, tmp_path / "pc.mcap", ideal=True).path
    nominal = _mean_errors(log, cal_params, None)
    fitted = _mean_errors(log, cal_params, calibrated(SEED).result.calibration.gains)
    report = {n: (round(a, 3), round(b, 3)) for n, a, b in
              zip(FORCE_NAMES, nominal, fitted, strict=True)}
    drum = [FORCE_NAMES.index(n) for n in ("F_xl", "F_xr", "F_yl", "F_yr")]
    # nominal gains: a visible bias in the strain-dependent forces (seed 1000: ~3 %)
    assert np.abs(nominal[drum]).max() > 1.0, report
    # fitted gains: every mean error back within 0.1 % [% of the fiducial mean]
    assert np.all(np.abs(fitted) < 0.1), report


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1014, *SLOW_SEEDS])
def test_plain_coal_other_machines(tmp_path: Path, calibrated: Get,
                                   cal_params: ShearerParams, seed: int) -> None:
    log = simulate("plain-coal", None, seed, cal_params, tmp_path / "pc.mcap", ideal=True).path
    fitted = _mean_errors(log, cal_params, calibrated(seed).result.calibration.gains)
    assert np.all(np.abs(fitted) < OTHER_LIMIT), dict(zip(FORCE_NAMES, fitted, strict=True))
