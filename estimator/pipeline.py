"""`shearer estimate` as a library call: log in, Parquet and MCAP estimates out.

The log is read in chunks of time (the columnar fast path of :mod:`formats`), each
arranged on the step grid (:mod:`estimator.problem`) and run through the engine; the
smoother reads the chunks again in reverse. Outputs are written to temporary files in
the target directory and renamed into place only when complete.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from threadpoolctl import ThreadpoolController

from formats import LogReader, LogWriter
from formats.atomic import (
    AtomicOutput,
    check_paths,
    commit_together,
    log_fingerprint,
    printable_path,
)
from formats.errors import (
    FieldMissingError,
    FormatError,
    UnwritableOutputError,
)
from model.params import ShearerParams
from model.plant import FORCE_NAMES
from model.shaping import get_design

from .consider import ConsiderItem, consider_items, perturb
from .consistency import Divergence, divergence_metadata, nis_divergence
from .engine import ChunkOutput, Engine
from .errors import (
    DamagedInputError,
    InputDataError,
    MissingChannelError,
    NotAShearerLogError,
)
from .noise import EkfNoise, tuning_for
from .problem import GROUPS, INPUT_FIELDS, Grid, build_problem
from .timebase import ChannelData, TimeAudit, TimeSpan, audit_log, mask_steps, read_and_audit

__all__ = ["EngineRun", "EstimateOptions", "EstimateResult", "estimate_log", "output_paths",
           "read_span", "required_topics", "run_engine"]

ProgressFn = Callable[[float, float], None]
MARGIN_NS = 200_000_000
#: Haulage speed below which the estimator's skid friction fades to zero [m/s] (Coulomb
#: friction regularised: at rest the static friction is unknown, in motion it is mu F_n).
FRICTION_SPEED = 0.01
SCHEMA_VERSION = 1
#: The longest silence of every channel at once [s] that the estimator bridges by
#: prediction: the force models' random walks and the plant's drift grow the covariance
#: without bound, and a 10 s silence made the state non-finite. After a longer one the
#: estimate starts again from its prior at the first data (a restart, flagged).
BRIDGE_S = 5.0
#: Sensor data of a log [bytes] up to which the estimator reads each channel once, whole,
#: and keeps it (a shearer log holds 2.9 MB a minute: some 45 minutes); a longer log's
#: channels are read once for the time audit and then span by span.
READ_BUDGET = 128 * 2**20


@dataclass(frozen=True, slots=True)
class EstimateOptions:
    """What `shearer estimate` does (validated on construction)."""

    design: str = "harmonic7-step-normal"
    smoother: bool = True
    dt: float = 0.02
    engine: str = "numba"
    chunk_s: float = 60.0
    strain_gains: tuple[float, float, float] | None = None
    calibration_source: str = "nominal"
    noise: EkfNoise | None = None          # None: the design's tuned noise
    #: measurement kinds (MEASUREMENT_NAMES) to leave out, e.g. the arm strains while
    #: calibrating their gains
    exclude: tuple[str, ...] = ()
    #: add the parameter and transducer tolerances to the sigmas (estimator.consider:
    #: one more causal filter run per uncertain constant)
    consider: bool = False
    #: remaining sd of calibrated strain gains (fractions), from the calibration file
    strain_gain_sd: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        get_design(self.design)
        if not 0.001 <= self.dt <= 0.05:
            raise ValueError(f"dt must lie in [0.001, 0.05] s, got {self.dt}")
        if self.engine not in ("numba", "filterpy"):
            raise ValueError(f"unknown engine {self.engine!r}; choose numba or filterpy")
        if self.engine == "filterpy" and self.smoother:
            raise ValueError("the filterpy reference engine runs the causal filter only; "
                             "add --no-smoother")
        if self.chunk_s < 1.0:
            raise ValueError("chunk_s must be at least 1 s")
        from model.measurement import MEASUREMENT_NAMES

        unknown = [m for m in self.exclude if m not in MEASUREMENT_NAMES]
        if unknown:
            raise ValueError(f"unknown measurement {unknown[0]!r} in exclude")


@dataclass(slots=True)
class EstimateResult:
    parquet: Path
    mcap: Path
    n_steps: int
    duration_s: float
    wall_s: float
    dropped_nan: dict[str, int] = field(default_factory=dict)
    #: known-input samples rejected as spikes and bridged, per channel
    input_spikes: dict[str, int] = field(default_factory=dict)
    #: the silences (s) after which the estimate started again from its prior
    restarts: list[float] = field(default_factory=list)
    gated: dict[str, int] = field(default_factory=dict)
    gap_steps: int = 0
    diverged_windows: int = 0
    damaged: str | None = None
    nominal_gains: bool = True
    #: the channels' time bases (duplicates, dropouts, clock jumps; estimator.timebase)
    times: TimeAudit | None = None
    #: stretches where the filter was inconsistent with the log (estimator.consistency)
    divergence: list[Divergence] = field(default_factory=list)
    #: first and last step time [ns]
    span_ns: tuple[int, int] = (0, 0)


def required_topics() -> list[str]:
    topics = [g.topic for g in GROUPS] + [t for t, _ in INPUT_FIELDS.values()]
    return sorted(set(topics))


def _fields_by_topic() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for g in GROUPS:
        out.setdefault(g.topic, []).extend(g.fields)
    for topic, fld in INPUT_FIELDS.values():
        out.setdefault(topic, []).append(fld)
    return {k: sorted(set(v)) for k, v in out.items()}


def read_span(reader: LogReader, start_ns: int | None, end_ns: int | None,
              times: TimeAudit | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Read every channel the estimator needs between two times (never /truth).

    Samples in the intervals ``times`` excludes (a clock set back) are left out.
    """
    span: dict[str, dict[str, np.ndarray]] = {}
    for topic, fields in _fields_by_topic().items():
        try:
            cols = reader.read_columns(topic, fields, start_ns, end_ns)
        except FieldMissingError as err:
            raise InputDataError(f"{err}") from err
        span[topic] = _channel_span(reader.path, topic, cols.msgtype,
                                    np.asarray(cols.log_time_ns),
                                    {f: cols[f] for f in fields}, times)
    return span


