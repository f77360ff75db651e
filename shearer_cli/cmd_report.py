"""`shearer report`: statistics, pick failures and out-of-seam cutting of a shift."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from ._common import library_errors, progress, warn
from .errors import ExitCode
from .main import app

KINDS = ("pick_failure", "out_of_seam")


def _kinds(value: str | None) -> str | None:
    if value is None:
        return None
    bad = [k for k in (s.strip() for s in value.split(",")) if k and k not in KINDS]
    if bad:
        raise typer.BadParameter(f"unknown event kind {bad[0]!r}; choose from "
                                 f"{', '.join(KINDS)} (comma-separated)")
    return value


def _schema(value: bool) -> None:
    if value:
        from report.schema import schema_text

        typer.echo(schema_text(), nl=False)
        raise typer.Exit(0)


@app.command("report")
def report(
    input_path: Annotated[Path, typer.Argument(
        metavar="INPUT", show_default=False,
        help="Estimate (PREFIX.parquet from `shearer estimate`) or a shift log (.mcap: the "
        "estimate is made first, with the design that carries odd drum orders).")],
    log: Annotated[Path | None, typer.Option(
        "--log", dir_okay=False, show_default=False,
        help="The shift log the estimate came from (arm angles, pitch and, for a simulated "
        "log, the truth to score against); default: the estimate's source_log, if it is "
        "still there.")
    ] = None,
    out_dir: Annotated[Path | None, typer.Option(
        "--out-dir", "-o", file_okay=False, show_default=False,
        help="Directory for report.json, report.html, figures/ and revolutions.parquet; "
        "default: INPUT's stem plus .report, in the current directory.")] = None,
    json_out: Annotated[bool, typer.Option(
        "--json", help="Print the JSON report on stdout instead of the summary.")] = False,
    fail_on: Annotated[str | None, typer.Option(
        "--fail-on", metavar="KINDS", callback=_kinds, show_default=False,
        help="Exit with 1 when an event of these kinds is found: pick_failure, "
        "out_of_seam (comma-separated).")] = None,
    params: Annotated[Path | None, typer.Option(
        "--params", dir_okay=False, show_default=False,
        help="Machine parameter file (TOML); the built-in defaults without it.")] = None,
    calibration: Annotated[Path | None, typer.Option(
        "--calibration", dir_okay=False, show_default=False,
        help="Strain-gauge calibration (TOML from `shearer calibrate`) for the estimate made "
        "from a log; nominal gains without it.")] = None,
    design: Annotated[str, typer.Option(
        "--design", help="Shaping-filter design of the estimate made from a log (see "
        "`shearer estimate`).")] = "harmonic7-odd",
    force: Annotated[bool, typer.Option("--force", help="Replace existing outputs.")] = False,
    tz: Annotated[str | None, typer.Option(
        "--tz", metavar="ZONE", show_default=False,
        help="Time zone of the tables, plots and the JSON's ISO times: an IANA name "
        "(Australia/Brisbane) or UTC; default: this machine's local zone.")] = None,
    face_origin: Annotated[str | None, typer.Option(
        "--face-origin", metavar="METRES|shield:N", show_default=False,
        help="Where the machine was at the log's start, for a log with only odometry: "
        "metres from the maingate, or shield:N. Default: the log's position system.")
    ] = None,
    timings: Annotated[bool, typer.Option(
        "--timings", help="Add wall-clock times (timing_s) to report.json; without it the "
        "same input gives the same bytes.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q",
                                        help="No progress bar, no summary.")] = False,
    _schema_flag: Annotated[bool, typer.Option(
        "--schema", callback=_schema, is_eager=True, expose_value=False,
        help="Print report.json's JSON Schema (draft 2020-12) and exit.")] = False,
) -> None:
    """Report force statistics, lost picks and out-of-seam cutting of a shift.

    Exit codes: 0 done, 1 an event of a --fail-on kind was found, 2 usage error or
    outputs exist (use --force), 3 bad input, 4 damaged log (the readable part was
    reported), 5 the estimator diverged.
    """
    from report.build import ReportOptions, make_report

    kinds = tuple(k.strip() for k in fail_on.split(",") if k.strip()) if fail_on else ()
    stem = input_path.name.removesuffix(".parquet").removesuffix(".mcap")
    target = out_dir if out_dir is not None else Path.cwd() / f"{stem}.report"
    with library_errors():
        gains, source = None, "nominal"
        if calibration is not None:
            from calibrate.calibration_file import read_calibration

            gains, source = read_calibration(calibration).gains, str(calibration)
        options = ReportOptions(out_dir=target, log=log, params_path=params, overwrite=force,
                                fail_on=kinds, tz=tz, face_origin=face_origin,
                                timings=timings, design=design, strain_gains=gains,
                                calibration_source=source)
        is_log = input_path.suffix.lower() == ".mcap"
        with progress("estimate", 1.0, quiet=quiet or json_out or not is_log) as bar:
            result = make_report(input_path, options, progress=bar)
    for w in result.warnings:
        warn(w)
    if json_out:
        typer.echo(json.dumps(result.document, indent=1))
    elif not quiet:
        _print_summary(result.document, result.json_path.parent)
    if result.failed_kinds:
        typer.echo(f"shearer: found {', '.join(result.failed_kinds)} (--fail-on)", err=True)
        raise typer.Exit(int(ExitCode.FOUND))
    if result.diverged:
        raise typer.Exit(int(ExitCode.DIVERGED))
    if result.damaged:
        raise typer.Exit(int(ExitCode.DAMAGED))


def _print_summary(doc: dict[str, object], where: Path) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from report.document import event_rows, summary_rows

    console = Console()
    summary = doc["summary"]
    assert isinstance(summary, dict)
    console.print(f"[bold]{escape(str(summary['verdict']))}[/bold]")
    inp = doc["input"]
    assert isinstance(inp, dict)
    console.print(escape(f"Times in {inp['time_zone']}. {inp['face_frame']['description']}"),
                  highlight=False)
    table = Table(show_header=True, header_style="bold")
    for col in ("", "left drum", "right drum"):
        table.add_column(col)
    for row in summary_rows(doc):  # type: ignore[arg-type]
        table.add_row(*(escape(c) for c in row))
    console.print(table)
    rows = event_rows(doc, compact=True)  # type: ignore[arg-type]
    events = doc["events"]
    assert isinstance(events, list)
    if rows:
        # one date for every event (the usual shift): said once, the cells keep the time
        # of day; a shift across midnight keeps the dates in the cells
        dates = {c.split(" ")[0] for r in rows for c in (r[2], r[3]) if " " in c}
        one_day = len(dates) == 1
        if one_day:
            console.print(escape(f"Events of {next(iter(dates))}:"), highlight=False)
        known = inp["face_frame"]["source"] != "none"
        if not known:
            console.print(escape("face [m]: odometry from the log's start"),
                          highlight=False)
        ev = Table(show_header=True, header_style="bold")
        for col in ("kind", "drum", "start", "end", "face [m]",
                    *(("shield",) if known else ()), "detail", "conf."):
            ev.add_column(escape(col), no_wrap=col in ("start", "end", "face [m]", "shield"))
        for row, e in zip(rows[:20], events[:20], strict=False):
            times = [c.split(" ")[-1] if one_day else c for c in row[2:4]]
            ev.add_row(*(escape(c) for c in (*row[:2], *times, *_where(e, known),
                                             *row[5:])))
        console.print(ev)
        if len(rows) > 20:
            console.print(f"... and {len(rows) - 20} more events in report.json")
    score = doc.get("score")
    if isinstance(score, dict):
        sc = Table(show_header=True, header_style="bold", title="self-score (truth)")
        for col in ("kind", "recall", "precision", "median latency", "median face error"):
            sc.add_column(col)
        p, s = score["pick_failure"], score["out_of_seam"]

        def pct(x: object) -> str:
            return "-" if x is None else f"{100 * float(x):.0f} %"  # type: ignore[arg-type]

        lat = p["latency_revolutions"]["median"]
        sc.add_row("pick failure", pct(p["recall"]), pct(p["precision"]),
                   "-" if lat is None else f"{lat:.0f} rev.",
                   _m(p["face_error_m"]["median"]))
        sc.add_row("out of seam", pct(s["recall"]), pct(s["precision"]), "-",
                   _m(s["face_start_error_m"]["median"]))
        console.print(sc)
    console.print(escape(f"report: {where / 'report.html'} and {where / 'report.json'}"))


def _where(e: dict[str, object], known: bool) -> list[str]:
    """An event's place for the terminal: metres (a span) and shields, or odometry."""
    def span(a: object, b: object, fmt: str) -> str:
        if a is None:
            return "-"
        lo = fmt.format(a)
        return lo if b is None or fmt.format(b) == lo else f"{lo}-{fmt.format(b)}"

    if not known:
        return [span(e["face_start_m"], e["face_end_m"], "{:.1f}")]
    s0, s1 = e["shield_start"], e["shield_end"]
    if isinstance(s0, int) and isinstance(s1, int) and s1 < s0:
        s0, s1 = s1, s0
    return [span(e["maingate_start_m"], e["maingate_end_m"], "{:.1f}"),
            span(s0, s1, "{}")]


def _m(x: object) -> str:
    return "-" if x is None else f"{float(x):.2f} m"  # type: ignore[arg-type]
