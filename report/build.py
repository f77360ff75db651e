"""`shearer report` as one library call: estimate (or log) in, report directory out.

:func:`make_report` reads the estimate (running ``shearer estimate`` first when given a
log), cuts it into drum revolutions, finds the passes, runs both detectors, computes the
statistics, scores itself when the log carries the simulator's truth, draws the figures
and writes, each to a temporary file renamed into place:

- ``DIR/figures/*.png``, ``DIR/revolutions.parquet`` (per-revolution statistics),
- ``DIR/report.html`` (the human report),
- ``DIR/report.json`` (machine-readable, ``schema_version``), written last.
"""

from __future__ import annotations

import io
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from formats.atomic import (
    AtomicOutput,
    commit_together,
    printable_path,
    remove_directories_if_empty,
    same_file,
    track_directory,
)
from model.params import ShearerParams, load_params
from model.plant import FORCE_NAMES
from model.shaping import get_design

from .detect import EVENT_KINDS, Detections, ReportEvent, detect
from .errors import NoCuttingError, ReportInputError, ReportOutputExistsError, ReportUsageError
from .inputs import Estimate, LogExtras, read_estimate, read_log_extras
from .motion import drum_axis_speed
from .passes import Pass, RevolutionRoles, find_passes, roles_of
from .picks import PickSettings
from .quality import EstimateQuality, estimate_quality
from .revolutions import DRUMS, FORCES_OF, Revolutions, cut_revolutions
from .scoring import face_offset, score
from .seam import SeamSettings, seam_features
from .signature import lacing_picks
from .stats import RevolutionStats, aggregate, face_bins, revolution_stats
from .when import iso, resolve_zone, zone_label
from .where import FaceFrame, origin_from_log, parse_face_origin

__all__ = ["SCHEMA_VERSION", "ReportOptions", "ReportResult", "make_report", "output_paths"]

SCHEMA_VERSION = 1
#: Shield (roof support) pitch when the parameter file gives none [m]: the 1.75 m
#: shield of most longwall faces (2.05 m on the largest).
DEFAULT_SHIELD_PITCH_M = 1.75
ProgressFn = Callable[[float, float], None]
N_ORDERS = 6
MAX_EVENT_FIGURES = 4


@dataclass(frozen=True, slots=True)
class ReportOptions:
    """What `shearer report` does (validated on construction)."""

    out_dir: Path = Path("report")
    log: Path | None = None
    params_path: Path | None = None
    overwrite: bool = False
    face_bin_m: float = 5.0
    figures: bool = True
    fail_on: tuple[str, ...] = ()
    pick: PickSettings = field(default_factory=PickSettings)
    seam: SeamSettings = field(default_factory=SeamSettings)
    #: time zone of the tables, the plots and the JSON's ISO times (``--tz``): an IANA
    #: name, ``UTC``, or None for the machine's local zone
    tz: str | None = None
    #: ``--face-origin``: metres from the maingate or ``shield:N`` at the log's start
    face_origin: str | None = None
    #: add the wall-clock times (``timing_s``) to report.json: the same input then no
    #: longer gives the same bytes
    timings: bool = False
    #: design of the estimate made from a log (the one that carries odd drum orders)
    design: str = "harmonic7-odd"
    #: strain gains (K_eps_c, K_eps_l, K_eps_r) of that estimate; None: nominal
    strain_gains: tuple[float, float, float] | None = None
    calibration_source: str = "nominal"

    def __post_init__(self) -> None:
        try:
            get_design(self.design)
        except ValueError as err:
            raise ReportUsageError(f"--design: {err}") from err
        unknown = [k for k in self.fail_on if k not in EVENT_KINDS]
        if unknown:
            raise ReportUsageError(f"--fail-on: unknown event kind {unknown[0]!r} "
                                   f"(choose from {', '.join(EVENT_KINDS)})")
        if not 0.5 <= self.face_bin_m <= 100.0:
            raise ReportUsageError(f"face bin must lie in [0.5, 100] m, got {self.face_bin_m}")
        resolve_zone(self.tz)


