"""`shearer batch`: one report per log over many logs, resumable, in-process or on Dask.

:func:`run_batch` is the library entry point. It

1. finds the logs (:func:`find_logs`: files, directories searched for ``*.mcap``, globs),
2. gives each its own subdirectory of the batch directory and its *fingerprint*
   (:func:`fingerprint_key`: the log's content digest, the parameters, the calibration,
   the design, the report's schema and the tool's version),
3. skips every log whose ``manifest.json`` (written last, atomically: the "done" marker)
   holds the same fingerprint and lists outputs that are all still there,
4. runs :func:`run_log` for the others, one after the other in this process, or as Dask
   tasks (a :class:`distributed.LocalCluster` of worker processes, or a running scheduler);
   a task gets the log's path, never its bytes, and writes its outputs itself,
5. writes the set's tables and trend page (:mod:`report.trend`) and ``batch.json``.

One log's failure is its outcome, not the batch's: each ends ``done``, ``skipped``,
``damaged``, ``diverged`` or ``failed`` (with its one-line error and exit code).
docs/batch.md says how skipping is decided and recorded.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import hashlib
import json
import os
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from .build import SCHEMA_VERSION, ReportOptions, make_report
from .errors import ReportError, ReportInputError, ReportUsageError

__all__ = [
    "BATCH_SCHEMA_VERSION",
    "MANIFEST",
    "OUTCOMES",
    "BatchOptions",
    "BatchResult",
    "LogOutcome",
    "LogTask",
    "exit_code_of",
    "find_logs",
    "fingerprint_key",
    "log_digest",
    "plan_batch",
    "run_batch",
    "run_log",
]

BATCH_SCHEMA_VERSION = 1
MANIFEST_VERSION = 1
#: The "done" marker of a log's subdirectory, written last.
MANIFEST = "manifest.json"
#: Every outcome a log can have, from best to worst.
OUTCOMES = ("done", "skipped", "damaged", "diverged", "failed")
#: Bytes hashed at each end of a log [B]: the head holds the header, schemas, channels
#: and the first chunks; the tail the last chunk, the summary and the footer.
EDGE_BYTES = 1 << 20
#: Largest summary section hashed besides the edges [B]: a shearer log's summary (chunk
#: indexes, statistics) is tens of kB per hour; anything larger is read only in part.
SUMMARY_MAX_BYTES = 64 << 20
_FOOTER_BYTES = 8 + 1 + 8 + 20   # magic, opcode, length, footer body (MCAP spec)
_MCAP_MAGIC = b"\x89MCAP0\r\n"

ProgressFn = Callable[[int, int], None]


class BatchInputError(ReportInputError):
    """No log found in what the batch was given (exit code 3)."""


def tool_version() -> str:
    """The installed `shearer` version (part of every fingerprint)."""
    try:
        return metadata.version("shearer")
    except metadata.PackageNotFoundError:
        return "0+unknown"


@dataclass(frozen=True, slots=True)
class BatchOptions:
    """What `shearer batch` does with every log (validated on construction)."""

    out_dir: Path
    params_path: Path | None = None
    #: the calibration file, hashed into the fingerprint (its gains below)
    calibration_path: Path | None = None
    strain_gains: tuple[float, float, float] | None = None
    design: str = "harmonic7-odd"
    fail_on: tuple[str, ...] = ()
    force: bool = False
    figures: bool = True

    def __post_init__(self) -> None:
        # ReportOptions validates the design and the event kinds with its own messages.
        ReportOptions(design=self.design, fail_on=self.fail_on)
        if (self.calibration_path is None) != (self.strain_gains is None):
            raise ReportUsageError("a calibration needs both its file and its gains")


@dataclass(frozen=True, slots=True)
class LogTask:
    """One log's work, as shipped to a worker: paths and options, never the log's bytes."""

    log: Path
    name: str
    out_dir: Path
    fingerprint: str
    key: dict[str, str]
    params_path: Path | None
    strain_gains: tuple[float, float, float] | None
    calibration_source: str
    design: str
    fail_on: tuple[str, ...]
    figures: bool

    @property
    def log_dir(self) -> Path:
        return self.out_dir / self.name


@dataclass(slots=True)
class LogOutcome:
    """How one log ended: ``outcome`` in :data:`OUTCOMES`, its exit code (README table)."""

    log: str
    name: str
    outcome: str
    code: int
    error: str | None = None
    #: for ``skipped``: the outcome recorded when the outputs were made
    previous: str | None = None
    warnings: list[str] = field(default_factory=list)
    events: dict[str, int] = field(default_factory=dict)
    failed_kinds: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    fingerprint: str = ""

    def to_json(self) -> dict[str, Any]:
        return {"log": self.log, "name": self.name, "outcome": self.outcome,
                "code": self.code, "error": self.error, "previous": self.previous,
                "events": self.events, "failed_kinds": self.failed_kinds,
                "warnings": self.warnings, "wall_s": round(self.wall_s, 2),
                "fingerprint": self.fingerprint}


@dataclass(slots=True)
class BatchResult:
    """What :func:`run_batch` did."""

    outcomes: list[LogOutcome]
    json_path: Path
    document: dict[str, Any]
    code: int
    warnings: list[str]
    wall_s: float


# -- finding the logs -------------------------------------------------------------------


def find_logs(inputs: Sequence[str | os.PathLike[str]], *,
              exclude: Path | None = None) -> tuple[list[Path], list[str]]:
    """The logs named by ``inputs`` (in order, each once) and a warning per empty input.

    A file is taken as it is (the reader decides whether it is a log); a directory is
    searched recursively for ``*.mcap`` (hidden directories and ``exclude``, the batch's
    own output directory, left out); anything else is a glob pattern. A name that is
    neither an existing path nor a pattern is kept, to fail as that log's outcome.
    """
    found: list[Path] = []
    warnings: list[str] = []
    skip = exclude.resolve() if exclude is not None else None

    def inside_skip(p: Path) -> bool:
        return skip is not None and (p == skip or skip in p.parents)

    for item in inputs:
        text = os.fspath(item)
        p = Path(text)
        if p.is_dir():
            hits = [q for q in sorted(p.rglob("*.mcap"))
                    if q.is_file() and not inside_skip(q.resolve())
                    and not any(part.startswith(".") for part in q.relative_to(p).parts)]
            if not hits:
                warnings.append(f"{p}: no *.mcap file in this directory")
            found.extend(hits)
        elif p.exists() or p.is_symlink():
            found.append(p)
        elif glob.has_magic(text):
            hits = [Path(h) for h in sorted(glob.glob(text, recursive=True))]
            hits = [h for h in hits if h.is_file() and not inside_skip(h.resolve())]
            if not hits:
                warnings.append(f"{text}: matches no file")
            found.extend(hits)
        else:
            found.append(p)
    seen: set[Path] = set()
    unique: list[Path] = []
    for p in found:
        r = p.resolve()
        if r not in seen:
            seen.add(r)
            unique.append(r)
    return unique, warnings


def _names(logs: list[Path]) -> list[str]:
    """Each log's subdirectory: its stem, plus a digest of its path where stems clash."""
    stems = [p.name.removesuffix(".mcap") or p.name for p in logs]
    counts: dict[str, int] = {}
    for s in stems:
        counts[s] = counts.get(s, 0) + 1
    return [s if counts[s] == 1 and not s.startswith(".")
            else f"{s.lstrip('.')}-{hashlib.sha256(str(p).encode()).hexdigest()[:8]}"
            for s, p in zip(stems, logs, strict=True)]


