"""`shearer`: simulate, calibrate, estimate and report longwall shearer cutting forces.

Each command lives in its own module and registers itself on :data:`app`.
"""

from __future__ import annotations

from typing import Annotated

import typer

from . import __version__

app = typer.Typer(
    name="shearer",
    help="Cutting-force estimation for longwall shearers: simulate a shift, calibrate the "
    "strain gauges, estimate the drum forces, report pick failures and out-of-seam cutting.",
    no_args_is_help=True,
    add_completion=False,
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