@dataclass(slots=True)
class ReportResult:
    """What :func:`make_report` wrote and found."""

    document: dict[str, Any]
    json_path: Path
    html_path: Path
    figure_paths: list[Path]
    failed_kinds: list[str]
    warnings: list[str]
    wall_s: float
    estimate_wall_s: float = 0.0
    #: the log was damaged: the report covers its readable part (exit code 4)
    damaged: str | None = None
    #: the estimator diverged somewhere in the shift (exit code 5)
    diverged: bool = False


def output_paths(out_dir: Path) -> list[Path]:
    """The files the report writes whatever it finds (figures besides)."""
    return [out_dir / "report.json", out_dir / "report.html", out_dir / "revolutions.parquet",
            out_dir / "events.mcap"]


def _check_outputs(out_dir: Path, overwrite: bool) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise ReportUsageError(f"{out_dir}: exists and is not a directory")
    if overwrite:
        return
    existing = [p for p in output_paths(out_dir) if p.exists()]
    figs = out_dir / "figures"
    if figs.is_dir():
        existing += sorted(figs.glob("*.png"))
    if existing:
        raise ReportOutputExistsError(f"{existing[0]}: already exists (use --force to "
                                      "replace the report)")


def _stage(path: Path, data: bytes, overwrite: bool, staged: list[AtomicOutput]) -> None:
    """Write ``data`` to a temporary file for ``path``; :func:`_commit` renames them all."""
    from formats.errors import OutputExistsError

    try:
        out = AtomicOutput(path, overwrite=overwrite)
    except OutputExistsError as err:
        raise ReportOutputExistsError(f"{path}: already exists (use --force)") from err
    staged.append(out)
    out.file.write(data)


def _report_outputs(input_path: Path, out_dir: Path) -> list[Path]:
    """Every file the report may write or replace: its own, the figures an earlier
    report left (replaced or removed), and the estimate it makes of a log."""
    paths = output_paths(out_dir)
    figs = out_dir / "figures"
    if figs.is_dir():
        paths += sorted(p for pattern in _OUR_FIGURES for p in figs.glob(pattern))
    if input_path.suffix.lower() == ".mcap":
        paths += [out_dir / "estimate.parquet", out_dir / "estimate.mcap"]
    return paths


def _check_paths(input_path: Path, options: ReportOptions) -> list[Path]:
    """Refuse an input among the outputs (exit 2) and an input that is not a regular file
    (exit 3), before any work; the directories the report will create, outermost first."""
    from formats.atomic import check_paths

    inputs = [("input", input_path), ("log", options.log),
              ("parameter file", options.params_path)]
    check_paths(inputs, [])
    for out in _report_outputs(input_path, options.out_dir):
        for what, path in inputs:
            if path is not None and same_file(out, path):
                raise ReportUsageError(f"{path}: the {what} is the report's output {out}; "
                                       "choose another --out-dir (refused also with --force)")
    created = []
    d = options.out_dir
    while not d.exists() and d != d.parent:
        created.append(d)
        d = d.parent
    return created[::-1]


def _estimate_first(log: Path, options: ReportOptions, params: ShearerParams,
                    progress: ProgressFn | None) -> tuple[Path, float, str | None]:
    """Run `shearer estimate` with the options' design (default: odd drum orders, suited
    to detection) and strain gains."""
    from estimator.pipeline import EstimateOptions, estimate_log

    out_dir = options.out_dir
    _make_dir(out_dir)
    est_options = EstimateOptions(design=options.design, strain_gains=options.strain_gains,
                                  calibration_source=options.calibration_source)
    res = estimate_log(log, out_dir / "estimate", params, est_options,
                       overwrite=options.overwrite, progress=progress)
    return res.parquet, res.wall_s, res.damaged


def _carries_order3(design: str | None) -> bool:
    """Whether the estimate's design gives the horizontal forces drum order 3."""
    try:
        orders = get_design(design or "").orders
    except ValueError:
        return False
    return all(3 in orders[FORCE_NAMES.index(f)] for f in ("F_xl", "F_xr"))


