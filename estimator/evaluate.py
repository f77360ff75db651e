r"""`shearer evaluate`: the paper's Table 2 for a log that carries ground truth.

For each design the engine runs once; the filter's and the smoother's estimates are
compared with ``/truth/forces`` (interpolated to the estimator's step times) over the
steady state.

Steady state is chosen from the *sensor* data, never from the truth: it starts 20 s
after the cutter drive torques of both drums first exceed half of their median over the
last half of the log (the drums are engaged and the start-up transient has passed) and
ends 2 s before the log ends (where the smoother has no future to look at), and only
steps where the haulage speed is within 20 % of its median over that span count.

Each mean error comes with its sampling sd: how far the mean of the error over this span
wanders from one noise draw to another (the sensors' white noise reaches the estimates
filtered, so the error is correlated over seconds). It is the batch-means estimate:
the steady steps in consecutive 10 s batches, the sd of the batch means over the root of
their number. A mean error several times its sd is a bias of the estimator; one within
two or three is the noise the span did not average out.

Each force also gets the coverage of its reported sigma: the share of steady steps whose
error is within two sigmas (95 % for a Gaussian error and an honest sigma; less where
the estimator does not know what it does not know, more where it is too cautious).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from formats import LogReader
from formats.errors import ChannelNotFoundError
from model.params import ShearerParams
from model.plant import FORCE_NAMES

from .errors import InputDataError
from .pipeline import EngineRun, EstimateOptions, run_engine

__all__ = ["DesignScore", "batch_mean_sd", "evaluate_log", "steady_mask", "true_strain_gains"]


#: Batch length of the mean error's sampling sd [s] (module docstring).
_BATCH_S = 10.0


def true_strain_gains(log: Path) -> tuple[float, float, float]:
    """The simulated machine's true gains, from the log's ``shearer.truth`` metadata."""
    import json

    with LogReader(log) as reader:
        meta = reader.metadata.get("shearer.truth", {})
    try:
        g = json.loads(meta["strain_gains"])
        return (float(g["K_eps_c"]), float(g["K_eps_l"]), float(g["K_eps_r"]))
    except (KeyError, ValueError, TypeError) as err:
        raise InputDataError(f"{log}: no true strain gains in the shearer.truth "
                             "metadata (not a simulated log?)") from err


@dataclass(frozen=True, slots=True)
class DesignScore:
    design: str
    variant: str                 # "filter" or "smoother"
    fiducial_mean: tuple[float, ...]
    mean_error_pct: tuple[float, ...]
    #: sampling sd of mean_error_pct (module docstring); NaN where the span holds fewer
    #: than two batches
    mean_error_sd_pct: tuple[float, ...]
    rmse_pct: tuple[float, ...]
    wall_s: float
    #: share of steady steps with |error| <= 2 sigma (the reported sigma) [-]
    coverage_2sigma: tuple[float, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {"design": self.design, "variant": self.variant,
                "fiducial_mean": dict(zip(FORCE_NAMES, self.fiducial_mean, strict=True)),
                "mean_error_pct": dict(zip(FORCE_NAMES, self.mean_error_pct, strict=True)),
                "mean_error_sd_pct": {f: (None if np.isnan(v) else v) for f, v in
                                      zip(FORCE_NAMES, self.mean_error_sd_pct, strict=True)},
                "rmse_pct": dict(zip(FORCE_NAMES, self.rmse_pct, strict=True)),
                "coverage_2sigma": dict(zip(FORCE_NAMES, self.coverage_2sigma, strict=True)),
                "wall_s": self.wall_s}


def steady_mask(reader: LogReader, t_ns: np.ndarray) -> np.ndarray:
    """Steady-state steps (see the module docstring), from the sensors only."""
    cut = reader.read_columns("/cutter", ["torque_left_nm", "torque_right_nm"])
    tc = np.asarray(cut.log_time_ns)
    torque = np.minimum(np.abs(cut["torque_left_nm"]), np.abs(cut["torque_right_nm"]))
    half = tc >= tc[0] + (tc[-1] - tc[0]) // 2
    engaged = np.nonzero(torque > 0.5 * np.median(torque[half]))[0]
    if engaged.size == 0:
        raise InputDataError(f"{reader.path}: the drums never cut: no steady state")
    t_start = tc[engaged[0]] + 20_000_000_000
    t_end = tc[-1] - 2_000_000_000
    hau = reader.read_columns("/haulage", ["speed_m_s"])
    th = np.asarray(hau.log_time_ns)
    v = np.interp(t_ns, th, np.asarray(hau["speed_m_s"]))
    inside = (t_ns >= t_start) & (t_ns <= t_end)
    if not inside.any():
        raise InputDataError(f"{reader.path}: too short: no steady state after start-up")
    v_med = np.median(v[inside])
    return inside & (np.abs(v - v_med) <= 0.2 * abs(v_med))


def batch_mean_sd(err: np.ndarray, batch: int) -> np.ndarray:
    """Sampling sd of the mean of ``err`` (steps x forces), by batch means.

    The series is cut into consecutive batches of ``batch`` steps (a last partial batch
    is dropped); with batches longer than the error's correlation time their means are
    nearly independent, and the sd of the overall mean is their sd over the root of their
    number. Needs at least two batches.
    """
    n = err.shape[0] // batch
    if n < 2:
        raise ValueError(f"{err.shape[0]} steps make fewer than two batches of {batch}")
    means = err[:n * batch].reshape(n, batch, *err.shape[1:]).mean(axis=1)
    return np.asarray(means.std(axis=0, ddof=1) / np.sqrt(n))


def _truth(reader: LogReader, t_ns: np.ndarray) -> np.ndarray:
    try:
        cols = reader.read_columns("/truth/forces", [f.lower() for f in FORCE_NAMES])
    except ChannelNotFoundError as err:
        raise InputDataError(f"{reader.path}: no /truth/forces: evaluation needs a "
                             "simulated log with ground truth") from err
    tt = np.asarray(cols.log_time_ns)
    return np.column_stack([np.interp(t_ns, tt, np.asarray(cols[f.lower()]))
                            for f in FORCE_NAMES])


def _score(run: EngineRun, variant: str, truth: np.ndarray, mask: np.ndarray, design: str,
           wall: float, dt: float) -> DesignScore:
    outs = run.smoothed if variant == "smoother" else run.filtered
    est = np.concatenate([o.forces for o in outs])
    sigma = np.concatenate([o.sigma for o in outs])[mask]
    err = est[mask] - truth[mask]
    mean = truth[mask].mean(axis=0)
    scale = np.abs(mean)
    batch = max(1, round(_BATCH_S / dt))
    sd = (batch_mean_sd(err, batch) if err.shape[0] >= 2 * batch
          else np.full(err.shape[1], np.nan))
    return DesignScore(design, variant, tuple(mean.tolist()),
                       tuple((100 * err.mean(axis=0) / scale).tolist()),
                       tuple((100 * sd / scale).tolist()),
                       tuple((100 * np.sqrt((err ** 2).mean(axis=0)) / scale).tolist()), wall,
                       tuple((np.abs(err) <= 2.0 * sigma).mean(axis=0).tolist()))


def evaluate_log(log: Path, params: ShearerParams, designs: Sequence[str], *,
                 strain_gains: tuple[float, float, float] | None = None,
                 dt: float = 0.02, consider: bool = False,
                 progress: Callable[[float, float], None] | None = None) -> list[DesignScore]:
    """Table 2 rows (filter and smoother) for each design; with ``consider`` the sigmas
    hold the parameter file's tolerances (:mod:`estimator.consider`)."""
    import time

    scores: list[DesignScore] = []
    with LogReader(log, allow_damaged=False) as reader:
        for i, design in enumerate(designs):
            options = EstimateOptions(design=design, smoother=True, dt=dt,
                                      strain_gains=strain_gains, consider=consider)
            started = time.perf_counter()
            run = run_engine(reader, params, options)
            wall = time.perf_counter() - started
            t_ns = run.grid.time_ns(np.arange(run.grid.n_steps))
            if i == 0:
                mask = steady_mask(reader, t_ns)
                truth = _truth(reader, t_ns)
            for variant in ("filter", "smoother"):
                scores.append(_score(run, variant, truth, mask, design, wall, dt))
            if progress:
                progress(i + 1, len(designs))
    return scores
