"""Is the filter consistent with the log? Sustained normalised innovations far above 1.

For a filter whose model fits the data, the normalised innovation squared of a step,
``nis_k = e_k^T S_k^{-1} e_k`` over its ``m_k`` measurement rows, is chi-square with
``m_k`` degrees of freedom, so over a window of steps

.. math:: r_w = \\frac{\\sum_{k \\in w} \\mathrm{nis}_k}{\\sum_{k \\in w} m_k}

has expectation 1 and, with some 4 700 rows in 5 s, a standard deviation of about
0.02. The shift logs are not the filter's model (the simulator's per-pick cutting is
not a shaping filter; at rest the skids' static friction is unknown), so the healthy
level is measured, not assumed. On healthy simulated logs ``r_w`` lies between 0.5 and
1.3 while the machine cuts, reaches about 7 for 5 to 10 s while the drums spin up, and
stays between 3 and 55 for 40 to 165 s after every haulage stop with the drums running
(turnarounds, stops). A wrong calibration (strain gains 3 times off) holds it near 7.5
for as long as it lasts. So the test is one of duration:

a window of :data:`WINDOW_S` (5 s) is *high* where ``r_w > RATIO_LIMIT`` (3); the
filter has *diverged* over any :data:`SUSTAIN_S` (300 s) of windows of which at least
:data:`HIGH_FRACTION` (90 %) are high. Windows without measurements neither count nor
break a stretch. Logs shorter than :data:`SUSTAIN_S` are not tested (the engine still
raises :class:`~estimator.errors.DivergedError` when the state stops being finite).

False alarms (``benchmarks/nis_false_alarms.py`` on 8.8 h of healthy simulated logs of
the demo, plain-coal, calibration and shift scenarios, among them an 8-h shift;
``docs/hardening.md`` has the table): none; the largest share of high windows in any
300 s of them is 55 %, after a haulage stop.

References
----------
Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking and
Navigation*, Wiley 2001, Sec. 5.4.2 (the time-average NIS test).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .engine import ChunkOutput
from .problem import Grid

__all__ = [
    "HIGH_FRACTION",
    "RATIO_LIMIT",
    "SUSTAIN_S",
    "WINDOW_S",
    "Divergence",
    "describe_divergence",
    "diverged_windows",
    "divergence_metadata",
    "nis_divergence",
    "window_ratios",
]

#: Window of the time-average NIS [s].
WINDOW_S = 5.0
#: Diverged: time-average NIS per measurement row above this ...
RATIO_LIMIT = 3.0
#: ... in at least this fraction of the windows ...
HIGH_FRACTION = 0.9
#: ... of any stretch this long [s].
SUSTAIN_S = 300.0


@dataclass(frozen=True, slots=True)
class Divergence:
    """A stretch of the log where the filter was inconsistent with the data.

    ``start_ns`` to ``end_ns`` (step times), with the mean and the largest window
    ratio ``r_w`` over it.
    """

    start_ns: int
    end_ns: int
    mean_ratio: float
    peak_ratio: float

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9


def window_ratios(outputs: Iterable[ChunkOutput], grid: Grid, window_steps: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``(sum of nis, sum of rows)`` per window of ``window_steps`` steps (in step order)."""
    n_win = -(-grid.n_steps // window_steps)
    nis = np.zeros(n_win)
    rows = np.zeros(n_win)
    for out in outputs:
        w = np.arange(out.k0, out.k1) // window_steps
        used = out.rows > 0
        np.add.at(nis, w[used], out.nis[used])
        np.add.at(rows, w[used], out.rows[used])
    return nis, rows


def nis_divergence(outputs: Iterable[ChunkOutput], grid: Grid, *,
                   window_s: float | None = None, limit: float | None = None,
                   sustain_s: float | None = None,
                   fraction: float | None = None) -> list[Divergence]:
    """Stretches where the filter was inconsistent with the log (module docstring).

    A window of ``window_s`` is *high* if its time-average NIS per row exceeds
    ``limit``; the filter has diverged over any ``sustain_s`` of windows of which at
    least ``fraction`` are high. Windows without measurements are skipped. Defaults:
    the module constants (read at call time).
    """
    window_s = WINDOW_S if window_s is None else window_s
    steps = max(1, round(window_s / grid.dt))
    nis, rows = window_ratios(outputs, grid, steps)
    found: list[Divergence] = []
    for a, b, mean, peak in diverged_windows(nis, rows, window_s=window_s, limit=limit,
                                             sustain_s=sustain_s, fraction=fraction):
        start = int(grid.time_ns(a * steps))
        end = int(grid.time_ns(min(grid.n_steps - 1, (b + 1) * steps)))
        found.append(Divergence(start, end, mean, peak))
    return found


def diverged_windows(nis: np.ndarray, rows: np.ndarray, *, window_s: float | None = None,
                     limit: float | None = None, sustain_s: float | None = None,
                     fraction: float | None = None) -> list[tuple[int, int, float, float]]:
    """The test on per-window sums: ``(first, last window, mean ratio, peak ratio)``.

    ``nis`` and ``rows`` are the sums of NIS and of measurement rows per window.
    """
    window_s = WINDOW_S if window_s is None else window_s
    limit = RATIO_LIMIT if limit is None else limit
    sustain_s = SUSTAIN_S if sustain_s is None else sustain_s
    fraction = HIGH_FRACTION if fraction is None else fraction
    idx = np.flatnonzero(rows > 0)           # windows with measurements
    need = max(1, round(sustain_s / window_s))
    if idx.size < need:
        return []
    ratio = nis[idx] / rows[idx]
    high = ratio > limit
    run = np.convolve(high.astype(np.int64), np.ones(need, dtype=np.int64), "valid")
    marked = np.zeros(idx.size, dtype=bool)
    for i in np.flatnonzero(run >= fraction * need):
        marked[i: i + need] = True
    marked &= high                           # a stretch starts and ends with high windows
    out = []
    where = np.flatnonzero(marked)
    if where.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(where) > need)   # gaps of a sustain split stretches
    for a, b in zip(np.r_[where[0], where[breaks + 1]], np.r_[where[breaks], where[-1]],
                    strict=True):
        r = ratio[a: b + 1]
        out.append((int(idx[a]), int(idx[b]), float(r.mean()), float(r.max())))
    return out


def divergence_metadata(found: list[Divergence], t0_ns: int) -> str:
    """JSON of the diverged stretches (times in ns and seconds after ``t0_ns``)."""
    return json.dumps([
        {"start_ns": d.start_ns, "end_ns": d.end_ns,
         "start_s": round((d.start_ns - t0_ns) * 1e-9, 3), "duration_s": round(d.duration_s, 3),
         "mean_nis_per_row": round(d.mean_ratio, 3), "peak_nis_per_row": round(d.peak_ratio, 3)}
        for d in found])


def describe_divergence(found: list[Divergence], t_ref_ns: int) -> list[str]:
    """One line per diverged stretch, for people (times in s from ``t_ref_ns``)."""
    return [
        f"the estimator diverged from {(d.start_ns - t_ref_ns) * 1e-9:.1f} s for "
        f"{d.duration_s:.0f} s: its normalised innovations averaged {d.mean_ratio:.1f} "
        f"(peak {d.peak_ratio:.1f}) per measurement row, expected 1, limit {RATIO_LIMIT:g} "
        "(wrong calibration or parameter file, or a faulty sensor?); its estimates there "
        "are unreliable"
        for d in found
    ]