def _resolve_log(est: Estimate, given: Path | None, *, explicit: bool = False,
                 warnings: list[str] | None = None) -> Path | None:
    """The log the estimate came from: ``given``, else its ``source_log`` if still there.

    A given log whose content fingerprint is not the one the estimate records is refused
    (its truth and arm angles belong to another shift); a ``source_log`` found on disk
    that no longer matches is not used (a warning says so).
    """
    if given is not None:
        if not given.is_file():
            raise ReportInputError(f"{given}: no such log file")
        if explicit and not _is_source(est, given, warnings):
            raise ReportInputError(
                f"{given}: is not the log {est.path} was estimated from (its size and "
                f"content differ from those of its source_log {est.source_log}); give "
                "that log, or leave --log out")
        return given
    src = est.source_log
    if not src:
        return None
    for cand in (Path(src), est.path.parent / src, est.path.parent / Path(src).name):
        if cand.is_file():
            if _is_source(est, cand, None):
                return cand
            if warnings is not None:
                warnings.append(f"{cand}: not the log {est.path} was estimated from (its "
                                "content changed); the report does not use it")
            return None
    if "\ufffd" in src:
        return _find_by_fingerprint(est)
    return None


#: Most logs next to an estimate whose fingerprints are compared with its source's
#: (2 MiB read of each) when the source's name cannot be written back to bytes.
MAX_FINGERPRINT_CANDIDATES = 50


def _find_by_fingerprint(est: Estimate) -> Path | None:
    """The log next to the estimate with the fingerprint it records: for a source_log
    whose name held bytes that are not UTF-8 (recorded with U+FFFD, so not found by it)."""
    from formats.atomic import log_fingerprint

    recorded = est.metadata.get("source_log_fingerprint")
    if not recorded:
        return None
    candidates = sorted(est.path.parent.glob("*.mcap"))[:MAX_FINGERPRINT_CANDIDATES]
    return next((c for c in candidates if log_fingerprint(c) == recorded), None)


def _is_source(est: Estimate, log: Path, warnings: list[str] | None) -> bool:
    """Whether ``log`` is the estimate's source log, by the fingerprint in its metadata
    (an estimate without one: by the file name, with a warning)."""
    from formats.atomic import log_fingerprint

    recorded = est.metadata.get("source_log_fingerprint")
    if recorded:
        return log_fingerprint(log) == recorded
    src = est.source_log
    if src and Path(src).name != log.name and warnings is not None:
        warnings.append(f"{est.path}: records no fingerprint of its log; {log} may not be "
                        f"its source {src}")
    return True


def _revolutions(est: Estimate, params: ShearerParams,
                 extras: LogExtras | None) -> dict[str, Revolutions]:
    speed = drum_axis_speed(est.t_ns, est.face_m, params,
                            extras.arms if extras is not None else None)
    out: dict[str, Revolutions] = {}
    for drum in DRUMS:
        forces = {q: est.forces[c] for q, c in FORCES_OF[drum].items()}
        forces["v"] = speed[drum]
        theta = est.theta_left if drum == "left" else est.theta_right
        out[drum] = cut_revolutions(est.t_ns, theta, est.face_m, forces, est.gap, drum=drum,
                                    nominal_speed_rad_s=params.drum.speed, n_orders=N_ORDERS)
    return out


#: Units of revolutions.parquet's columns (each field's ``unit`` metadata); the drum
#: order columns take their force's unit (amplitude) or rad (phase).
REVOLUTION_UNITS = {
    "drum": "left or right", "revolution": "index within the drum", "t_start_ns":
    "ns since epoch, UTC", "t_end_ns": "ns since epoch, UTC", "face_position_m":
    "m, odometry from the log's start", "maingate_distance_m": "m from the maingate",
    "shield": "shield number from the maingate", "pass": "pass index from 0",
    "direction": "+1 away from the maingate, -1 towards it", "leading": "true: leading drum",
    "cutting": "true: cutting revolution", "full_web": "true: cuts the full web",
    "drum_speed_rad_s": "rad/s", "haulage_speed_m_s": "m/s", "power_w": "W",
    "specific_energy_j_m3": "J/m^3", "imbalance_share": "share of the web (1/16: a vane pick)",
    "imbalance_angle_rad": "rad from the drum's reference pick, [0, 2 pi)",
    "out_of_seam_score": "baseline scale units",
}


