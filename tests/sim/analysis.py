"""Signal analysis for the simulator's realism tests (plain NumPy, independent of sim)."""

from __future__ import annotations

import math

import numpy as np

from sim import _kernels as kern

COL = {name: i for i, name in enumerate(kern.REC_NAMES)}


def sync_average(x: np.ndarray, angle: np.ndarray, bins: int = 72) -> np.ndarray:
    """Revolution-synchronous average of ``x`` over the drum angle (``bins`` per rev)."""
    b = (np.mod(angle, 2.0 * math.pi) / (2.0 * math.pi) * bins).astype(int) % bins
    return np.bincount(b, x, bins) / np.bincount(b, None, bins)


def peak_deviation(x: np.ndarray, angle: np.ndarray) -> float:
    """Largest deviation of the synchronous average from the mean, over the mean."""
    avg = sync_average(x, angle)
    return float(np.abs(avg - x.mean()).max() / abs(x.mean()))


def smoothed_peak_deviation(x: np.ndarray, window: int) -> float:
    """Largest deviation of a moving average (``window`` samples) from the mean."""
    s = np.convolve(x, np.ones(window) / window, mode="valid")
    return float(np.abs(s - x.mean()).max() / abs(x.mean()))


def order_fit(x: np.ndarray, angle: np.ndarray, order: int) -> tuple[float, float, float]:
    """Least-squares ``x = a cos(k th) + b sin(k th) + c``; returns ``(a, b, c)``."""
    X = np.column_stack([np.cos(order * angle), np.sin(order * angle), np.ones_like(angle)])
    a, b, c = np.linalg.lstsq(X, x, rcond=None)[0]
    return float(a), float(b), float(c)


def harmonic_peaks(x: np.ndarray, dt: float, base_rad_s: float, n: int) -> np.ndarray:
    """Spectral peak near each multiple ``k * base`` (k = 1..n), over the largest."""
    y = (x - x.mean()) * np.hanning(x.size)
    w = 2.0 * math.pi * np.fft.rfftfreq(x.size, dt)
    spec = np.abs(np.fft.rfft(y))
    half = 0.25 * base_rad_s
    peaks = np.array([spec[(w > k * base_rad_s - half) & (w < k * base_rad_s + half)].max()
                      for k in range(1, n + 1)])
    return np.asarray(peaks / peaks.max())


def order_residual(x: np.ndarray, angle: np.ndarray, window: int,
                   orders: range = range(2, 15, 2)) -> float:
    """What is neither slow nor periodic in ``angle`` at ``orders``, over the mean.

    ``x`` is cut into consecutive windows of ``window`` samples; in each one a constant
    plus ``cos, sin(k angle)`` for every ``k`` in ``orders`` is fitted by least squares.
    Returns the standard deviation of all the windows' residuals over ``|mean(x)|``.
    """
    residuals = []
    for start in range(0, x.size - window + 1, window):
        xs, th = x[start:start + window], angle[start:start + window]
        basis = [np.ones(window)] + [f(k * th) for k in orders for f in (np.cos, np.sin)]
        X = np.column_stack(basis)
        coef = np.linalg.lstsq(X, xs, rcond=None)[0]
        residuals.append(xs - X @ coef)
    return float(np.concatenate(residuals).std() / abs(x.mean()))
