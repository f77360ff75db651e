"""Helpers every command shares: one-line errors, exit codes, progress bars.

No numerics and no MCAP I/O here: commands call the library and only translate its
errors into a message on stderr and an exit code.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import NoReturn

import typer

from .errors import ExitCode

__all__ = ["ProgressFn", "fail", "progress", "warn"]

ProgressFn = Callable[[float, float], None]


def fail(message: str, code: ExitCode) -> NoReturn:
    """Print ``shearer: error: message`` on stderr and exit with ``code``."""
    typer.echo(f"shearer: error: {message}", err=True)
    raise typer.Exit(int(code))


def warn(message: str) -> None:
    typer.echo(f"shearer: warning: {message}", err=True)


def debug_enabled() -> bool:
    return os.environ.get("SHEARER_DEBUG", "") not in ("", "0")


@contextmanager
def progress(description: str, total: float, *, quiet: bool, unit: str = "s") -> Iterator[ProgressFn]:
    """A rich progress bar on a terminal (stderr), nothing when quiet or not a TTY.

    Yields ``update(done, total)``; the bar shows the elapsed and remaining time.
    """
    if quiet or not sys.stderr.isatty():
        yield lambda _done, _total: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (TextColumn("{task.description}"), BarColumn(), TaskProgressColumn(),
               TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=total)

        def update(done: float, new_total: float) -> None:
            bar.update(task, completed=done, total=new_total)

        yield update