def _unit_of(name: str) -> str:
    if name in REVOLUTION_UNITS:
        return REVOLUTION_UNITS[name]
    if name.endswith("_phase_rad"):
        return "rad"
    return "N m" if name.startswith("T_c") else "N"


def _revolution_table(revs: dict[str, Revolutions], roles: dict[str, RevolutionRoles],
                      rstats: dict[str, RevolutionStats], det: Detections,
                      frame: FaceFrame, metadata: dict[str, str]) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = []
    for d, r in revs.items():
        ro = roles[d]
        mg = r.face_m + frame.origin_m if frame.known else np.full(r.n, np.nan)
        shield = (np.clip(np.floor(mg / frame.shield_pitch_m) + 1, 1, frame.shields)
                  if frame.known else np.zeros(r.n))
        cols: dict[str, Any] = {
            "drum": np.full(r.n, d), "revolution": np.arange(r.n),
            "t_start_ns": r.t_start_ns, "t_end_ns": r.t_end_ns, "face_position_m": r.face_m,
            "maingate_distance_m": mg,
            "shield": pa.array(np.where(np.isfinite(shield), shield, 0).astype(np.int32),
                               mask=~np.isfinite(mg)),
            "pass": ro.pass_index, "direction": ro.direction, "leading": ro.leading,
            "cutting": ro.cutting, "full_web": ro.full_web,
            "drum_speed_rad_s": r.speed_rad_s, "haulage_speed_m_s": r.haul_m_s,
        }
        for q in ("F_n", "F_x", "F_y", "T_c"):
            cols[f"{q}_mean"] = r.mean[q]
            cols[f"{q}_rms"] = r.rms[q]
            cols[f"{q}_peak"] = r.peak[q]
        for q in ("F_x", "F_y", "T_c"):
            for k in range(1, N_ORDERS + 1):
                cols[f"{q}_order{k}_amplitude"] = np.abs(r.coef[q][:, k])
                cols[f"{q}_order{k}_phase_rad"] = np.angle(r.coef[q][:, k])
        cols["power_w"] = rstats[d].power_w
        cols["specific_energy_j_m3"] = rstats[d].specific_energy_j_m3
        z = det.imbalance[d]
        cols["imbalance_share"] = np.abs(z)
        cols["imbalance_angle_rad"] = np.mod(np.angle(z), 2 * np.pi)
        cols["out_of_seam_score"] = det.seam_score[d]
        tables.append(pa.table(cols))
    table = pa.concat_tables(tables)
    fields = [f.with_metadata({"unit": _unit_of(f.name)}) for f in table.schema]
    table = table.cast(pa.schema(fields, metadata={k.encode(): v.encode()
                                                   for k, v in metadata.items()}))
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    return buf.getvalue()


def make_report(input_path: Path, options: ReportOptions, *,
                progress: ProgressFn | None = None) -> ReportResult:
    """Write the report of a shift into ``options.out_dir``.

    Parameters
    ----------
    input_path : Path
        ``shearer estimate`` output (``PREFIX.parquet``) or a shift log (``.mcap``, then
        the estimate is made first, into ``DIR/estimate.parquet`` and ``.mcap``).
    options : ReportOptions
    progress : callable, optional
        ``progress(done, total)`` while the estimate is made (log input only).

    Raises
    ------
    ReportError
        Bad input (exit 3), outputs that exist without ``overwrite`` or a bad option
        (exit 2). Errors of :mod:`formats` and :mod:`estimator` when estimating first.
    """
    started = time.perf_counter()
    _check_outputs(options.out_dir, options.overwrite)
    created = _check_paths(input_path, options)
    for d in created:
        track_directory(d)   # removed if empty when a signal stops the report
    try:
        return _make_report(input_path, options, started, progress)
    except BaseException:
        # a failed report leaves no directory it created behind, unless it holds files
        remove_directories_if_empty([*created, options.out_dir / "figures"]
                                    if created else [])
        raise