# -- fingerprints -----------------------------------------------------------------------


def log_digest(path: Path) -> str:
    """SHA-256 of a log's size, its first and last MiB and its MCAP summary section.

    What a log's content is for the batch (docs/batch.md): reading 2 MiB and the summary
    decides a rerun over hundreds of multi-GB logs in milliseconds each, where a full hash
    reads every byte again (about 3 s per 4 GB from the page cache, minutes from network
    storage). A recorded log is written once; a truncated, recovered or re-recorded one
    differs in size, in its ends or in its summary (chunk offsets, sizes, times, message
    counts). Raises OSError when the file cannot be read.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        h.update(struct.pack("<Q", size))
        h.update(f.read(EDGE_BYTES))
        if size > EDGE_BYTES:
            f.seek(max(EDGE_BYTES, size - EDGE_BYTES))
            h.update(f.read(EDGE_BYTES))
        summary_start = 0
        if size >= len(_MCAP_MAGIC) + _FOOTER_BYTES:
            f.seek(size - _FOOTER_BYTES)
            tail = f.read(_FOOTER_BYTES)
            if tail[0] == 0x02 and tail[-8:] == _MCAP_MAGIC:
                summary_start = struct.unpack_from("<Q", tail, 9)[0]
        if 0 < summary_start < size - 2 * EDGE_BYTES:
            f.seek(summary_start)
            h.update(f.read(min(size - EDGE_BYTES - summary_start, SUMMARY_MAX_BYTES)))
    return h.hexdigest()


def _file_digest(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def fingerprint_key(log: Path, options: BatchOptions, params_digest: str) -> dict[str, str]:
    """Everything a log's outputs depend on, by content (the manifest records it)."""
    return {
        "log_sha256": log_digest(log),
        "params_digest": params_digest,
        "calibration_sha256": ("nominal" if options.calibration_path is None
                               else _file_digest(options.calibration_path)),
        "design": options.design,
        "figures": str(options.figures),
        "report_schema": str(SCHEMA_VERSION),
        "shearer_version": tool_version(),
    }


