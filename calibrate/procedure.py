r"""`shearer calibrate` as a library call: a calibration log in, the strain gains out.

The procedure (docs/calibration.md has the crew's steps and why):

1. **Flitting with load-share steps** fixes ``K_eps_c``. With the drums stopped no drum
   force acts (``F_x = 0``), and stepping the haulage drives' load-share bias at the
   same total force leaves the speed, the skid forces and the friction unchanged, so
   by Eq. (24) the chassis strain changes by exactly ``Delta(F_hr - F_hl) / K_eps_c``,
   with both sides measured (haulage drive forces, raw chassis strain).
   :func:`calibrate.fit.fit_chassis_gain` fits it over window means of the held levels.
   The drums-off stretches also give the arm gauges' zeros.
2. **A steady cut in each direction** fixes ``K_eps_l`` and ``K_eps_r``. With
   ``K_eps_c`` known, the state measurements plus the chassis strain make all eight
   forces observable (paper, Sec. 7), so the estimator runs over each cut with the arm
   strains left out, and the raw arm strains are regressed on the estimated axial arm
   forces (:func:`calibrate.fit.fit_arm_gain`). Ranged up at the roof, the leading
   arm carries almost no axial force, so each arm's gain comes from the cut in which
   it trails.

Segments are found from the sensors only (:mod:`calibrate.segments`); no ``/truth``
channel is ever read.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from formats import Columns, LogReader
from model.params import ShearerParams

from . import segments as seg
from .calibration_file import GAIN_NAMES, Calibration, gain_out_of_range, write_calibration
from .errors import CalibrationError, ManoeuvreMissingError
from .fit import GainFit, fit_arm_gain, fit_chassis_gain, robust_scale
from .segments import Segment, SensorData, Windows

__all__ = ["SCHEMA_VERSION", "CalibrationOptions", "CalibrationResult", "calibrate_log",
           "fit_log"]

ProgressFn = Callable[[float, float], None]
FloatArray = NDArray[np.float64]
SCHEMA_VERSION = 1
#: Arm-strain samples this close to the ends of the estimator run are not used [s]
#: (the smoother has little past or future there).
EDGE_S = 1.0
#: Cutting segments further apart than this get separate estimator runs [s].
GROUP_GAP_S = 20.0


@dataclass(frozen=True, slots=True)
class CalibrationOptions:
    """How the arm gains are estimated (validated on construction).

    ``design``: the estimator's shaping filters. ``harmonic7`` (drum harmonics on all
    eight forces) is the default because the skid normal forces carry a periodic part
    too; ``dt``: estimator step [s]; ``lead_s``: the estimator starts this long before
    the first cutting segment (it converges while the drums spin up).
    """

    design: str = "harmonic7"
    dt: float = 0.02
    lead_s: float = 10.0

    def __post_init__(self) -> None:
        from model.shaping import get_design

        get_design(self.design)
        if not 0.001 <= self.dt <= 0.05:
            raise ValueError(f"dt must lie in [0.001, 0.05] s, got {self.dt}")
        if not self.lead_s >= 0:
            raise ValueError(f"lead_s must be >= 0, got {self.lead_s}")


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    """The fitted calibration and everything it rests on."""

    calibration: Calibration
    chassis: GainFit
    left: GainFit
    right: GainFit
    segments: tuple[Segment, ...]
    log_start_ns: int
    wall_s: float
    output: Path | None = None

    def to_json(self) -> dict[str, Any]:
        """The result as JSON-ready data (``shearer calibrate --json``)."""
        cal = self.calibration
        return {
            "schema_version": SCHEMA_VERSION,
            "output": None if self.output is None else str(self.output),
            "gains": dict(zip(GAIN_NAMES, cal.gains, strict=True)),
            "sigma": dict(zip(GAIN_NAMES, cal.sigma, strict=True)),
            "source": dict(cal.source),
            "fits": {name: f.as_dict() for name, f in
                     zip(GAIN_NAMES, (self.chassis, self.left, self.right), strict=True)},
            "segments": [s.as_dict(self.log_start_ns) for s in self.segments],
            "wall_s": self.wall_s,
        }


class _WindowReader(LogReader):
    """A log reader that sees only ``[start_ns, end_ns)``: the estimator runs there."""

    def __init__(self, path: Path, start_ns: int, end_ns: int) -> None:
        super().__init__(path)
        self._window = (start_ns, end_ns)

    def read_columns(self, topic: str, fields: Sequence[str] | None = None,
                     start_ns: int | None = None, end_ns: int | None = None, *,
                     msgtype: str | None = None, fast: bool = True) -> Columns:
        a, b = self._window
        start = a if start_ns is None else max(start_ns, a)
        end = b if end_ns is None else min(end_ns, b)
        return super().read_columns(topic, fields, start, max(start, end), msgtype=msgtype,
                                    fast=fast)


def _iso(t_ns: int) -> str:
    t = _dt.datetime.fromtimestamp(t_ns * 1e-9, tz=_dt.UTC)
    return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("shearer")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "unknown"


def _robust_mean(x: FloatArray) -> tuple[float, float, int]:
    """Mean and its sd of the samples within 5 robust scales of the median."""
    x = x[np.isfinite(x)]
    if x.size < 10:
        raise ManoeuvreMissingError("too few samples with the drums stopped to zero the "
                                    "arm strain gauges")
    s = robust_scale(x)
    keep = np.abs(x - np.median(x)) <= 5.0 * s if s > 0 else np.ones(x.size, dtype=bool)
    y = x[keep]
    return float(y.mean()), float(y.std(ddof=1) / math.sqrt(y.size)), int((~keep).sum())


def _in_windows(w: Windows, t_ns: NDArray[np.int64], mask: NDArray[np.bool_]) -> NDArray[
        np.bool_]:
    idx = (t_ns - w.start_ns) // w.width_ns
    ok = (idx >= 0) & (idx < w.n)
    out = np.zeros(t_ns.shape, dtype=bool)
    out[ok] = mask[idx[ok]]
    return out


def _window_mask(w: Windows, spans: Sequence[Segment]) -> NDArray[np.bool_]:
    mask = np.zeros(w.n, dtype=bool)
    for s in spans:
        i0 = int((s.start_ns - w.start_ns) // w.width_ns)
        i1 = int((s.end_ns - w.start_ns) // w.width_ns)
        mask[i0:i1] = True
    return mask


def _chassis(data: SensorData, w: Windows, levels: list[Segment],
             params: ShearerParams) -> GainFit:
    st = data["/strain"]
    eps, n_eps = seg.window_means(st.t_ns, st["chassis_microstrain"] * 1e-6, w.start_ns,
                                  w.width_ns, w.n)
    rows: list[tuple[float, float, float, int, float, float]] = []
    for lv in levels:
        if not lv.used:
            continue
        i0 = int((lv.start_ns - w.start_ns) // w.width_ns)
        i1 = int((lv.end_ns - w.start_ns) // w.width_ns)
        for i in range(i0, i1):
            if w.counts["D"][i] and n_eps[i] and np.isfinite(eps[i]):
                t_mid = (w.start_ns + (i + 0.5) * w.width_ns - data.start_ns) * 1e-9
                rows.append((w.means["D"][i], eps[i], t_mid, lv.direction,
                             math.sqrt(2.0) * params.sensors.haulage_force_sd
                             / math.sqrt(w.counts["D"][i]),
                             params.sensors.strain_sd * 1e-6 / math.sqrt(n_eps[i])))
    a = np.asarray(rows, dtype=np.float64)
    n_levels = len(seg.distinct_levels(levels))
    return fit_chassis_gain(a[:, 0], a[:, 1], a[:, 2], a[:, 3].astype(np.int64), a[:, 4],
                            a[:, 5], gain_guess=params.strain.K_eps_c, drift=n_levels >= 3)


def _estimator_runs(cutting: Sequence[Segment], data: SensorData,
                    options: CalibrationOptions) -> list[tuple[int, int, list[Segment]]]:
    """Spans ``[start, end)`` the estimator runs over, each with its cutting segments.

    Cutting segments less than :data:`GROUP_GAP_S` apart share a run; a longer gap (a
    turnaround: the machine stands, the arms re-range) starts a new one, so the
    estimator never has to coast through a long stop."""
    groups: list[list[Segment]] = []
    for s in cutting:
        if not s.used:
            continue
        if groups and s.start_ns - groups[-1][-1].end_ns <= GROUP_GAP_S * 1e9:
            groups[-1].append(s)
        else:
            groups.append([s])
    spans = []
    for g in groups:
        start = max(data.start_ns, g[0].start_ns - int(options.lead_s * 1e9))
        end = min(data.end_ns, g[-1].end_ns + int(2 * EDGE_S * 1e9))
        spans.append((start, end, g))
    return spans


def _axial_forces(reader: LogReader, data: SensorData, w: Windows, span: tuple[int, int],
                  segments: list[Segment], K_c: float, params: ShearerParams,
                  options: CalibrationOptions, progress: ProgressFn | None
                  ) -> tuple[NDArray[np.bool_], FloatArray, FloatArray]:
    """Estimated axial arm forces (Eq. 24 rows 2-3) at the strain samples of
    ``segments``: (which strain samples, left, right)."""
    from estimator.noise import CALIBRATION_TUNING
    from estimator.pipeline import EstimateOptions, run_engine

    nominal = params.strain.as_array()
    est = EstimateOptions(design=options.design, smoother=True, dt=options.dt,
                          strain_gains=(K_c, float(nominal[1]), float(nominal[2])),
                          calibration_source="calibration", exclude=("eps_l", "eps_r"),
                          noise=CALIBRATION_TUNING.get(options.design))
    with _WindowReader(reader.path, span[0], span[1]) as window:
        run = run_engine(window, params, est, progress=progress)
    t_step = run.grid.time_ns(np.arange(run.grid.n_steps))
    forces = np.concatenate([o.forces for o in run.smoothed])
    # The estimates at the strain sample times: a cubic through the step values keeps
    # the drum harmonics (up to ~10 Hz) that linear interpolation would flatten.
    spline = CubicSpline((t_step - t_step[0]) * 1e-9, forces[:, 2:6], axis=0)
    st, hy = data["/strain"], data["/hydraulics"]
    keep = (_in_windows(w, st.t_ns, _window_mask(w, segments))
            & (st.t_ns >= t_step[0] + int(EDGE_S * 1e9))
            & (st.t_ns <= t_step[-1] - int(EDGE_S * 1e9)))
    t_s = st.t_ns[keep]
    F_xl, F_xr, F_yl, F_yr = spline((t_s - t_step[0]) * 1e-9).T
    b_l = np.interp(t_s, hy.t_ns, hy["arm_angle_left_rad"])
    b_r = np.interp(t_s, hy.t_ns, hy["arm_angle_right_rad"])
    return keep, F_xl * np.cos(b_l) + F_yl * np.sin(b_l), -F_xr * np.cos(b_r) + F_yr * np.sin(b_r)


def _arms(reader: LogReader, data: SensorData, w: Windows, cutting: list[Segment],
          K_c: float, params: ShearerParams, options: CalibrationOptions,
          progress: ProgressFn | None) -> tuple[GainFit, GainFit, list[tuple[int, int]]]:
    spans = _estimator_runs(cutting, data, options)
    st = data["/strain"]
    keep = np.zeros(st.t_ns.shape, dtype=bool)
    axial = np.zeros((2, st.t_ns.size))
    total = sum(b - a for a, b, _ in spans)
    done = 0
    for a, b, segments in spans:
        def part(d: float, t: float, _done: int = done, _len: int = b - a) -> None:
            if progress is not None:
                progress(_done + d / max(t, 1e-9) * _len, total)

        k, ax_l, ax_r = _axial_forces(reader, data, w, (a, b), segments, K_c, params,
                                      options, part)
        keep |= k
        axial[0, k], axial[1, k] = ax_l, ax_r
        done += b - a
    at_zero = _in_windows(w, st.t_ns, seg.zero_windows(w, params))
    sd = params.sensors.strain_sd * 1e-6
    t_s = (st.t_ns[keep] - data.start_ns) * 1e-9
    fits = []
    for i, name in enumerate(("arm_left_microstrain", "arm_right_microstrain")):
        raw = st[name] * 1e-6
        z, z_sd, _ = _robust_mean(raw[at_zero])
        y, x = raw[keep], axial[i, keep]
        ok = np.isfinite(y) & np.isfinite(x)
        fits.append(fit_arm_gain(y[ok], x[ok], t_s[ok], zero=z, zero_sd=z_sd, strain_sd=sd))
    return fits[0], fits[1], [(a, b) for a, b, _ in spans]


def _with_chassis_uncertainty(f: GainFit, chassis: GainFit) -> GainFit:
    """Add the chassis gain's relative uncertainty in quadrature (the estimated forces
    scale at most in proportion with ``K_eps_c``: a conservative first order)."""
    rel = chassis.sigma / chassis.gain
    sigma = math.hypot(f.sigma, f.gain * rel)
    return GainFit(f.gain, sigma, f.sigma_residual, f.sigma_noise, f.residual_rms_n,
                   f.n_used, f.n_rejected, {**f.extra, "sigma_from_K_eps_c": f.gain * rel})


def _check_manoeuvres(log: Path, flitting: list[Segment], levels: list[Segment],
                      cutting: list[Segment]) -> None:
    """Raise one error naming every manoeuvre the log lacks."""
    missing = []
    if not any(s.used for s in flitting):
        missing.append(
            f"flitting with both drums stopped (at least {seg.FLIT_MIN_S:g} s at a steady "
            f"speed of {seg.FLIT_MIN_SPEED:g} m/s or more; needed for K_eps_c and the arm "
            "gauge zeros)")
    distinct = seg.distinct_levels(levels)
    if len(distinct) < 2 or distinct[-1] - distinct[0] < seg.LEVEL_MIN_SPAN_N:
        found = ", ".join(str(round(x * 1e-3)) for x in distinct) or "none"
        missing.append(
            "load-share steps while flitting (held levels of F_hr - F_hl, at least "
            f"{seg.LEVEL_MIN_S:g} s each, spanning {seg.LEVEL_MIN_SPAN_N * 1e-3:.0f} kN or "
            f"more; levels found [kN]: {found}; needed for K_eps_c)")
    directions = {s.direction for s in cutting if s.used}
    if not directions:
        missing.append(
            f"steady cutting with both drums (at least {seg.CUT_MIN_S:g} s with both drums "
            "at speed and loaded, the machine moving and the arms still, in each "
            "direction; needed for K_eps_l and K_eps_r)")
    elif len(directions) == 1:
        other = "-x" if 1 in directions else "+x"
        missing.append(
            f"steady cutting towards {other} as well (only the trailing arm, ranged down, "
            "carries enough axial force: each arm must trail in one cut; needed for the "
            f"{'left' if other == '+x' else 'right'} arm's K_eps)")
    if missing:
        plural = "s" if len(missing) > 1 else ""
        raise ManoeuvreMissingError(f"{log}: missing manoeuvre{plural}: " + "; ".join(missing)
                                    + " (docs/calibration.md lists the steps)")


def fit_log(log: Path, params: ShearerParams,
            options: CalibrationOptions | None = None, *,
            progress: ProgressFn | None = None) -> CalibrationResult:
    """Fit the three strain gains from a calibration log (nothing is written).

    Raises
    ------
    ManoeuvreMissingError
        The log lacks a manoeuvre the procedure needs (the message names it).
    CalibrationError
        A needed channel is missing, or the fit cannot be made.
    formats.errors.FormatError, estimator.errors.EstimatorError
        The log cannot be read, or the estimator fails on it.
    """
    options = options or CalibrationOptions()
    started = time.perf_counter()
    log = Path(log)
    with LogReader(log) as reader:
        data = seg.read_sensors(reader)
        w = seg.detection_windows(data)
        flitting = seg.find_flitting(w, params)
        levels = seg.find_levels(w, flitting, params)
        cutting = seg.find_cutting(w, params)
        _check_manoeuvres(log, flitting, levels, cutting)
        chassis = _chassis(data, w, levels, params)
        left, right, est_span = _arms(reader, data, w, cutting, chassis.gain, params,
                                      options, progress)
    left = _with_chassis_uncertainty(left, chassis)
    right = _with_chassis_uncertainty(right, chassis)
    used = [s for s in (*levels, *cutting) if s.used]
    span = (min(s.start_ns for s in used), max(s.end_ns for s in used))
    t0 = data.start_ns
    source: dict[str, Any] = {
        "log": str(log),
        "log_start": _iso(t0),
        "span_start": _iso(span[0]),
        "span_end": _iso(span[1]),
        "span_start_s": round((span[0] - t0) * 1e-9, 3),
        "span_end_s": round((span[1] - t0) * 1e-9, 3),
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace(
            "+00:00", "Z"),
        "params_name": params.name,
        "params_source": params.source,
        "params_format_version": params.format_version,
        "params_digest": params.digest,
        "procedure": "flitting load-share steps (K_eps_c); a steady cut each way, arm "
                     "strains on estimated axial forces (K_eps_l, K_eps_r; "
                     f"{options.design}, dt {options.dt:g} s)",
        "load_share_levels_kn": ", ".join(f"{x * 1e-3:.1f}" for x in
                                          seg.distinct_levels(levels)),
        "cutting_s": round(sum(s.duration_s for s in cutting if s.used), 2),
        "estimator_spans_s": ", ".join(f"{(a - t0) * 1e-9:.1f}-{(b - t0) * 1e-9:.1f}"
                                       for a, b in est_span),
        "residual_rms_c_n": chassis.residual_rms_n,
        "residual_rms_l_n": left.residual_rms_n,
        "residual_rms_r_n": right.residual_rms_n,
        "rejected_windows_c": chassis.n_rejected,
        "rejected_samples_l": left.n_rejected,
        "rejected_samples_r": right.n_rejected,
        "shearer_version": _version(),
    }
    cal = Calibration((chassis.gain, left.gain, right.gain),
                      (chassis.sigma, left.sigma, right.sigma), source)
    segments = tuple(sorted((*flitting, *levels, *cutting), key=lambda s: s.start_ns))
    return CalibrationResult(cal, chassis, left, right, segments, t0,
                             time.perf_counter() - started)


def calibrate_log(log: Path, output: Path, params: ShearerParams,
                  options: CalibrationOptions | None = None, *, overwrite: bool = False,
                  progress: ProgressFn | None = None) -> CalibrationResult:
    """`shearer calibrate`: fit the gains of ``log`` and write them to ``output`` (TOML).

    The output is checked before the (long) fit and written atomically.

    Raises
    ------
    formats.errors.OutputExistsError
        ``output`` exists and ``overwrite`` is False.
    ManoeuvreMissingError, CalibrationError
        See :func:`fit_log`.
    """
    from formats.atomic import AtomicOutput, check_paths
    from formats.errors import OutputExistsError

    output = Path(output)
    check_paths([("log", log)], [output])  # never over the log, --force or not
    if output.exists() and not overwrite:
        raise OutputExistsError(f"{output}: already exists (use --force to replace it)")
    if output.is_dir():
        raise CalibrationError(f"{output}: is a directory, expected a file name")
    # a missing or read-only directory fails here, not after the fit: try a temporary file
    AtomicOutput(output, overwrite=True).discard()
    result = fit_log(log, params, options, progress=progress)
    g, s = result.calibration.gains, result.calibration.sigma
    bad = gain_out_of_range(g, params.strain.gains())
    if bad:  # a file `estimate` would refuse is not written
        raise CalibrationError(f"{log}: fitted {bad}; check the parameter file and the "
                               "log's strain channels; nothing written")
    comment = "\n".join(f"{n} = {gi:.6g} +- {si:.2g} N per unit strain"
                        for n, gi, si in zip(GAIN_NAMES, g, s, strict=True))
    write_calibration(output, result.calibration, overwrite=overwrite, comment=comment)
    return CalibrationResult(result.calibration, result.chassis, result.left, result.right,
                             result.segments, result.log_start_ns, result.wall_s, output)