def _make_dir(path: Path) -> None:
    path.mkdir(parents=True, exist_ok=True)


def _make_report(input_path: Path, options: ReportOptions, started: float,
                 progress: ProgressFn | None) -> ReportResult:
    warnings: list[str] = []
    out_dir = options.out_dir
    params = load_params(options.params_path)
    if options.face_origin is not None:  # a bad --face-origin fails before any estimating
        parse_face_origin(options.face_origin, *_shield_geometry(params))
    est_wall = 0.0
    damaged: str | None = None
    log_path: Path | None = options.log
    if input_path.suffix.lower() == ".mcap":
        if not input_path.is_file():
            raise ReportInputError(f"{input_path}: no such log file")
        parquet, est_wall, damaged = _estimate_first(input_path, options, params, progress)
        log_path = input_path
    else:
        parquet = input_path
    t_read = time.perf_counter()
    est = read_estimate(parquet)
    if est.n < 100:
        raise NoCuttingError(f"{parquet}: only {est.n} estimator steps; nothing to report")
    quality = estimate_quality(est.metadata, est.t_ns, est.gap, str(log_path or parquet))
    damaged = damaged or quality.damaged
    if damaged:
        warnings.append(f"{log_path or parquet}: damaged ({damaged.splitlines()[0]}); the "
                        "report covers the readable part")
    warnings.extend(quality.warnings)
    digest = est.metadata.get("params_digest")
    if digest and params.digest and digest != params.digest:
        warnings.append(f"{parquet}: estimated with parameters {digest}, reporting with "
                        f"{params.digest} ({params.source})")
    if est.metadata.get("design") and "odd" not in est.metadata["design"]:
        warnings.append(f"{parquet}: design {est.metadata['design']} has no odd drum orders; "
                        "a lost pick shows only in part (estimate with harmonic7-odd)")
    log_path = _resolve_log(est, log_path, explicit=options.log is not None
                            and input_path.suffix.lower() != ".mcap", warnings=warnings)
    extras = read_log_extras(log_path) if log_path is not None else None
    if extras is None:
        warnings.append("no log found: the drum axes' motion comes from the odometry alone "
                        "and the report does not score itself")
    elif extras.arms is None:
        warnings.append(f"{log_path}: no arm angles or pitch; drum axis motion from odometry")

    frame = _face_frame(params, extras, options.face_origin)
    tz = resolve_zone(options.tz)

    revs = _revolutions(est, params, extras)
    passes = find_passes(est.t_ns, est.face_m, params)
    roles = {d: roles_of(revs[d], passes, params) for d in DRUMS}
    if not any(roles[d].cutting.any() for d in DRUMS):
        raise NoCuttingError(f"{parquet}: no drum revolution while cutting (drums at speed, "
                             "machine moving, loaded); nothing to report")
    feats = {d: seam_features(revs[d], roles[d], params) for d in DRUMS}
    det = detect(revs, roles, feats, params, lacing_picks(params),
                 pick_settings=options.pick, seam_settings=options.seam,
                 order3=_carries_order3(est.metadata.get("design")))
    rstats = {d: revolution_stats(revs[d], roles[d], params) for d in DRUMS}
    stats = aggregate(revs, roles, rstats, passes, N_ORDERS)
    bins = face_bins(revs, roles, rstats, options.face_bin_m)
    events_json = [_placed(e.to_json(), frame, tz) for e in det.events]
    for p in stats["passes"]:
        _placed(p, frame, tz)
    for b in bins:
        b["maingate_from_m"] = (round(frame.from_maingate(b["face_from_m"]), 3)
                                if frame.known else None)
        b["maingate_to_m"] = (round(frame.from_maingate(b["face_to_m"]), 3)
                              if frame.known else None)
    scored: dict[str, Any] | None = None
    if extras is not None and extras.truth_events is not None:
        offset = face_offset(extras.truth_events, est.t_ns, est.face_m)
        cut_t = {d: revs[d].t_mid_ns[roles[d].cutting] for d in DRUMS}
        scored = score(det.events, extras.truth_events, offset_m=offset,
                       end_ns=int(est.t_ns[-1]), cutting_times=cut_t)
    failed = sorted({e.kind for e in det.events if e.kind in options.fail_on})
    doc: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "generator": "shearer report",
        "input": {
            "estimate": printable_path(parquet),
            "log": None if log_path is None else printable_path(log_path),
            "design": est.metadata.get("design"), "params_name": params.name,
            "params_digest": params.digest, "start_time_ns": int(est.t_ns[0]),
            "end_time_ns": int(est.t_ns[-1]),
            "time_zone": zone_label(tz), "start_time": iso(int(est.t_ns[0]), tz),
            "end_time": iso(int(est.t_ns[-1]), tz),
            "duration_s": round((int(est.t_ns[-1]) - int(est.t_ns[0])) * 1e-9, 3),
            "scenario": extras.scenario if extras is not None else {},
            "face_frame": frame.to_json(),
        },
        "summary": _summary(det.events, passes, failed, options.fail_on),
        "events": events_json,
        "detector": {
            "pick_failure": {**_asdict(options.pick),
                             "imbalance_sigma": {d: round(s, 5) for d, s in
                                                 det.imbalance_sigma.items()}},
            "out_of_seam": _asdict(options.seam),
        },
        "statistics": {**stats, "face_bins": bins, "face_bin_m": options.face_bin_m},
        "score": scored,
        "estimate_quality": quality.document,
        "warnings": [printable_path(w) for w in warnings],
    }
    t_fig = time.perf_counter()
    figure_files: list[tuple[str, bytes, str]] = []
    if options.figures:
        figure_files = _figures(est, revs, roles, rstats, passes, det, options, quality,
                                frame, tz)
    _make_dir(out_dir)
    paths: list[Path] = []
    if figure_files:
        (out_dir / "figures").mkdir(exist_ok=True)
    # events.mcap first (its own temporary, renamed when complete); then every other file
    # to a temporary, all renamed together: a failure (disk full) leaves the previous
    # report whole
    from .events_mcap import write_events_mcap

    write_events_mcap(out_dir / "events.mcap", doc, est.t_ns, _force_columns(est),
                      overwrite=options.overwrite)
    staged: list[AtomicOutput] = []
    try:
        for name, png, _ in figure_files:
            p = out_dir / "figures" / name
            _stage(p, png, options.overwrite, staged)
            paths.append(p)
        _stage(out_dir / "revolutions.parquet",
               _revolution_table(revs, roles, rstats, det, frame, _parquet_metadata(doc)),
               options.overwrite, staged)
        if options.timings:
            doc["timing_s"] = {"estimate": round(est_wall, 2),
                               "analysis": round(t_fig - t_read, 2),
                               "figures": round(time.perf_counter() - t_fig, 2)}
        from .document import render_html

        page = render_html(doc, figure_files)
        _stage(out_dir / "report.html", page.encode("utf-8"), options.overwrite, staged)
        if options.timings:
            doc["timing_s"]["total"] = round(time.perf_counter() - started, 2)
        _stage(out_dir / "report.json", report_json(doc).encode("utf-8"), options.overwrite,
               staged)
        commit_together(staged)
    except BaseException:
        for out in staged:
            out.discard()
        raise
    _remove_stale(out_dir / "figures", {n for n, _, _ in figure_files})
    return ReportResult(doc, out_dir / "report.json", out_dir / "report.html", paths, failed,
                        warnings, time.perf_counter() - started, est_wall, damaged,
                        quality.diverged)