def _slice_span(path: Path, data: dict[str, ChannelData], start_ns: int | None,
                end_ns: int | None, times: TimeAudit | None
                ) -> dict[str, dict[str, np.ndarray]]:
    """:func:`read_span` from channels read whole (:func:`read_and_audit`): the same rows.

    A channel's rows are sorted by log time, so ``start_ns <= t < end_ns`` is one slice.
    """
    span: dict[str, dict[str, np.ndarray]] = {}
    for topic, fields in _fields_by_topic().items():
        d = data[topic]
        t = d["log_time_ns"]
        i0 = 0 if start_ns is None else int(np.searchsorted(t, start_ns, side="left"))
        i1 = t.size if end_ns is None else int(np.searchsorted(t, end_ns, side="left"))
        i1 = max(i0, i1)
        span[topic] = _channel_span(path, topic, d["msgtype"], t[i0:i1],
                                    {f: d[f][i0:i1] for f in fields}, times)
    return span


def _channel_span(path: Path, topic: str, msgtype: str, t: np.ndarray,
                  values: dict[str, Any], times: TimeAudit | None) -> dict[str, np.ndarray]:
    """One channel of a span: the excluded intervals left out, every field checked to
    hold one number a message."""
    keep = None
    for a, b in times.excluded(topic) if times is not None else ():
        out = (t < a) | (t >= b)
        keep = out if keep is None else keep & out
    d = {"log_time_ns": t if keep is None else t[keep]}
    for f, raw in values.items():
        v = np.asarray(raw)
        if v.dtype.kind not in "fiub" or v.ndim != 1:
            raise InputDataError(
                f"{path}: channel {topic} ({msgtype}): field {f!r} holds "
                f"{v.dtype} values of shape {v.shape[1:]}, expected one number a message")
        d[f] = v if keep is None else v[keep]
    return d


def _read_log(reader: LogReader) -> tuple[TimeAudit, dict[str, ChannelData] | None]:
    """The time audit of the channels the estimator needs, and, for a log whose data
    fits :data:`READ_BUDGET`, that data: one read of each channel for both (each chunk
    decompressed once). For a longer log only the times and stamps (``None``): its
    spans are read as they are estimated."""
    by_topic = _fields_by_topic()
    fields = {t: by_topic[t] for t in required_topics()}   # the audit's channel order
    channels = reader.channels
    size = sum(channels[t].message_count * (len(f) + 1) * 8 for t, f in fields.items())
    if size > READ_BUDGET:
        return audit_log(reader, fields), None
    return read_and_audit(reader, fields)


