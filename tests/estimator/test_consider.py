"""The consider covariance: sigmas that hold the parameter file's tolerances."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimator.consider import TRANSDUCER_FIELDS, consider_items
from estimator.pipeline import EstimateOptions, run_engine
from formats import LogReader
from model.params import ShearerParams
from tests.estimator.logs import write_log
from tests.estimator.synthetic import generate

#: Steps of the start-up left out of the comparisons (the first 4 s at 0.02 s).
SETTLE = 200


def test_every_tolerance_is_considered(params: ShearerParams) -> None:
    items = consider_items(params)
    names = {i.name for i in items}
    assert set(params.parameter_tolerances()) <= names
    for kind, tr in params.transducer_tolerances().items():
        for topic, fld in TRANSDUCER_FIELDS[kind]:
            assert (f"{topic}.{fld} zero" in names) == (tr.zero_sd > 0 or tr.drift_sd > 0)
            assert (f"{topic}.{fld} gain" in names) == (tr.gain_sd > 0)
    assert all(i.sd > 0 for i in items)
    # calibrated strain gains: only what the calibration leaves unknown
    cal = {i.name for i in consider_items(params, strain_gains_known=True)}
    assert not any(n.startswith("/strain") and n.endswith("gain") for n in cal)
    cal = consider_items(params, strain_gains_known=True, strain_gain_sd=(1e-3,) * 3)
    assert [i.sd for i in cal if i.name.endswith("microstrain gain")] == [1e-3] * 3


@pytest.fixture(scope="module")
def synthetic_log(tmp_path_factory: pytest.TempPathFactory,
                  params: ShearerParams) -> tuple[Path, dict]:  # type: ignore[type-arg]
    span, truth = generate(params, 12.0, 21)
    return write_log(tmp_path_factory.mktemp("consider") / "log.mcap", span,
                     truth=truth), truth


def _errors(run, truth: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def, type-arg]
    t = run.grid.time_ns(np.arange(run.grid.n_steps))
    idx = np.searchsorted(truth["t_ns"], t)
    est = np.concatenate([o.forces for o in run.smoothed])
    sig = np.concatenate([o.sigma for o in run.smoothed])
    return (est - truth["y_f"][idx])[SETTLE:], sig[SETTLE:], t


def test_a_mass_off_by_two_sigma_is_covered(params: ShearerParams, synthetic_log) -> None:  # type: ignore[no-untyped-def]
    # The machine is the file's; the estimator believes a chassis 2 sd heavier. Its
    # forces are biased, far beyond its own sigma, and the consider sd says how far.
    log, truth = synthetic_log
    sd = params.parameter_tolerances()["M_c"].sd
    wrong = params.replace("chassis", M_c=params.chassis.M_c + 2 * sd)
    with LogReader(log) as r:
        plain = run_engine(r, wrong, EstimateOptions(design="harmonic7"))
        honest = run_engine(r, wrong, EstimateOptions(design="harmonic7", consider=True))
    err, sig_own, _ = _errors(plain, truth)
    err_c, sig, _ = _errors(honest, truth)
    assert np.array_equal(err, err_c)              # consider changes sigmas, not forces
    assert honest.consider is not None
    assert_bias = np.abs(err.mean(axis=0))
    # without the tolerances the bias of the skid normal forces is many sigmas
    assert (assert_bias[:2] > 5 * sig_own[:, :2].mean(axis=0)).all()
    # with them every force's error is inside 2 sigma on at least 95 % of the steps
    inside = (np.abs(err) <= 2 * sig).mean(axis=0)
    assert (inside >= 0.95).all(), inside
    # and the tolerances' share is what separates the two
    assert (honest.consider[SETTLE:].mean(axis=0) > sig_own.mean(axis=0)).any()


def test_consider_sd_is_the_first_order_effect(params: ShearerParams, synthetic_log) -> None:  # type: ignore[no-untyped-def]
    # The consider sd is a 1-sigma finite difference; the estimate of a machine whose
    # mass is 2 sd away moves by twice the M_c item's share, to 15 % (the balances are
    # linear in the masses; the filter's weights barely move with them).
    log, _ = synthetic_log
    sd = params.parameter_tolerances()["M_c"].sd
    with LogReader(log) as r:
        opts = EstimateOptions(design="harmonic7", smoother=False)
        base = np.concatenate([o.forces for o in run_engine(r, params, opts).filtered])
        up = params.replace("chassis", M_c=params.chassis.M_c + sd)
        down = params.replace("chassis", M_c=params.chassis.M_c - 2 * sd)
        d1 = np.concatenate([o.forces for o in run_engine(r, up, opts).filtered]) - base
        d2 = np.concatenate([o.forces for o in run_engine(r, down, opts).filtered]) - base
    m1, m2 = d1[SETTLE:].mean(axis=0), d2[SETTLE:].mean(axis=0)
    big = np.abs(m1) > 1e-3 * np.abs(base[SETTLE:]).mean(axis=0)   # forces M_c moves
    assert big[:2].all()
    np.testing.assert_allclose(m2[big], -2 * m1[big], rtol=0.15)