_OUR_FIGURES = ("timeline.png", "face.png", "evidence.png", "angle.png", "angle_pick*.png",
                "spectrum_pick*.png")


def _remove_stale(figs: Path, keep: set[str]) -> None:
    """With --force: figures of an earlier report that this one does not draw."""
    if not figs.is_dir():
        return
    for pattern in _OUR_FIGURES:
        for p in figs.glob(pattern):
            if p.name not in keep:
                p.unlink(missing_ok=True)


def _force_columns(est: Estimate) -> dict[str, Any]:
    """The estimate's forces and, where it has them, their sigmas, ``nis`` and ``gap``."""
    import pyarrow.parquet as pq

    cols: dict[str, Any] = dict(est.forces)
    cols["gap"] = est.gap.astype(float)
    try:
        names = set(pq.ParquetFile(est.path).schema_arrow.names)
        extra = [c for c in (*(f"sigma_{f}" for f in FORCE_NAMES), "nis") if c in names]
        if extra:
            table = pq.read_table(est.path, columns=extra)
            for c in extra:
                cols[c] = np.asarray(table.column(c).to_numpy(zero_copy_only=False),
                                     dtype=float)
    except (OSError, ValueError):
        pass  # the forces alone: the sigmas stay NaN in events.mcap
    return cols


