"""`shearer calibrate`: the strain-gauge gains K_eps of Eq. (23) from a calibration log."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from ._common import library_errors, progress, warn
from .main import app


@app.command("calibrate")
def calibrate(
    log: Annotated[Path, typer.Argument(
        help="Calibration log (ROS 2 MCAP) with the manoeuvres of docs/calibration.md: "
        "flitting with load-share steps, then a cut in each direction.",
        show_default=False)],
    params: Annotated[Path | None, typer.Option(
        "--params", help="Machine parameter file (TOML); the built-in defaults without it.",
        dir_okay=False)] = None,
    output: Annotated[Path, typer.Option(
        "-o", "--output", dir_okay=False,
        help="Calibration file to write (TOML: gains in N per unit strain, their sigma, "
        "provenance).")] = Path("calibration.toml"),
    force: Annotated[bool, typer.Option("--force", help="Replace an existing output.")] = False,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the result (gains, sigma, fits, segments used and rejected) "
        "as JSON on stdout.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Fit K_eps_c, K_eps_l and K_eps_r [N per unit strain] from the sensors of LOG."""
    from calibrate.procedure import calibrate_log
    from formats.atomic import check_paths
    from model.params import load_params

    with library_errors():
        check_paths([("log", log), ("parameter file", params)], [output])
        machine = load_params(params)
        with progress("calibrate", 1.0, quiet=quiet) as bar:
            result = calibrate_log(log, output, machine, overwrite=force, progress=bar)
    # Every rejection is in the file and the JSON; warn when there are more than the
    # tails of the estimation error give (a few per ten thousand arm samples).
    c, arms = result.chassis, (("K_eps_l", result.left), ("K_eps_r", result.right))
    if c.n_rejected:
        warn(f"{log}: K_eps_c: {c.n_rejected} outlying flitting windows rejected")
    for name, fit in arms:
        if fit.n_rejected > 1e-3 * fit.n_used:
            warn(f"{log}: {name}: {fit.n_rejected} outlying strain samples rejected")
    rejected = [s for s in result.segments if not s.used and s.kind != "flitting"]
    if rejected and not quiet:
        typer.echo(f"{len(rejected)} segment(s) not used (see --json)", err=True)
    if as_json:
        typer.echo(json.dumps(result.to_json(), indent=2))
    if not quiet:
        cal = result.calibration
        lines = [f"  {n} = {g:.6g} +- {s:.2g} N per unit strain"
                 for n, g, s in zip(("K_eps_c", "K_eps_l", "K_eps_r"), cal.gains, cal.sigma,
                                    strict=True)]
        typer.echo(f"wrote {output} in {result.wall_s:.1f} s:\n" + "\n".join(lines), err=True)
