"""Helpers every command shares: one-line errors, exit codes, progress bars.

No numerics and no MCAP I/O here: commands call the library and only translate its
errors into a message on stderr and an exit code.
"""

from __future__ import annotations

import errno
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from typing import NoReturn

import typer

from .errors import ExitCode

__all__ = ["ProgressFn", "exit_code_for", "fail", "library_errors", "progress", "warn"]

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
def progress(description: str, total: float, *, quiet: bool) -> Iterator[ProgressFn]:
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


def exit_code_for(err: BaseException) -> ExitCode | None:
    """The documented exit code of a library error (None: not one of ours)."""
    from estimator import errors as est
    from formats import errors as fmt
    from model.errors import ModelError

    if isinstance(err, fmt.OutputExistsError | fmt.UnwritableOutputError
                  | fmt.WriterUsageError):
        return ExitCode.USAGE
    if isinstance(err, fmt.DamagedLogError | est.DamagedInputError):
        return ExitCode.DAMAGED
    if isinstance(err, est.DivergedError):
        return ExitCode.DIVERGED
    if isinstance(err, fmt.FormatError | est.EstimatorError | ModelError):
        return ExitCode.BAD_INPUT
    for mod in ("calibrate.errors", "sim.errors", "report.errors"):
        try:
            module = __import__(mod, fromlist=["x"])
        except ImportError:
            continue
        for name in ("CalibrationError", "SimulationError", "ReportError"):
            cls = getattr(module, name, None)
            if cls is not None and isinstance(err, cls):
                return ExitCode(getattr(err, "exit_code", ExitCode.BAD_INPUT))
    return None


#: The signals that stop a command, and the exit code of each (128 + the signal's number,
#: as a shell reports a process killed by it).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def stop_on_signals() -> Callable[[], None]:
    """Make SIGINT, SIGTERM and SIGHUP remove the command's temporary files, print one
    line and exit with 128 + the signal's number (130, 143, 129).

    The handler deletes every temporary file not yet renamed into place and every empty
    directory the command created (:func:`formats.atomic.discard_pending`), then ends
    the process at once: nothing half-written is left, whatever the command was doing.
    A signal that is ignored (``nohup``; SIGINT of a background job) stays ignored.
    Returns a function that puts the previous handlers back (none outside the main
    thread, where handlers cannot be set).
    """
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}

    def on_signal(signum: int, _frame: object) -> None:
        from formats.atomic import discard_pending

        for s in STOP_SIGNALS:  # a second signal does not interrupt the clean-up
            signal.signal(s, signal.SIG_IGN)
        discard_pending()
        name = signal.Signals(signum).name
        line = f"shearer: error: stopped by {name}; unfinished outputs removed\n"
        with suppress(OSError):
            if sys.stderr.isatty():
                os.write(2, b"\x1b[?25h")  # the progress bar hides the cursor
            os.write(2, line.encode())
        os._exit(128 + signum)

    for s, handler in previous.items():
        if handler is not signal.SIG_IGN:  # nohup, or a background job's SIGINT: kept
            signal.signal(s, on_signal)

    def restore() -> None:
        for s, handler in previous.items():
            signal.signal(s, handler)

    return restore


@contextmanager
def library_errors() -> Iterator[None]:
    """Turn the library's errors into one line on stderr and the documented exit code.

    Set SHEARER_DEBUG=1 to see the traceback instead.
    """
    try:
        yield
    except typer.Exit:
        raise
    except PermissionError as err:
        if debug_enabled():
            raise
        fail(f"{err.filename or err}: permission denied", ExitCode.USAGE)
    except Exception as err:  # mapped below, re-raised when unknown
        code = exit_code_for(err)
        if code is None and isinstance(err, UnicodeError):
            # text the library could not encode: a file name of bytes that are not UTF-8
            # that reached a place needing text; the input's, not a finding (exit 1)
            code = ExitCode.BAD_INPUT
        if code is None and isinstance(err, OSError):
            # An operating-system error the library let through: still one line. Out of
            # space or a read-only file system concerns an output (usage), else an input.
            writing = err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG)
            code = ExitCode.USAGE if writing else ExitCode.BAD_INPUT
        if code is None or debug_enabled():
            raise
        fail(_cli_wording(err), code)


def _cli_wording(err: Exception) -> str:
    """The library's message, with the option a user types instead of the keyword."""
    from formats.errors import OutputExistsError

    message = str(err)
    if type(err) is OSError or (isinstance(err, OSError) and not message):
        message = f"{err.filename}: {err.strerror}" if err.filename else str(err.strerror)
    if isinstance(err, OutputExistsError):
        message = message.replace("; pass overwrite=True to replace it", "")
        if "--force" not in message:
            message += " (use --force to replace it)"
    return message