def report_json(doc: dict[str, Any]) -> str:
    """report.json's text: the same document gives the same bytes (no NaN: null)."""
    return json.dumps(doc, indent=1, allow_nan=False, default=_json_default)


def _shield_geometry(params: ShearerParams) -> tuple[float, int]:
    """The face's shield pitch [m] and shield count (the parameter file's [seam])."""
    pitch = float(getattr(params.seam, "shield_pitch", DEFAULT_SHIELD_PITCH_M))
    count = getattr(params.seam, "shields", None)
    if count is None:
        count = max(1, round(params.seam.face_length / pitch))
    return pitch, int(count)


def _face_frame(params: ShearerParams, extras: LogExtras | None,
                given: str | None) -> FaceFrame:
    """Where odometry zero lies from the maingate: --face-origin, the log, or unknown."""
    pitch, count = _shield_geometry(params)
    if given is not None:
        return FaceFrame(parse_face_origin(given, pitch, count), "option", pitch, count,
                         given.strip())
    if extras is not None and extras.maingate is not None and extras.odometry is not None:
        origin = origin_from_log(extras.odometry[0], extras.odometry[1], extras.maingate[0],
                                 extras.maingate[1])
        if origin is not None:
            return FaceFrame(origin, "log", pitch, count)
    return FaceFrame(0.0, "none", pitch, count)


def _placed(item: dict[str, Any], frame: FaceFrame, tz: Any) -> dict[str, Any]:
    """Add to an event or a pass its ISO times and its place from the maingate (in place).

    ``*_time_ns`` (UTC) and ``face_*_m`` (odometry) stay; ``*_time`` is the same instant
    in the report's zone, ``maingate_*_m`` and ``shield_*`` the place as the mine names
    it (null when the log's origin is unknown).
    """
    for key in ("start", "end", "detected"):
        if f"{key}_time_ns" in item:
            item[f"{key}_time"] = iso(item[f"{key}_time_ns"], tz)
    for key in ("start", "end"):
        odo = item.get(f"face_{key}_m")
        if odo is None or not frame.known:
            item[f"maingate_{key}_m"] = item[f"shield_{key}"] = None
            continue
        item[f"maingate_{key}_m"] = round(frame.from_maingate(float(odo)), 3)
        item[f"shield_{key}"] = frame.shield(float(odo))
    return item


def _parquet_metadata(doc: dict[str, Any]) -> dict[str, str]:
    """revolutions.parquet's file metadata, like the estimate's: what it came from."""
    inp = doc["input"]
    frame = inp["face_frame"]
    return {
        "schema_version": str(SCHEMA_VERSION), "generator": "shearer report",
        "source_estimate": str(inp["estimate"]), "source_log": str(inp["log"] or ""),
        "design": str(inp["design"] or ""), "params_name": str(inp["params_name"]),
        "params_digest": str(inp["params_digest"] or ""),
        "start_time_ns": str(inp["start_time_ns"]), "time_zone": str(inp["time_zone"]),
        "face_origin_m": str(frame["origin_m"]), "face_origin_source": str(frame["source"]),
        "shield_pitch_m": str(frame["shield_pitch_m"]), "shields": str(frame["shields"]),
    }


