"""`shearer batch`: a report per log over many logs, resumable, in-process or on Dask."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ._common import ProgressFn, library_errors, warn
from .cmd_report import _kinds
from .errors import ExitCode
from .main import app

if TYPE_CHECKING:
    from report.batch import BatchResult


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@contextmanager
def _bar(quiet: bool) -> Iterator[ProgressFn]:
    """One bar for the batch: logs finished / total and the time left (stderr, TTY only)."""
    if quiet or not sys.stderr.isatty():
        yield lambda _done, _total: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (TextColumn("batch"), BarColumn(), MofNCompleteColumn(), TextColumn("logs"),
               TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("batch", total=None)

        def update(done: float, total: float) -> None:
            bar.update(task, completed=done, total=total)

        yield update


@app.command("batch")
def batch(
    inputs: Annotated[list[str], typer.Argument(
        metavar="INPUT...", show_default=False,
        help="Shift logs (.mcap), directories (searched for *.mcap, recursively) or glob "
        "patterns (quoted: 'logs/2026-01-*/*.mcap').")],
    out_dir: Annotated[Path, typer.Option(
        "--out-dir", "-o", file_okay=False, show_default=False,
        help="Batch directory: one subdirectory per log (what `shearer report` writes, "
        "the estimate, manifest.json), batch.json, shifts.parquet, events.parquet, "
        "trend.html.")],
    calibration: Annotated[Path | None, typer.Option(
        "--calibration", dir_okay=False, show_default=False,
        help="Strain-gauge calibration (TOML from `shearer calibrate`) for every log; "
        "nominal gains without it.")] = None,
    params: Annotated[Path | None, typer.Option(
        "--params", dir_okay=False, show_default=False,
        help="Machine parameter file (TOML); the built-in defaults without it.")] = None,
    design: Annotated[str, typer.Option(
        "--design", help="Shaping-filter design of the estimates (see `shearer estimate`)."
    )] = "harmonic7-odd",
    fail_on: Annotated[str | None, typer.Option(
        "--fail-on", metavar="KINDS", callback=_kinds, show_default=False,
        help="Exit with 1 when a log holds an event of these kinds: pick_failure, "
        "out_of_seam (comma-separated).")] = None,
    jobs: Annotated[int | None, typer.Option(
        "--jobs", "-j", min=1, show_default=False,
        help="Worker processes of a local Dask cluster (default: the usable cores); 1 runs "
        "the logs one after the other in this process, without Dask.")] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", metavar="ADDRESS", show_default=False,
        help="Submit to a running Dask scheduler (tcp://host:8786); its workers must see "
        "the logs and --out-dir under the same paths.")] = None,
    json_out: Annotated[bool, typer.Option(
        "--json", help="Print batch.json on stdout instead of the table.")] = False,
    force: Annotated[bool, typer.Option(
        "--force", help="Redo every log, also those whose outputs are up to date.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q",
                                        help="No progress bar, no table.")] = False,
) -> None:
    """Report on many shift logs: one report per log, skipping those already done.

    A log whose manifest.json records the same log content, parameters, calibration,
    design and version is skipped (docs/batch.md). Exit codes: 0 all done; 1 a log holds
    an event of a --fail-on kind; else the worst code of the logs: 2 usage error, 3 bad
    input, 4 damaged log, 5 the estimator diverged.
    """
    from report.batch import BatchOptions, run_batch

    kinds = tuple(k.strip() for k in fail_on.split(",") if k.strip()) if fail_on else ()
    n_jobs = jobs if jobs is not None else _usable_cores()
    with library_errors():
        gains = None
        if calibration is not None:
            from calibrate.calibration_file import read_calibration

            gains = read_calibration(calibration).gains
        options = BatchOptions(out_dir=out_dir, params_path=params,
                               calibration_path=calibration, strain_gains=gains,
                               design=design, fail_on=kinds, force=force)
        with _bar(quiet or json_out) as bar:
            result = run_batch(inputs, options, jobs=n_jobs, scheduler=scheduler,
                               progress=bar)
    for w in result.warnings:
        warn(w)
    if calibration is None:
        warn("no --calibration given: the estimates use the nominal strain gains")
    if json_out:
        typer.echo(json.dumps(result.document, indent=1))
    elif not quiet:
        _print_table(result)
    if result.code == ExitCode.FOUND:
        kinds_found = sorted({k for o in result.outcomes for k in o.failed_kinds})
        typer.echo(f"shearer: found {', '.join(kinds_found)} (--fail-on)", err=True)
    raise typer.Exit(result.code)


def _print_table(result: BatchResult) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console()
    table = Table(show_header=True, header_style="bold")
    for col in ("log", "outcome", "code", "lost picks", "out of seam", "time"):
        table.add_column(col, no_wrap=True)
    table.add_column("error", overflow="fold")
    for o in result.outcomes:
        outcome = o.outcome if o.previous is None else f"skipped ({o.previous})"
        error = (o.error or "").removeprefix(f"{o.log}: ")
        table.add_row(escape(o.name), outcome, str(o.code),
                      str(o.events.get("pick_failure", "-")),
                      str(o.events.get("out_of_seam", "-")),
                      "-" if o.outcome == "skipped" else f"{o.wall_s:.0f} s",
                      escape(error))
    console.print(table)
    counts = ", ".join(f"{n} {k}" for k, n in result.document["counts"].items() if n)
    console.print(escape(f"{len(result.outcomes)} logs: {counts}; "
                         f"{result.json_path.parent / 'trend.html'} and {result.json_path}"))
