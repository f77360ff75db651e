r"""The two gain fits of the calibration: robust least squares with honest uncertainty.

Both fits follow the same three steps:

1. ordinary least squares for a start;
2. a Huber fit (:func:`scipy.optimize.least_squares`, ``loss="huber"``) on residuals
   normalised by their expected noise, with ``f_scale`` 1.345 times the robust (MAD)
   scale of the start residuals: a few bad samples cannot pull it;
3. points more than :data:`REJECT_SIGMA` robust scales off the Huber fit are rejected
   (and counted); the gain is refitted by weighted least squares on the rest, and its
   standard deviation is the larger of the one the residuals imply and the one the
   sensor noise alone implies.

Chassis gain (Eq. 24, row 1, drums off, so ``F_x = 0``):

.. math::
    K_{\varepsilon c}\,\varepsilon_c = F_{fl} - F_{fr} - F_{hl} + F_{hr}
    \quad\Rightarrow\quad
    D_w = K_{\varepsilon c}\,\bar\varepsilon_{c,w} + b_{dir(w)} + c\,(t_w - \bar t)

fitted over window means ``w`` of the held load-share levels, ``D = F_hr - F_hl``.
The offset ``b`` per travel direction absorbs the skid friction difference
``F_fl - F_fr`` (its sign follows the travel) and the gauge zero; the drift ``c``
absorbs a slow change of either (gauge temperature, the arms settling). The force, the
noisier of the two, is the dependent variable, so the regressor's noise biases ``K`` by
only ``var(noise of eps) / var(eps)``, about 1e-6 here.

Arm gains (Eq. 24, rows 2-3):

.. math::
    \varepsilon_l - z_l = \frac{F_{xl}\cos\beta_l + F_{yl}\sin\beta_l}{K_{\varepsilon l}},
    \qquad
    \varepsilon_r - z_r = \frac{-F_{xr}\cos\beta_r + F_{yr}\sin\beta_r}{K_{\varepsilon r}}

with the gauge zeros ``z`` from the drums-off stretches and the axial forces from the
smoothed estimates of a run that leaves the arm strains out. The strain is the
dependent variable: the smoothed estimate is (near enough) the conditional mean of the
force given the other sensors, so its error is uncorrelated with it and the slope is
unbiased (regression calibration), whereas regressing the force on the strain would
attenuate it. The estimation error is correlated in time, so the standard deviation is
the sandwich estimate over blocks of :data:`BLOCK_S` (neighbouring blocks' covariance
included), never smaller than the white strain noise alone implies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from .errors import CalibrationError

__all__ = ["AVERAGE_S", "BLOCK_S", "REJECT_SIGMA", "GainFit", "fit_arm_gain", "fit_chassis_gain",
           "robust_scale"]

FloatArray = NDArray[np.float64]

#: Points further than this many robust scales from the Huber fit are rejected.
REJECT_SIGMA = 5.0
#: Huber tuning constant (95 % efficiency on Gaussian noise).
HUBER_K = 1.345
#: Cluster length for the arm-gain uncertainty [s]: several correlation times of the
#: estimation error (its block means are about independent from 5 s on).
BLOCK_S = 10.0
#: The estimated arm forces are averaged over this long before the arm-gain fit [s].
AVERAGE_S = 1.0


@dataclass(frozen=True, slots=True)
class GainFit:
    """One fitted gain [N per unit strain] with its uncertainty and what it rests on."""

    gain: float
    sigma: float
    sigma_residual: float
    sigma_noise: float
    residual_rms_n: float
    n_used: int
    n_rejected: int
    extra: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"gain": self.gain, "sigma": self.sigma, "sigma_residual": self.sigma_residual,
                "sigma_noise": self.sigma_noise, "residual_rms_n": self.residual_rms_n,
                "n_used": self.n_used, "n_rejected": self.n_rejected, **self.extra}


def robust_scale(r: FloatArray) -> float:
    """1.4826 times the median absolute deviation (the sd for Gaussian data)."""
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _robust_linear(A: FloatArray, y: FloatArray, sd: FloatArray) -> tuple[FloatArray,
                                                                          NDArray[np.bool_]]:
    """Huber fit of ``y ~ A x`` with residuals over ``sd``; returns x and the inliers."""
    Aw, yw = A / sd[:, None], y / sd
    x0, *_ = np.linalg.lstsq(Aw, yw, rcond=None)
    s0 = robust_scale(yw - Aw @ x0)
    if not s0 > 0:
        s0 = 1.0
    fit = least_squares(lambda x: Aw @ x - yw, x0, jac=lambda _x: Aw, loss="huber",
                        f_scale=HUBER_K * s0, method="trf", x_scale="jac")
    r = yw - Aw @ fit.x
    s = robust_scale(r)
    if not s > 0:
        s = s0
    return np.asarray(fit.x, dtype=np.float64), np.abs(r) <= REJECT_SIGMA * s


def fit_chassis_gain(D: FloatArray, eps: FloatArray, t_s: FloatArray,
                     direction: NDArray[np.int64], sd_D: FloatArray, sd_eps: FloatArray,
                     *, gain_guess: float, drift: bool = True) -> GainFit:
    r"""Fit ``K_eps_c`` from window means of the held load-share levels.

    Parameters
    ----------
    D : ndarray, shape (n,)
        Window means of ``F_hr - F_hl`` [N].
    eps : ndarray, shape (n,)
        Window means of the raw chassis strain [unit strain].
    t_s : ndarray, shape (n,)
        Window mid times [s].
    direction : ndarray, shape (n,)
        Travel direction of each window (+1 or -1): one offset each.
    sd_D, sd_eps : ndarray, shape (n,)
        Standard deviations of the window means from the sensor noise [N], [-].
    gain_guess : float
        A rough gain (the nominal one) to weigh the strain noise in force units.
    drift : bool
        Fit a linear drift of the offset in time.
    """
    dirs = sorted(set(direction.tolist()))
    cols = [eps] + [(direction == d).astype(np.float64) for d in dirs]
    if drift:
        cols.append(t_s - t_s.mean())
    A = np.column_stack(cols)
    sd = np.sqrt(sd_D**2 + (gain_guess * sd_eps) ** 2)
    if len(D) <= A.shape[1] + 1:
        raise CalibrationError(f"too few held load-share windows ({len(D)}) to fit K_eps_c")
    _x, inl = _robust_linear(A, D, sd)
    Aw, yw = A[inl] / sd[inl, None], D[inl] / sd[inl]
    x, *_ = np.linalg.lstsq(Aw, yw, rcond=None)
    r = yw - Aw @ x
    dof = max(int(inl.sum()) - A.shape[1], 1)
    cov_noise = np.linalg.inv(Aw.T @ Aw)
    chi2 = float(r @ r) / dof
    sig_noise = float(np.sqrt(cov_noise[0, 0]))
    sig_res = float(np.sqrt(chi2 * cov_noise[0, 0]))
    extra = {f"offset_dir{d:+d}_n": float(x[1 + i]) for i, d in enumerate(dirs)}
    if drift:
        extra["drift_n_per_s"] = float(x[-1])
    extra["chi2_per_dof"] = chi2
    resid_n = (D - A @ x)[inl]
    return GainFit(float(x[0]), max(sig_noise, sig_res), sig_res, sig_noise,
                   float(np.sqrt(np.mean(resid_n**2))), int(inl.sum()), int((~inl).sum()),
                   extra)


def fit_arm_gain(strain: FloatArray, axial_n: FloatArray, t_s: FloatArray, *,
                 zero: float, zero_sd: float, strain_sd: float,
                 average_s: float | None = None) -> GainFit:
    r"""Fit an arm gain from raw strain samples and the estimated axial arm force.

    The samples are screened one by one (Huber fit, :data:`REJECT_SIGMA`), then the
    estimated force is averaged over blocks of ``average_s`` (:data:`AVERAGE_S`) and the
    strain regressed on those block means through the origin. Why average: the
    estimation error is mostly at the drum harmonics and largely independent of the
    true force, so at the full rate it acts like noise in the regressor and attenuates
    the slope by ``var(error) / mean(force^2)`` (about 0.04 % here); the block means
    keep the force level, which carries the gain, and drop most of that error.

    Parameters
    ----------
    strain : ndarray, shape (n,)
        Raw arm strain samples [unit strain].
    axial_n : ndarray, shape (n,)
        Estimated axial arm force at the same times [N] (Eq. 24, row 2 or 3).
    t_s : ndarray, shape (n,)
        Sample times [s] (for the averaging and the blocks of the uncertainty).
    zero, zero_sd : float
        Gauge zero [unit strain] (drums off) and its standard deviation.
    strain_sd : float
        Sensor noise of one strain sample [unit strain].
    average_s : float, optional
        Averaging length [s] (:data:`AVERAGE_S`); 0 fits the samples themselves.
    """
    average = AVERAGE_S if average_s is None else average_s
    y = strain - zero
    x = axial_n
    sd = np.full_like(y, strain_sd)
    if len(y) < 100 or not np.any(np.abs(x) > 0):
        raise CalibrationError("too few cutting samples to fit an arm gain")
    _g, inl = _robust_linear(x[:, None], y, sd)
    x, y, t = x[inl], y[inl], t_s[inl]
    if average > 0:
        _, avg = np.unique(np.floor(t / average).astype(np.int64), return_inverse=True)
        n_a = np.bincount(avg).astype(np.float64)
        x_a = np.bincount(avg, weights=x) / n_a
        y_a = np.bincount(avg, weights=y) / n_a
        t_a = np.bincount(avg, weights=t) / n_a
    else:
        n_a, x_a, y_a, t_a = np.ones_like(x), x, y, t
    sxx = float(n_a @ x_a**2)
    g = float(n_a @ (x_a * y_a)) / sxx
    e = y_a - g * x_a
    # Sandwich variance of g from the scores of blocks of BLOCK_S, with the covariance
    # of neighbouring blocks (Newey-West, Bartlett weight 1/2) for the error correlated
    # across a block border, and the small-sample factor n_b / (n_b - 1).
    block = np.floor((t_a - t_a[0]) / BLOCK_S).astype(np.int64)
    score = np.bincount(block, weights=n_a * x_a * e)
    n_b = int(np.count_nonzero(np.bincount(block)))
    meat = float(score @ score) + float(score[1:] @ score[:-1])
    var_cluster = max(meat, 0.0) / sxx**2 * n_b / max(n_b - 1, 1)
    var_noise = strain_sd**2 / sxx
    var_zero = (float(n_a @ x_a) / sxx * zero_sd) ** 2
    var_g = max(var_cluster, var_noise) + var_zero
    K = 1.0 / g
    # sigma_K = sigma_g / g^2 (first order: K = 1 / g).
    to_K = K * K
    rms = float(np.sqrt(np.mean((y - g * x) ** 2))) * K
    return GainFit(K, float(np.sqrt(var_g)) * to_K, float(np.sqrt(var_cluster)) * to_K,
                   float(np.sqrt(var_noise)) * to_K, rms, int(inl.sum()), int((~inl).sum()),
                   {"zero_microstrain": zero * 1e6, "blocks": float(n_b),
                    "sigma_zero": float(np.sqrt(var_zero)) * to_K})