def _fingerprint(key: dict[str, str]) -> str:
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


# -- one log ----------------------------------------------------------------------------


def exit_code_of(err: BaseException) -> int:
    """The documented exit code (README table) of an error met on one log."""
    from estimator import errors as est
    from formats import errors as fmt
    from model.errors import ModelError

    if isinstance(err, ReportError):
        return int(err.exit_code)
    if isinstance(err, fmt.OutputExistsError | fmt.UnwritableOutputError
                  | fmt.WriterUsageError):
        return 2
    if isinstance(err, fmt.DamagedLogError | est.DamagedInputError):
        return 4
    if isinstance(err, est.DivergedError):
        return 5
    if isinstance(err, fmt.FormatError | est.EstimatorError | ModelError):
        return 3
    if isinstance(err, OSError):
        writing = err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG)
        return 2 if writing else 3
    return 3


def _one_line(err: BaseException) -> str:
    """The error's first line; an operating-system error as ``file: reason``, and one that
    is none of the library's prefixed with its type (a defect, to be reported)."""
    from estimator.errors import EstimatorError
    from formats.errors import FormatError
    from model.errors import ModelError

    text = str(err).splitlines()[0] if str(err) else ""
    if isinstance(err, ReportError | FormatError | EstimatorError | ModelError) and text:
        return text
    if isinstance(err, OSError):
        return f"{err.filename}: {err.strerror}" if err.filename else str(err.strerror or err)
    return f"{type(err).__name__}: {text}"


def _outcome_of_code(code: int) -> str:
    return {4: "damaged", 5: "diverged"}.get(code, "failed")


def _write_atomic(path: Path, data: bytes) -> None:
    from formats.atomic import write_atomic

    write_atomic(path, data)


def _clear_unfinished(log_dir: Path) -> None:
    """Before a log is redone: its done marker first, then temporary files a killed run
    left (``.NAME.*.partial``, :class:`formats.atomic.AtomicOutput`)."""
    (log_dir / MANIFEST).unlink(missing_ok=True)
    for sub in (log_dir, log_dir / "figures"):
        if sub.is_dir():
            for p in sub.glob(".*.partial"):
                with contextlib.suppress(OSError):
                    p.unlink()


