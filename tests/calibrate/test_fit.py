"""The two gain fits on synthetic data with known answers: recovery, robustness to bad
samples, and honest standard deviations (their z-scores over many replicates)."""

from __future__ import annotations

import numpy as np
import pytest

from calibrate.errors import CalibrationError
from calibrate.fit import fit_arm_gain, fit_chassis_gain, robust_scale

K_C = 1.07e9          # N per unit strain
K_ARM = 0.74e9


def _levels(rng: np.random.Generator, *, drift: float = 0.0, n_per: int = 20,
            outliers: int = 0) -> dict[str, np.ndarray]:
    """Window means of held load-share levels, as the procedure builds them."""
    levels = np.repeat([0.0, 80e3, 0.0, -80e3, 160e3, -160e3, 0.0], n_per)
    t = np.arange(levels.size) * 0.5
    sd_D = np.full(levels.size, 2.0e3 * np.sqrt(2) / np.sqrt(50))
    sd_eps = np.full(levels.size, 1e-6 / np.sqrt(100))
    offset = 3.0e3 + drift * (t - t.mean())        # friction difference and gauge zero
    eps_true = (levels - offset) / K_C
    D = levels + rng.normal(0.0, sd_D)
    eps = eps_true + rng.normal(0.0, sd_eps)
    if outliers:
        bad = rng.choice(levels.size, outliers, replace=False)
        eps[bad] += 200e-6
    return {"D": D, "eps": eps, "t_s": t, "direction": np.ones(levels.size, dtype=np.int64),
            "sd_D": sd_D, "sd_eps": sd_eps}


def test_chassis_gain_recovered_with_offset_and_drift() -> None:
    w = _levels(np.random.default_rng(1), drift=20.0)
    fit = fit_chassis_gain(**w, gain_guess=1e9)
    assert fit.gain == pytest.approx(K_C, rel=5 * fit.sigma / K_C)
    assert fit.extra["drift_n_per_s"] == pytest.approx(20.0, abs=5.0)
    assert fit.n_rejected == 0 and fit.n_used == w["D"].size


def test_chassis_fit_rejects_bad_windows() -> None:
    w = _levels(np.random.default_rng(2), outliers=4)
    fit = fit_chassis_gain(**w, gain_guess=1e9)
    assert fit.n_rejected == 4
    assert abs(fit.gain - K_C) < 3 * fit.sigma
    plain = np.polyfit(w["eps"], w["D"], 1)[0]     # ordinary least squares is pulled
    assert abs(plain - K_C) > 10 * fit.sigma


def test_chassis_sigma_is_honest() -> None:
    """Over 200 replicates the z-scores have unit spread (within sampling error)."""
    rng = np.random.default_rng(3)
    z = []
    for _ in range(200):
        fit = fit_chassis_gain(**_levels(rng), gain_guess=1e9)
        z.append((fit.gain - K_C) / fit.sigma)
    assert abs(np.mean(z)) < 0.25
    assert 0.8 < np.std(z) < 1.15


def _cut(rng: np.random.Generator, *, n: int = 20000, rate: float = 200.0,
         est_sd: float = 700.0, corr_s: float = 0.0, spikes: int = 0
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Strain samples and an estimated axial force with (optionally correlated) error."""
    t = np.arange(n) / rate
    axial = 35e3 + 6e3 * np.sin(2 * 9.3 * t) + 3e3 * np.sin(0.05 * t)
    e = rng.normal(0.0, est_sd, n)
    if corr_s > 0:                     # AR(1) error with correlation time corr_s
        from scipy.signal import lfilter

        a = np.exp(-1.0 / (rate * corr_s))
        e = lfilter([np.sqrt(1 - a * a)], [1.0, -a], e)
    strain = axial / K_ARM + rng.normal(0.0, 1e-6, n)
    if spikes:
        strain[rng.choice(n, spikes, replace=False)] += 300e-6
    return strain, axial + e, t


def test_arm_gain_recovered_and_spikes_rejected() -> None:
    strain, est, t = _cut(np.random.default_rng(4), spikes=10)
    fit = fit_arm_gain(strain, est, t, zero=0.0, zero_sd=0.0, strain_sd=1e-6)
    assert fit.n_rejected >= 10
    assert fit.gain == pytest.approx(K_ARM, rel=1e-3)


def test_arm_gain_averaging_removes_the_attenuation() -> None:
    """An estimation error independent of the force attenuates a sample-rate fit by
    var(e)/mean(x^2); the 1-s averages do not."""
    strain, est, t = _cut(np.random.default_rng(5), n=60000, est_sd=3000.0)
    raw = fit_arm_gain(strain, est, t, zero=0.0, zero_sd=0.0, strain_sd=1e-6, average_s=0)
    avg = fit_arm_gain(strain, est, t, zero=0.0, zero_sd=0.0, strain_sd=1e-6)
    attenuation = 3000.0**2 / np.mean((est - 0) ** 2)
    assert raw.gain / K_ARM - 1 == pytest.approx(attenuation, rel=0.3)
    assert abs(avg.gain / K_ARM - 1) < 0.2 * attenuation


def test_arm_sigma_covers_correlated_error() -> None:
    """With an estimation error correlated over 1 s (as the estimator's is; the
    10-s blocks hold it), the cluster-robust sigma grows well beyond the white strain
    noise's and the z-scores over replicates have about unit spread."""
    rng = np.random.default_rng(6)
    z, ratio = [], []
    for _ in range(40):
        strain, est, t = _cut(rng, n=24000, rate=100.0, est_sd=400.0, corr_s=1.0)
        fit = fit_arm_gain(strain, est, t, zero=0.0, zero_sd=0.0, strain_sd=1e-6)
        z.append((fit.gain - K_ARM) / fit.sigma)
        ratio.append(fit.sigma_residual / fit.sigma_noise)
    assert np.median(ratio) > 2.0          # white strain noise alone would understate it
    # 40 replicates: the spread of z is itself uncertain by about 12 %
    assert 0.7 < np.std(z) < 1.4 and abs(np.mean(z)) < 0.5


def test_arm_zero_uncertainty_enters_sigma() -> None:
    strain, est, t = _cut(np.random.default_rng(7))
    a = fit_arm_gain(strain, est, t, zero=0.0, zero_sd=0.0, strain_sd=1e-6)
    b = fit_arm_gain(strain, est, t, zero=0.0, zero_sd=0.2e-6, strain_sd=1e-6)
    assert b.sigma > a.sigma and b.extra["sigma_zero"] > 0


def test_too_little_data_is_an_error() -> None:
    w = _levels(np.random.default_rng(8), n_per=1)
    with pytest.raises(CalibrationError, match="too few held load-share windows"):
        fit_chassis_gain(**{k: v[:3] for k, v in w.items()}, gain_guess=1e9)
    with pytest.raises(CalibrationError, match="too few cutting samples"):
        fit_arm_gain(np.zeros(10), np.ones(10), np.arange(10.0), zero=0.0, zero_sd=0.0,
                     strain_sd=1e-6)


def test_robust_scale_is_the_sd_for_gaussian_data() -> None:
    x = np.random.default_rng(9).normal(0.0, 2.5, 100000)
    assert robust_scale(x) == pytest.approx(2.5, rel=0.02)