def _check_channels(reader: LogReader) -> None:
    """Every channel the estimator needs is there, with messages and the fields it reads.

    Extra channels are ignored. Raises MissingChannelError, NotAShearerLogError or
    InputDataError (a field missing: it names the field, the channel and its type).
    """
    have = set(reader.channels)
    need = required_topics()
    missing = [t for t in need if t not in have]
    if missing and reader.damage is not None:
        what = ("none of the shearer channels is readable" if len(missing) == len(need) else
                f"missing channel{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
        raise DamagedInputError(
            f"{reader.path}: {what}, and the log is damaged (its data may have been in the "
            f"lost part): {reader.damage.problems[0]}")
    if len(missing) == len(need):
        raise NotAShearerLogError(
            f"{reader.path}: not a shearer log (none of the channels {', '.join(need)})")
    if missing:
        raise MissingChannelError(
            f"{reader.path}: missing channel{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)}")
    empty = [t for t in need if reader.channels[t].message_count == 0]
    if empty and reader.damage is not None:
        raise DamagedInputError(
            f"{reader.path}: channel {empty[0]} has no readable messages, and the log is "
            f"damaged (they may have been in the lost part): {reader.damage.problems[0]}")
    if empty:
        raise MissingChannelError(f"{reader.path}: channel {empty[0]} has no messages")
    for topic, fields in _fields_by_topic().items():
        try:  # an empty time range: checks the fields, reads nothing
            reader.read_columns(topic, fields, 0, 0)
        except FieldMissingError as err:
            raise InputDataError(str(err)) from err


def _grid(reader: LogReader, times: TimeAudit, dt: float) -> Grid:
    lost = [t for t, c in times.channels.items() if c.samples == 0]
    if lost:
        n = reader.channels[lost[0]].message_count
        raise DamagedInputError(
            f"{reader.path}: channel {lost[0]}: none of its {n} messages is readable (lost "
            "to damage); nothing to estimate")
    firsts = [c.first_ns for c in times.channels.values()]
    lasts = [c.last_ns for c in times.channels.values()]
    t0 = max(firsts) + round(dt * 1e9)
    t1 = min(lasts) - round(dt * 1e9)
    n = (t1 - t0) // round(dt * 1e9)
    if n < 10:
        cls = InputDataError if reader.damage is None else DamagedInputError
        raise cls(f"{reader.path}: the channels overlap for less than {10 * dt:.2f} s"
                  + ("" if reader.damage is None else " of what is readable"))
    return Grid(t0, dt, int(n))


def output_paths(out_prefix: Path) -> tuple[Path, Path]:
    """``PREFIX.parquet`` and ``PREFIX.mcap``.

    Raises
    ------
    UnwritableOutputError
        The prefix has no file name (``""``, ``.``, ``..``: it would write ``..parquet``).
    """
    if Path(out_prefix).name in ("", ".", ".."):
        raise UnwritableOutputError(f"{os.fsdecode(out_prefix)!r}: is not a file name; the "
                                    "output prefix names PREFIX.parquet and PREFIX.mcap")
    return Path(f"{out_prefix}.parquet"), Path(f"{out_prefix}.mcap")


def estimate_log(
    log: Path,
    out_prefix: Path,
    params: ShearerParams,
    options: EstimateOptions,
    *,
    overwrite: bool = False,
    progress: ProgressFn | None = None,
) -> EstimateResult:
    """Estimate the eight unknown forces of a shift log.

    Writes ``<out_prefix>.parquet`` and ``<out_prefix>.mcap``. Raises the errors of
    :mod:`formats.errors` and :mod:`estimator.errors`; never leaves a partial output.
    """
    started = time.perf_counter()
    parquet_path, mcap_path = output_paths(out_prefix)
    # an output over the log (a link to it included) is refused, --force or not; and a
    # missing output directory is refused here, before the run, and never created
    check_paths([("log", log)], [parquet_path, mcap_path])
    for p in (parquet_path, mcap_path):
        if p.exists() and not overwrite:
            from formats.errors import OutputExistsError

            raise OutputExistsError(f"{p}: already exists (use --force to replace it)")
    with LogReader(log, allow_damaged=True) as reader:
        run = run_engine(reader, params, options, progress=progress)
        meta = _metadata(log, params, options, run.gains, run.grid, run.damage)
        meta.update(_audit_metadata(run))
        outputs = run.smoothed if options.smoother else run.filtered
        result = _write(iter(outputs), run.grid, parquet_path, mcap_path, meta, overwrite,
                        _dropout_spans(run.times), run.consider)
    dropped, gated, damage, grid = run.dropped, run.gated, run.damage, run.grid
    result.dropped_nan = dropped
    result.input_spikes = run.rejected
    result.restarts = [(b - a) * grid.dt for a, b in run.silences if b < grid.n_steps]
    result.gated = gated
    result.damaged = None if damage is None else str(damage)
    result.nominal_gains = options.strain_gains is None
    result.wall_s = time.perf_counter() - started
    result.n_steps = grid.n_steps
    result.duration_s = grid.n_steps * grid.dt
    result.times = run.times
    result.divergence = run.divergence
    result.diverged_windows = len(run.divergence)
    result.span_ns = (int(grid.t0_ns), int(grid.time_ns(grid.n_steps - 1)))
    return result


def _dropout_spans(times: TimeAudit | None) -> list[TimeSpan]:
    return [] if times is None else times.dropouts() + times.overlaps()


def _audit_metadata(run: EngineRun) -> dict[str, str]:
    """What the checks found, as JSON (times in ns, and in s from the log's first sample)."""
    meta = {} if run.times is None else run.times.metadata()
    t_ref = run.grid.t0_ns if run.times is None else run.times.start_ns
    meta["dropout_bits"] = json.dumps(required_topics())
    meta["diverged"] = divergence_metadata(run.divergence, t_ref)
    meta["nan_samples"] = json.dumps(run.dropped)
    meta["input_spikes"] = json.dumps(run.rejected)
    meta["restarts"] = json.dumps([
        {"time_ns": int(run.grid.time_ns(b)), "after_silence_s": round((b - a) * run.grid.dt, 3)}
        for a, b in run.silences if b < run.grid.n_steps])
    return meta


@dataclass(slots=True)
class EngineRun:
    """What one pass of the engine over a log produced (outputs in time order)."""

    grid: Grid
    gains: tuple[float, ...]
    filtered: list[ChunkOutput]
    smoothed: list[ChunkOutput]
    dropped: dict[str, int]
    gated: dict[str, int]
    damage: Any
    #: the channels' time bases (estimator.timebase)
    times: TimeAudit | None = None
    #: stretches where the filter was inconsistent with the log (estimator.consistency)
    divergence: list[Divergence] = field(default_factory=list)
    #: the consider sd of each force at each step (n_steps, 8), included in the
    #: outputs' sigmas; None without ``EstimateOptions.consider``
    consider: np.ndarray | None = None
    #: input samples rejected as spikes and bridged, per channel (estimator.problem)
    rejected: dict[str, int] = field(default_factory=dict)
    #: step ranges [a, b) of the long silences after which the estimate restarted
    silences: list[tuple[int, int]] = field(default_factory=list)


def run_engine(reader: LogReader, params: ShearerParams, options: EstimateOptions, *,
               progress: ProgressFn | None = None) -> EngineRun:
    """Run the filter (and the smoother, if asked) over every chunk of a log.

    Checks the channels first (:func:`_check_channels`) and their time bases
    (:func:`estimator.timebase.read_and_audit`, which also reads the data of a log up to
    :data:`READ_BUDGET`); afterwards the consistency of the filter
    (:func:`estimator.consistency.nis_divergence`, reported, not raised). With
    ``options.consider`` the parameter and transducer tolerances are added to the sigmas
    (:mod:`estimator.consider`; the run's ``consider`` holds their share).
    """
    _check_channels(reader)
    gains = tuple(options.strain_gains or params.strain.as_array())
    times, data = _read_log(reader)
    grid = _grid(reader, times, options.dt)
    n_consider = len(_consider_items(params, options)) if options.consider else 0
    total = 1.0 + n_consider * CONSIDER_COST

    def main_progress(done: float, of: float) -> None:
        if progress:
            progress(done / of, total)

    quiet = silences(times, grid)
    filtered, smoothed, dropped, gated_count, rejected = _segmented_pass(
        reader, times, data, grid, quiet, params, options, gains, None, main_progress)
    gated = {GROUPS[g].topic: int(c) for g, c in enumerate(gated_count) if c}
    run = EngineRun(grid, gains, filtered, smoothed, dropped, gated, reader.damage, times,
                    nis_divergence(filtered, grid), rejected=rejected, silences=quiet)
    if n_consider:
        def consider_progress(done: float, of: float) -> None:
            if progress:
                progress(1.0 + (total - 1.0) * done / of, total)

        run.consider = _consider_sd(reader, times, data, grid, quiet, params, options,
                                    gains, consider_progress)
        for out in (*filtered, *smoothed):
            c = run.consider[out.k0:out.k1]
            out.sigma[...] = np.sqrt(out.sigma ** 2 + c ** 2)
    return run


#: A sensitivity run's cost against the estimate's, for the progress bar: a causal
#: filter costs about half the filter and smoother.
CONSIDER_COST = 0.5


def _consider_items(params: ShearerParams, options: EstimateOptions) -> list[ConsiderItem]:
    return consider_items(params, strain_gains_known=options.strain_gains is not None,
                          strain_gain_sd=options.strain_gain_sd)


def silences(times: TimeAudit, grid: Grid) -> list[tuple[int, int]]:
    """Step ranges ``[a, b)`` of ``grid`` inside which every channel is silent for longer
    than :data:`BRIDGE_S`: each channel's dropouts and the stretches of a clock set back
    whose samples are left out (:mod:`estimator.timebase`), common to all channels."""
    spans: list[tuple[int, int]] | None = None
    for ch in times.channels.values():
        mine = _merged([(d.start_ns, d.end_ns) for d in (*ch.dropouts, *ch.overlaps)])
        if spans is None:
            spans = mine
            continue
        spans = [(max(a, c), min(b, d)) for a, b in spans for c, d in mine
                 if max(a, c) < min(b, d)]
    out = []
    for a_ns, b_ns in sorted(spans or []):
        if (b_ns - a_ns) * 1e-9 <= BRIDGE_S:
            continue
        ka = max(0, math.ceil((a_ns - grid.t0_ns) / (grid.dt * 1e9)))
        kb = min(grid.n_steps, math.ceil((b_ns - grid.t0_ns) / (grid.dt * 1e9)))
        if kb > ka:
            out.append((ka, kb))
    return out


def _merged(spans: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Overlapping or touching intervals joined."""
    out: list[tuple[int, int]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _segmented_pass(reader: LogReader, times: TimeAudit,
                    data: dict[str, ChannelData] | None, grid: Grid,
                    quiet: list[tuple[int, int]], params: ShearerParams,
                    options: EstimateOptions, gains: tuple[float, ...],
                    transform: Callable[[dict[str, dict[str, np.ndarray]]], None] | None,
                    progress: ProgressFn | None,
                    ) -> tuple[list[ChunkOutput], list[ChunkOutput], dict[str, int],
                               np.ndarray, dict[str, int]]:
    """:func:`_pass` over the stretches between the log's long silences ``quiet``
    (:func:`silences`), each from the prior, as one output on ``grid``: the silent steps
    hold NaN forces and no measurement rows (prediction-only steps, the ``gap`` column)."""
    if not quiet:
        return _pass(reader, times, data, grid, params, options, gains, transform, progress)
    bounds, k = [], 0
    for a, b in quiet:
        if a > k:
            bounds.append((k, a))
        k = b
    if k < grid.n_steps:
        bounds.append((k, grid.n_steps))
    filtered: list[ChunkOutput] = []
    smoothed: list[ChunkOutput] = []
    dropped: dict[str, int] = {}
    rejected: dict[str, int] = {}
    gated_count: np.ndarray | None = None
    done = 0
    for a, b in bounds:
        sub = Grid(int(grid.time_ns(a)), grid.dt, b - a)

        def sub_progress(d: float, of: float, start: int = done, n: int = b - a) -> None:
            if progress:
                progress((start + d / of * n) / grid.n_steps, 1.0)

        f, sm, dr, gc, rj = _pass(reader, times, data, sub, params, options, gains,
                                  transform, sub_progress)
        done += b - a
        filtered += [_shifted(o, a) for o in f]
        smoothed += [_shifted(o, a) for o in sm]
        for src, dst in ((dr, dropped), (rj, rejected)):
            for topic, n in src.items():
                dst[topic] = dst.get(topic, 0) + n
        gated_count = gc.copy() if gated_count is None else gated_count + gc
    for a, b in quiet:
        filtered.append(_silent(a, b))
        if options.smoother:
            smoothed.append(_silent(a, b))
    filtered.sort(key=lambda o: o.k0)
    smoothed.sort(key=lambda o: o.k0)
    assert gated_count is not None
    return filtered, smoothed, dropped, gated_count, rejected


def _shifted(out: ChunkOutput, k: int) -> ChunkOutput:
    out.k0 += k
    out.k1 += k
    return out


def _silent(a: int, b: int) -> ChunkOutput:
    n = b - a
    return ChunkOutput(a, b, np.full((n, 8), np.nan), np.full((n, 8), np.nan), np.zeros(n),
                       np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
                       np.full(n, np.nan), np.full((n, 2), np.nan))


def _pass(reader: LogReader, times: TimeAudit, data: dict[str, ChannelData] | None,
          grid: Grid, params: ShearerParams, options: EstimateOptions,
          gains: tuple[float, ...],
          transform: Callable[[dict[str, dict[str, np.ndarray]]], None] | None,
          progress: ProgressFn | None,
          ) -> tuple[list[ChunkOutput], list[ChunkOutput], dict[str, int], np.ndarray,
                     dict[str, int]]:
    """One run of the engine over the log's chunks: filtered and smoothed outputs (time
    order), NaN samples dropped per channel, gated updates per channel group, input
    spikes rejected per channel (:func:`estimator.problem.build_problem`).
    ``transform`` changes each span's samples in place before they are used."""
    steps_per_chunk = max(1, round(options.chunk_s / options.dt))
    n_chunks = math.ceil(grid.n_steps / steps_per_chunk)
    dropped: dict[str, int] = {}
    rejected: dict[str, int] = {}
    counted: set[int] = set()

    def chunk_at(i: int):  # type: ignore[no-untyped-def]
        k0 = i * steps_per_chunk
        k1 = min(grid.n_steps, k0 + steps_per_chunk)
        t_a = int(grid.time_ns(k0)) - MARGIN_NS
        t_b = int(grid.time_ns(k1)) + MARGIN_NS
        span = (read_span(reader, t_a, t_b, times) if data is None
                else _slice_span(reader.path, data, t_a, t_b, times))
        if transform is not None:
            transform(span)
        prob = build_problem(span, grid, k0, k1, stiction_speed=FRICTION_SPEED)
        if i not in counted:
            counted.add(i)
            for topic, n in prob.dropped_nan.items():
                dropped[topic] = dropped.get(topic, 0) + n
            for topic, n in prob.rejected_inputs.items():
                rejected[topic] = rejected.get(topic, 0) + n
        return prob

    design = get_design(options.design)
    noise = options.noise if options.noise is not None else tuning_for(options.design)
    if options.engine == "filterpy":
        from .reference import FilterpyEngine

        engine: Engine = FilterpyEngine(params, design, noise, grid, gains,
                                        exclude=options.exclude)
    else:
        engine = Engine(params, design, noise, grid, gains, exclude=options.exclude)
    filtered: list[ChunkOutput | None] = [None] * n_chunks
    smoothed: list[ChunkOutput | None] = [None] * n_chunks
    # One BLAS thread: numpy and scipy each load their own OpenBLAS, and small matrix
    # work interleaving the two ran many times slower with more threads.
    with _blas_threads().limit(limits=1):
        _run_chunks(engine, chunk_at, n_chunks, options.smoother, filtered, smoothed,
                    progress)
    return ([f for f in filtered if f is not None], [s for s in smoothed if s is not None],
            dropped, engine.gated_count, rejected)


def _consider_sd(reader: LogReader, times: TimeAudit, data: dict[str, ChannelData] | None,
                 grid: Grid, quiet: list[tuple[int, int]], params: ShearerParams,
                 options: EstimateOptions,
                 gains: tuple[float, ...], progress: ProgressFn | None) -> np.ndarray:
    """The consider sd of each force at each step of ``grid`` (n_steps, 8):
    :mod:`estimator.consider`'s sensitivity runs, differenced."""
    items = _consider_items(params, options)
    opts = dataclasses.replace(options, smoother=False, engine="numba", consider=False)

    def forces(p: ShearerParams,
               transform: Callable[[dict[str, dict[str, np.ndarray]]], None] | None
               ) -> np.ndarray:
        outs = _segmented_pass(reader, times, data, grid, quiet, p, opts, gains, transform,
                               None)[0]
        return np.concatenate([o.forces for o in outs])

    base = forces(params, None)
    var = np.zeros_like(base)
    for n, item in enumerate(items):
        moved, transform = perturb(item)
        var += (forces(moved(params), transform) - base) ** 2
        if progress:
            progress(n + 1, len(items))
    sd: np.ndarray = np.sqrt(var)
    return sd


@functools.cache
def _blas_threads() -> ThreadpoolController:
    """The thread controls of the loaded BLAS libraries, found once per process (the scan
    of the loaded libraries costs ~10 ms, a few percent of estimating a minute of log)."""
    return ThreadpoolController()


def _run_chunks(engine: Engine, chunk_at: Callable[[int], Any], n_chunks: int,
                smoother: bool, filtered: list[ChunkOutput | None],
                smoothed: list[ChunkOutput | None], progress: ProgressFn | None) -> None:
    if smoother:
        for c, (f, s) in zip(range(n_chunks - 1, -1, -1),
                             engine.smooth(chunk_at, n_chunks, progress), strict=True):
            filtered[c], smoothed[c] = f, s
    else:
        for i, out in enumerate(engine.filter(chunk_at(i) for i in range(n_chunks))):
            filtered[i] = out
            if progress:
                progress(i + 1, n_chunks)


def _metadata(log: Path, params: ShearerParams, options: EstimateOptions, gains, grid: Grid,  # type: ignore[no-untyped-def]
              damage) -> dict[str, str]:  # type: ignore[no-untyped-def]
    return {
        "schema_version": str(SCHEMA_VERSION),
        "source_log": printable_path(log),
        "source_log_fingerprint": log_fingerprint(log),
        "design": options.design,
        "smoother": str(options.smoother).lower(),
        "engine": options.engine,
        "dt_s": repr(options.dt),
        "t0_ns": str(grid.t0_ns),
        "params_name": params.name,
        "params_format_version": str(params.format_version),
        "params_digest": params.digest,
        "strain_gains": json.dumps({"K_eps_c": gains[0], "K_eps_l": gains[1],
                                    "K_eps_r": gains[2]}),
        "calibration": options.calibration_source,
        "consider": json.dumps(
            [{"name": c.name, "sd": c.sd} for c in _consider_items(params, options)]
            if options.consider else []),
        "damaged": "" if damage is None else str(damage),
    }


UNITS = {**{f: ("N m" if f.startswith("T_") else "N") for f in FORCE_NAMES}}


def _write(outputs: Iterator[ChunkOutput], grid: Grid, parquet_path: Path, mcap_path: Path,
           meta: dict[str, str], overwrite: bool,
           dropouts: list[TimeSpan] | None = None,
           consider: np.ndarray | None = None) -> EstimateResult:
    """Write both outputs, each to a temporary file renamed into place when complete.

    A failure (disk full, ...) leaves neither output under its final name, and no
    temporary file either.
    """
    try:
        return _write_files(outputs, grid, parquet_path, mcap_path, meta, overwrite,
                            dropouts or [], consider)
    except FormatError:  # already says what went wrong (UnwritableOutputError, ...)
        raise
    except OSError as err:
        raise UnwritableOutputError(
            f"{parquet_path.parent}: writing the estimate failed: {err.strerror or err}"
        ) from err


def _write_files(outputs: Iterator[ChunkOutput], grid: Grid, parquet_path: Path,
                 mcap_path: Path, meta: dict[str, str], overwrite: bool,
                 dropouts: list[TimeSpan], consider: np.ndarray | None) -> EstimateResult:
    fields = [pa.field("log_time_ns", pa.int64(), metadata={"unit": "ns since epoch, UTC"})]
    for f in FORCE_NAMES:
        fields.append(pa.field(f, pa.float64(), metadata={"unit": UNITS[f]}))
    for f in FORCE_NAMES:
        fields.append(pa.field(f"sigma_{f}", pa.float64(), metadata={"unit": UNITS[f]}))
    if consider is not None:   # the tolerances' share of sigma_<force> (estimator.consider)
        for f in FORCE_NAMES:
            fields.append(pa.field(f"sigma_consider_{f}", pa.float64(),
                                   metadata={"unit": UNITS[f]}))
    fields += [
        pa.field("theta_dl", pa.float64(), metadata={"unit": "rad, wrapped to [0, 2 pi)"}),
        pa.field("theta_dr", pa.float64(), metadata={"unit": "rad, wrapped to [0, 2 pi)"}),
        pa.field("face_position_m", pa.float64(), metadata={"unit": "m"}),
        pa.field("nis", pa.float64(), metadata={"unit": "1"}),
        pa.field("rows", pa.int16(), metadata={"unit": "measurement rows used"}),
        pa.field("gated", pa.int32(), metadata={"unit": "bitmask of gated channels"}),
        pa.field("gap", pa.bool_(), metadata={"unit": "true: prediction only"}),
        pa.field("dropout", pa.int32(), metadata={
            "unit": "bitmask of channels in a dropout (bit i: metadata dropout_bits[i])"}),
    ]
    bits = {t: i for i, t in enumerate(required_topics())}
    schema = pa.schema(fields, metadata={k.encode(): v.encode() for k, v in meta.items()})
    pq_out = AtomicOutput(parquet_path, overwrite=overwrite)
    gap_steps = 0
    try:
        mw = LogWriter(mcap_path, overwrite=overwrite)
    except BaseException:
        pq_out.discard()
        raise
    try:
        with pq.ParquetWriter(pq_out.file, schema, compression="zstd") as pw:
            ch = mw.add_channel("/estimate/forces", "shearer_msgs/msg/ForceEstimate",
                                frame_id="shearer")
            mw.add_metadata("shearer.estimate", meta)
            for out in outputs:
                t = grid.time_ns(np.arange(out.k0, out.k1))
                gap = out.rows == 0
                gap_steps += int(gap.sum())
                cols: dict[str, Any] = {"log_time_ns": t}
                for j, f in enumerate(FORCE_NAMES):
                    cols[f] = out.forces[:, j]
                for j, f in enumerate(FORCE_NAMES):
                    cols[f"sigma_{f}"] = out.sigma[:, j]
                if consider is not None:
                    for j, f in enumerate(FORCE_NAMES):
                        cols[f"sigma_consider_{f}"] = consider[out.k0:out.k1, j]
                cols["theta_dl"] = np.mod(out.drum_theta[:, 0], 2 * np.pi)
                cols["theta_dr"] = np.mod(out.drum_theta[:, 1], 2 * np.pi)
                cols["face_position_m"] = out.face_m
                cols["nis"] = out.nis
                cols["rows"] = out.rows.astype(np.int16)
                cols["gated"] = out.gated.astype(np.int32)
                cols["gap"] = gap
                cols["dropout"] = mask_steps(dropouts, bits, t)
                pw.write_table(pa.table(cols, schema=schema))
                # ROS 2 field names are lower case: f_nl is F_nl (formats/msg/ForceEstimate)
                mcols = {f.lower(): out.forces[:, j] for j, f in enumerate(FORCE_NAMES)}
                mcols.update({f"sigma_{f.lower()}": out.sigma[:, j]
                              for j, f in enumerate(FORCE_NAMES)})
                mcols["nis"] = out.nis
                mcols["gap"] = gap.astype(np.uint8)
                mw.write_columns(ch, t, mcols)
        # both temporaries complete, then both renamed: the pair is replaced together or
        # not at all (a full disk leaves the previous pair as it was)
        commit_together([pq_out, mw.finish()])
    except BaseException:
        mw.abort()
        pq_out.discard()
        raise
    return EstimateResult(parquet_path, mcap_path, 0, 0.0, 0.0, gap_steps=gap_steps)