def _outputs(log_dir: Path) -> dict[str, dict[str, Any]]:
    files = [p for p in sorted(log_dir.rglob("*"))
             if p.is_file() and p.name != MANIFEST and not p.name.startswith(".")]
    return {str(p.relative_to(log_dir)): {"size": p.stat().st_size, "sha256": _file_digest(p)}
            for p in files}


def run_log(task: LogTask) -> LogOutcome:
    """Make one log's report (with its estimate) in ``task.log_dir``, then its manifest.

    Runs where the task is sent (this process or a Dask worker). Every file is written to
    a temporary name and renamed into place, the manifest last: a run killed at any moment
    leaves whole files and no manifest, so the log is redone. Never raises for what a log
    does; the error is the outcome.
    """
    started = time.perf_counter()
    log_dir = task.log_dir
    log, name, fp = str(task.log), task.name, task.fingerprint
    try:
        log_dir.mkdir(parents=True, exist_ok=True)
        _clear_unfinished(log_dir)
        options = ReportOptions(out_dir=log_dir, params_path=task.params_path,
                                overwrite=True, figures=task.figures, fail_on=task.fail_on,
                                design=task.design, strain_gains=task.strain_gains,
                                calibration_source=task.calibration_source)
        result = make_report(task.log, options)
    except Exception as err:  # a log's failure is its outcome
        code = exit_code_of(err)
        return LogOutcome(log, name, _outcome_of_code(code), code, error=_one_line(err),
                          wall_s=time.perf_counter() - started, fingerprint=fp)
    outcome, code = "done", 0
    if result.diverged:
        outcome, code = "diverged", 5
    elif result.damaged:
        outcome, code = "damaged", 4
    events = dict(result.document["summary"]["events"])
    manifest = {
        "manifest_version": MANIFEST_VERSION,
        "generator": "shearer batch",
        "log": str(task.log),
        "fingerprint": task.fingerprint,
        "key": task.key,
        "outcome": outcome,
        "code": code,
        "events": events,
        "failed_kinds": result.failed_kinds,
        "warnings": result.warnings,
        "outputs": _outputs(log_dir),
    }
    try:
        _write_atomic(log_dir / MANIFEST, json.dumps(manifest, indent=1).encode())
    except Exception as err:
        code = exit_code_of(err)
        return LogOutcome(log, name, "failed", code, error=_one_line(err),
                          wall_s=time.perf_counter() - started, fingerprint=fp)
    return LogOutcome(log, name, outcome, code, warnings=result.warnings, events=events,
                      failed_kinds=result.failed_kinds, wall_s=time.perf_counter() - started,
                      fingerprint=fp)


