"""`shearer`: simulate, calibrate, estimate and report longwall shearer cutting forces.

Each command lives in its own module and registers itself on :data:`app`.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

try:  # typer vendors click from 0.2x on; before, it raises click's own exceptions
    from typer._click import exceptions as _cx
except ImportError:  # pragma: no cover - older typer
    from click import exceptions as _cx  # type: ignore[no-redef]

from . import __version__


class ShearerGroup(TyperGroup):
    """The command group, with usage errors as one line: ``shearer: error: ...``, exit 2.

    Typer draws usage errors (a bad option value, an unknown option, a missing argument)
    as a multi-line Rich box; the README promises one line on stderr naming what is wrong.
    The group runs the command without click's standalone handling and reports a usage
    error itself; help, completion and the commands' own exit codes pass through.
    """

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True,
             windows_expand_args: bool = True, **extra: Any) -> Any:
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, False, windows_expand_args,
                                **extra)
        try:
            rv = super().main(args, prog_name, complete_var, False, windows_expand_args,
                              **extra)
        except _cx.ClickException as err:
            if type(err).__name__ == "NoArgsIsHelpError":  # bare `shearer`: the help
                ctx = getattr(err, "ctx", None)
                typer.echo(ctx.get_help() if ctx is not None else "", err=True)
            else:
                typer.echo(f"shearer: error: {_one_line(err)}", err=True)
            sys.exit(err.exit_code)
        except typer.Abort:
            typer.echo("shearer: aborted", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


def _one_line(err: Any) -> str:
    """The error's message on one line, naming the command for a usage error."""
    message = " ".join(str(err.format_message()).split())
    ctx = getattr(err, "ctx", None)
    if isinstance(err, _cx.UsageError) and ctx is not None and ctx.info_name != "shearer":
        message = f"{ctx.info_name}: {message} (see shearer {ctx.info_name} --help)"
    return message


app = typer.Typer(
    name="shearer",
    help="Cutting-force estimation for longwall shearers: simulate a shift, calibrate the "
    "strain gauges, estimate the drum forces, report pick failures and out-of-seam cutting.",
    cls=ShearerGroup,
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"shearer {__version__}")
        raise typer.Exit(0)


@app.callback()
def main(
    ctx: typer.Context,
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True,
                     help="Print the version and exit."),
    ] = False,
) -> None:
    """Cutting-force estimation for longwall shearers."""
    from ._common import stop_on_signals

    restore = stop_on_signals()
    ctx.call_on_close(restore)


def _register() -> None:
    # Commands register themselves; importing them here keeps main.py the one entry point.
    from importlib import import_module

    for name in ("simulate", "estimate", "evaluate", "calibrate", "report", "batch",
                 "recover"):
        try:
            import_module(f"shearer_cli.cmd_{name}")
        except ModuleNotFoundError as err:
            if err.name != f"shearer_cli.cmd_{name}":
                raise


_register()


if __name__ == "__main__":  # `python -m shearer_cli.main`: the commands registered on
    from importlib import import_module  # the package's module, not on this copy

    import_module("shearer_cli.main").app()
