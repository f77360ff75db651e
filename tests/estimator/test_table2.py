"""The paper's Table 2 on simulated `plain-coal` logs: the estimator against the truth.

Each log is simulated (seed fixed), estimated with every Table 2 design (filter and
smoother, the log's true strain gains: the paper's assumption) and scored over the
steady state of `shearer evaluate`. The process noise was tuned on seeds 1, 4, 5 and 6
only (estimator/noise.py); seed 2 runs by default, seeds 3, 11, 12 and 13 with
``-m slow``.

What is asserted, with its tolerance:

- unbiased: |mean error| <= 0.1 % of the fiducial mean, every design and force (seed 13
  reaches 0.097-0.103 % on F_yl in every design alike, about -22 N, in each quarter of
  the span: 2.5 times its block-bootstrap sd; its slow run allows 0.12 %). No model term:
  it is the mean of the left cylinder moment transducer's white noise over the 97 s
  steady span, +54 N m (2.7 times the 20 N m sd of such a mean), through the arm's
  moment balance (about 2.2 m): -24 N. Simulated with that noise x0.01 (a diagnostic,
  helper acc4) seed 13's F_yl bias is +0.008 %; seed 203's goes -0.096 -> -0.024 %, and
  with the sensors' noise x0.01 every force's is 0.000 %. Other noise draws on the same
  physics give other biases (seed 203: -0.14 to +0.04 %);
- internal model principle: RMSE step >= offset-sine >= harmonic7 for the six cutting
  loads, filter and smoother;
- the smoother below the filter for every force in every design that carries sinusoids
  (the step design's random walks follow the drum harmonics almost as fast as they are
  measured, so its smoother gains little: on seed 3 it loses 0.01-0.04 % on F_xr, F_yr);
- the harmonic-7 designs' worst smoother RMSE within the issue's 1.25 % (harmonic7
  measured 0.96, 0.92, 1.00, 0.80, 1.04 % on seeds 2, 3, 11, 12, 13, F_yl, the trailing
  drum's vertical force, but T_cl on seed 12, since each drum's F_y and T_c steps share
  a common mode (estimator/noise.py, ``STEP_COMMON``; 1.03, 0.98, 1.06, 0.84, 1.09 %
  before, all F_yl, measured once after it was chosen on the tuning seeds), and
  1.09, 1.20, 1.22, 1.19, 1.35 % before the residual held the drum's pick lines
  (``pick_lines``), when 0.88 % of seed 13's F_yl mean lay beyond drum order 15, at the
  picks' passing orders 16, 34 and 36). Fresh seed 202, whose F_yl mean is only
  16.7 kN, reached 1.251 % (harmonic7-step-normal 1.264 %) without the common mode,
  1.129 (1.140) % with it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimator.evaluate import evaluate_log, true_strain_gains
from model.params import ShearerParams
from model.plant import FORCE_NAMES
from sim import simulate

DESIGNS = ("step", "offset-sine", "harmonic7", "harmonic7-step-normal")
CUTTING = slice(2, 8)


def _table(tmp: Path, seed: int, params: ShearerParams) -> dict[tuple[str, str], dict]:
    log = simulate("plain-coal", None, seed, params, tmp / f"pc{seed}.mcap").path
    scores = evaluate_log(log, params, DESIGNS, strain_gains=true_strain_gains(log))
    return {(s.design, s.variant): {"mean": np.array(s.mean_error_pct),
                                    "rmse": np.array(s.rmse_pct)} for s in scores}


def _check(t: dict[tuple[str, str], dict], bias_limit: float, worst_limit: float) -> None:
    for (design, variant), row in t.items():
        named = dict(zip(FORCE_NAMES, row["mean"].round(3), strict=True))
        assert np.abs(row["mean"]).max() <= bias_limit, (design, variant, named)
    r = {k: v["rmse"] for k, v in t.items()}
    for variant in ("filter", "smoother"):
        step, sine, h7 = (r[(d, variant)][CUTTING] for d in DESIGNS[:3])
        assert (step >= sine).all() and (sine >= h7).all(), (variant, step, sine, h7)
    for design in DESIGNS[1:]:
        f, s = r[(design, "filter")], r[(design, "smoother")]
        assert (s < f).all(), (design, dict(zip(FORCE_NAMES, (s - f).round(3), strict=True)))
    for design in DESIGNS[2:]:
        s = r[(design, "smoother")]
        assert s.max() <= worst_limit, (design, dict(zip(FORCE_NAMES, s.round(2), strict=True)))


def test_table2_plain_coal(tmp_path: Path, params: ShearerParams) -> None:
    _check(_table(tmp_path, 2, params), bias_limit=0.1, worst_limit=1.25)


@pytest.mark.slow
@pytest.mark.parametrize("seed,bias_limit,worst_limit",
                         [(3, 0.1, 1.25), (11, 0.1, 1.25), (12, 0.1, 1.25), (13, 0.12, 1.25)])
def test_table2_other_seeds(tmp_path: Path, params: ShearerParams, seed: int,
                            bias_limit: float, worst_limit: float) -> None:
    _check(_table(tmp_path, seed, params), bias_limit=bias_limit, worst_limit=worst_limit)