def read_manifest(log_dir: Path) -> dict[str, Any] | None:
    """The log directory's manifest, or None when missing or unreadable."""
    try:
        doc = json.loads((log_dir / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _still_done(task: LogTask) -> LogOutcome | None:
    """The skipped outcome when the manifest says these outputs were made from this very
    fingerprint and every output it lists is there at its recorded size."""
    doc = read_manifest(task.log_dir)
    if doc is None or doc.get("manifest_version") != MANIFEST_VERSION \
            or doc.get("fingerprint") != task.fingerprint:
        return None
    outputs = doc.get("outputs")
    if not isinstance(outputs, dict) or "report.json" not in outputs:
        return None
    for rel, info in outputs.items():
        p = task.log_dir / rel
        try:
            if p.stat().st_size != int(info["size"]):
                return None
        except (OSError, KeyError, TypeError, ValueError):
            return None
    previous = str(doc.get("outcome", "done"))
    events = {str(k): int(v) for k, v in dict(doc.get("events", {})).items()}
    failed = sorted({k for k, n in events.items() if n and k in task.fail_on})
    return LogOutcome(str(task.log), task.name, "skipped", int(doc.get("code", 0)),
                      previous=previous, warnings=list(doc.get("warnings", [])),
                      events=events, failed_kinds=failed, fingerprint=task.fingerprint)


# -- the batch --------------------------------------------------------------------------


def plan_batch(logs: list[Path], options: BatchOptions
               ) -> tuple[list[LogTask], list[LogOutcome], list[LogOutcome]]:
    """Tasks to run, logs skipped (same fingerprint, outputs there), logs failed already
    (unreadable: no fingerprint)."""
    from model.params import load_params

    params = load_params(options.params_path)
    out_dir = options.out_dir.resolve()
    # absolute: a worker need not share this process's working directory
    params_path = None if options.params_path is None else options.params_path.resolve()
    cal_source = "nominal" if options.calibration_path is None else str(options.calibration_path)
    tasks: list[LogTask] = []
    skipped: list[LogOutcome] = []
    failed: list[LogOutcome] = []
    for log, name in zip(logs, _names(logs), strict=True):
        if log.is_dir():
            failed.append(LogOutcome(str(log), name, "failed", 3,
                                     error=f"{log}: is a directory, expected an MCAP file"))
            continue
        try:
            key = fingerprint_key(log, options, params.digest)
        except OSError as err:
            failed.append(LogOutcome(str(log), name, "failed", 3,
                                     error=f"{log}: {err.strerror or 'cannot be read'}"))
            continue
        task = LogTask(log, name, out_dir, _fingerprint(key), key, params_path,
                       options.strain_gains, cal_source, options.design, options.fail_on,
                       options.figures)
        done = None if options.force else _still_done(task)
        if done is not None:
            skipped.append(done)
        else:
            tasks.append(task)
    return tasks, skipped, failed


def _run_local(tasks: list[LogTask], on_done: Callable[[LogOutcome], None]) -> None:
    for t in tasks:
        on_done(run_log(t))


def _run_dask(tasks: list[LogTask], client: Any, on_done: Callable[[LogOutcome], None]) -> None:
    """Submit one task per log (its path) and collect the outcomes as they finish.

    A worker that dies mid-task leaves whole files and no manifest; the scheduler runs the
    task again elsewhere (up to ``distributed.scheduler.allowed-failures`` times), then
    the log is reported failed.
    """
    from distributed import as_completed

    futures = {client.submit(run_log, t, pure=False, key=f"shearer-batch-{t.name}-"
                             f"{os.urandom(6).hex()}"): t for t in tasks}
    for fut in as_completed(futures):  # type: ignore[no-untyped-call]
        t = futures[fut]
        try:
            outcome = fut.result()
        except Exception as err:  # the task could not run: worker lost, not importable
            why = _one_line(err)
            if type(err).__name__ == "KilledWorker":
                why = ("the workers running it died each time (out of memory, or killed); "
                       f"{why}")
            outcome = LogOutcome(str(t.log), t.name, "failed", 3, error=why,
                                 fingerprint=t.fingerprint)
        on_done(outcome)


@contextlib.contextmanager
def _client(jobs: int, scheduler: str | None) -> Any:
    """A Dask client: to the scheduler at ``scheduler``, else a local cluster of ``jobs``
    single-threaded worker processes on 127.0.0.1 (no dashboard)."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")  # type: ignore[no-untyped-call]
        except OSError as err:
            raise ReportUsageError(f"--scheduler {scheduler}: cannot connect ({err})") from err
        with client:
            yield client
        return
    cluster = LocalCluster(n_workers=jobs, threads_per_worker=1,  # type: ignore[no-untyped-call]
                           processes=True, host="127.0.0.1", dashboard_address=None)
    with cluster, Client(cluster) as client:  # type: ignore[no-untyped-call]
        yield client


def exit_code(outcomes: list[LogOutcome]) -> int:
    """1 when a log holds an event of a ``--fail-on`` kind (as `shearer report`), else the
    worst code of the logs (a skipped log keeps the code its outputs were made with)."""
    if any(o.failed_kinds for o in outcomes):
        return 1
    return max((o.code for o in outcomes), default=0)


def run_batch(inputs: Sequence[str | os.PathLike[str]], options: BatchOptions, *,
              jobs: int = 1, scheduler: str | None = None,
              progress: ProgressFn | None = None) -> BatchResult:
    """Report on every log of ``inputs`` into ``options.out_dir`` (see the module doc).

    Parameters
    ----------
    inputs : sequence of paths or glob patterns
    options : BatchOptions
    jobs : int
        1: one log after the other in this process; more: a local Dask cluster of that
        many worker processes. Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); its workers must see
        the logs and the batch directory under the same paths.
    progress : callable, optional
        ``progress(logs_finished, logs_total)``, skipped ones included.

    Raises
    ------
    BatchInputError
        No log found (exit 3). Bad parameter file (exit 3), unwritable batch directory
        (exit 2), bad options or unreachable scheduler (exit 2).
    """
    started = time.perf_counter()
    if jobs < 1:
        raise ReportUsageError(f"--jobs must be at least 1, got {jobs}")
    out_dir = options.out_dir
    if out_dir.exists() and not out_dir.is_dir():
        raise ReportUsageError(f"{out_dir}: exists and is not a directory")
    logs, warnings = find_logs(inputs, exclude=out_dir)
    if not logs:
        where = ", ".join(os.fspath(i) for i in inputs) or "(nothing given)"
        raise BatchInputError(f"no log found in {where}")
    from formats.errors import UnwritableOutputError

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UnwritableOutputError(f"{out_dir}: cannot create the batch directory: "
                                    f"{err.strerror or err}") from err
    tasks, skipped, failed = plan_batch(logs, options)
    outcomes: list[LogOutcome] = [*skipped, *failed]
    total = len(logs)

    def on_done(o: LogOutcome) -> None:
        outcomes.append(o)
        if progress is not None:
            progress(len(outcomes), total)

    if progress is not None:
        progress(len(outcomes), total)
    if tasks:
        if scheduler is None and jobs == 1:
            _run_local(tasks, on_done)
        else:
            with _client(min(jobs, len(tasks)), scheduler) as client:
                _run_dask(tasks, client, on_done)
    order = {str(p): i for i, p in enumerate(logs)}
    outcomes.sort(key=lambda o: order.get(o.log, len(order)))
    from .trend import ShiftEntry, write_set_outputs

    finished = [ShiftEntry(o.log, o.name, o.previous or o.outcome, out_dir / o.name)
                for o in outcomes if o.outcome != "failed"
                and read_manifest(out_dir / o.name) is not None]
    set_files, set_warnings = write_set_outputs(out_dir, finished, figures=options.figures)
    warnings.extend(set_warnings)
    code = exit_code(outcomes)
    counts = {k: sum(1 for o in outcomes if o.outcome == k) for k in OUTCOMES}
    doc: dict[str, Any] = {
        "schema_version": BATCH_SCHEMA_VERSION,
        "generator": "shearer batch",
        "shearer_version": tool_version(),
        "out_dir": str(out_dir),
        "options": {"params": None if options.params_path is None else str(options.params_path),
                    "calibration": (None if options.calibration_path is None
                                    else str(options.calibration_path)),
                    "design": options.design, "fail_on": list(options.fail_on),
                    "force": options.force,
                    "runner": (f"dask scheduler {scheduler}" if scheduler is not None
                               else "in-process" if jobs == 1 else f"dask local x{jobs}")},
        "counts": counts,
        "exit_code": code,
        "logs": [o.to_json() for o in outcomes],
        "files": [str(p.relative_to(out_dir)) for p in set_files],
        "warnings": warnings,
        "wall_s": round(time.perf_counter() - started, 2),
    }
    path = out_dir / "batch.json"
    _write_atomic(path, json.dumps(doc, indent=1).encode())
    return BatchResult(outcomes, path, doc, code, warnings, time.perf_counter() - started)
