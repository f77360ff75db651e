"""`shearer recover`: write a repaired copy of what is intact in a damaged log.

In the spirit of ``mcap recover``: every intact chunk's messages, every schema, channel,
metadata and attachment record go into a new, complete MCAP (indexes, statistics,
summary), byte for byte. The source is never modified.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ._common import library_errors, warn
from .errors import ExitCode
from .main import app


@app.command("recover")
def recover_cmd(
    log: Annotated[Path, typer.Argument(help="The damaged log (MCAP); never modified.",
                                        metavar="LOG", show_default=False)],
    output: Annotated[Path, typer.Option(
        "-o", "--output", help="The repaired copy to write (.mcap).", dir_okay=False,
        show_default=False)],
    force: Annotated[bool, typer.Option("--force", help="Replace an existing output.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No summary line.")] = False,
) -> None:
    """Copy the readable part of LOG to a new, valid log (exit 4 if anything was lost)."""
    from formats import LogReader, recover
    from formats.atomic import check_paths

    with library_errors():
        check_paths([("log", log)], [output])
        report = recover(log, output, overwrite=force)
        kept = LogReader(output).channels
    n = sum(c.message_count for c in kept.values())
    if not quiet:
        typer.echo(f"wrote {output}: {n} messages on {len(kept)} channels", err=True)
    if report.damaged:
        head, *problems = str(report).splitlines()
        warn(f"{head}; the copy holds the rest")
        for p in problems:
            typer.echo(f"  {p.strip()}", err=True)
        raise typer.Exit(int(ExitCode.DAMAGED))
    if not quiet:
        typer.echo(f"{log}: no damage found; the copy is complete", err=True)