def _json_default(x: Any) -> Any:
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def _asdict(obj: Any) -> dict[str, Any]:
    import dataclasses

    return {k: (list(v) if isinstance(v, tuple) else v)
            for k, v in dataclasses.asdict(obj).items()}


def _summary(events: list[ReportEvent], passes: list[Pass], failed: list[str],
             fail_on: tuple[str, ...]) -> dict[str, Any]:
    counts = {k: sum(1 for e in events if e.kind == k) for k in EVENT_KINDS}
    if not events:
        verdict = "No pick failure and no out-of-seam cutting found."
    else:
        bits = []
        if counts["pick_failure"]:
            n = counts["pick_failure"]
            bits.append(f"{n} lost pick{'s' if n > 1 else ''}")
        if counts["out_of_seam"]:
            n = counts["out_of_seam"]
            bits.append(f"{n} out-of-seam episode{'s' if n > 1 else ''}")
        verdict = "Found " + " and ".join(bits) + "."
    return {"verdict": verdict, "events": counts, "passes": len(passes),
            "fail_on": list(fail_on), "failed": failed}


def _figures(est: Estimate, revs: dict[str, Revolutions], roles: dict[str, RevolutionRoles],
             rstats: dict[str, RevolutionStats], passes: list[Pass], det: Detections,
             options: ReportOptions, quality: EstimateQuality | None = None,
             frame: FaceFrame | None = None, tz: Any = None) -> list[tuple[str, bytes, str]]:
    from . import figures as fg

    out: list[tuple[str, bytes, str]] = []
    out.append(("timeline.png", fg.timeline_figure(est.t_ns, est.face_m, passes, det.events,
                                                 [] if quality is None else quality.windows,
                                                 frame, tz),
                "Shift timeline: face position with the passes (shaded by leading drum) and "
                "the events of each drum."))
    out.append(("face.png", fg.face_figure(revs, roles, rstats, passes, det.events, frame),
                "Torque, vertical force and specific energy along the face, per pass and drum; "
                "shaded: out-of-seam episodes (brown roof, green floor); purple lines: lost "
                "picks."))
    out.append(("evidence.png", fg.evidence_figure(revs, det, options.seam.on_score, tz),
                "What the detectors saw: each drum's pick imbalance (a lost vane pick adds "
                "6.25 % of the web) and its out-of-seam score with the threshold."))
    picks = [e for e in det.events if e.kind == "pick_failure"][:MAX_EVENT_FIGURES]
    for i, e in enumerate(picks):
        out.append((f"angle_pick{i + 1}.png",
                    fg.angle_figure(est, revs[e.drum], roles[e.drum], e),
                    f"Forces of the {e.drum} drum against drum angle before and after lost pick "
                    f"{e.extra['pick_index']}: single revolutions, healthy average, average "
                    "after the loss."))
        out.append((f"spectrum_pick{i + 1}.png",
                    fg.spectrum_figure(revs[e.drum], roles[e.drum], e),
                    f"Drum-order spectrum of the {e.drum} drum before and after lost pick "
                    f"{e.extra['pick_index']}: the odd orders appear."))
    if not picks:
        seam = [e for e in det.events if e.kind == "out_of_seam"][:1]
        drum = seam[0].drum if seam else max(DRUMS, key=lambda d: int(roles[d].cutting.sum()))
        ev = seam[0] if seam else None
        n = fg.angle_revolutions(revs[drum], roles[drum], ev)
        if n < fg.MIN_ANGLE_REVS:
            caption = (f"Forces of the {drum} drum against drum angle: not drawn, only {n} "
                       "steady revolutions.")
        else:
            what = ("in coal before the out-of-seam episode" if ev is not None
                    else "of steady cutting")
            caption = (f"Forces of the {drum} drum against drum angle over {n} revolutions "
                       f"{what} and their synchronous average"
                       + (", and the average during the episode." if ev is not None else "."))
        out.append(("angle.png", fg.angle_figure(est, revs[drum], roles[drum], ev), caption))
    return out
