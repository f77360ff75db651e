"""`shearer evaluate`: Table 2 of the paper for a simulated log with ground truth."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer

from ._common import fail, library_errors, progress
from .errors import ExitCode
from .main import app


@app.command("evaluate")
def evaluate(
    log: Annotated[Path, typer.Argument(help="Simulated shift log with /truth channels.",
                                        show_default=False)],
    designs: Annotated[str, typer.Option(
        help="Comma-separated designs, or 'all'.")] = "all",
    calibration: Annotated[Path | None, typer.Option(
        help="Strain-gauge calibration (TOML); nominal gains without it.",
        dir_okay=False)] = None,
    true_gains: Annotated[bool, typer.Option(
        "--true-gains", help="Use the simulated machine's true strain gains (from the log's "
        "shearer.truth metadata): the paper's assumption of known gains.")] = False,
    params: Annotated[Path | None, typer.Option(
        "--params", help="Machine parameter file (TOML).", dir_okay=False)] = None,
    consider: Annotated[bool, typer.Option(
        "--consider", help="Add the parameter file's tolerances to the sigmas (one more "
        "causal filter run per uncertain constant).")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON on stdout.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Mean error and RMSE of every force, as % of its fiducial mean, over the steady state.

    Steady state: from 20 s after both drums engage (drive torque above half its late
    median) to 2 s before the end, where the haulage speed is within 20 % of its median.
    Under each mean error, its sampling sd (10 s batch means): how far the sensors' noise
    alone moves it over this span. Under the RMSE, the coverage: the share of steady steps
    whose error is within two reported sigmas.
    """
    from estimator.evaluate import evaluate_log
    from model.params import load_params
    from model.plant import FORCE_NAMES
    from model.shaping import DESIGNS

    names = list(DESIGNS) if designs == "all" else [d.strip() for d in designs.split(",")]
    unknown = [d for d in names if d not in DESIGNS]
    if unknown:
        fail(f"unknown design {unknown[0]!r}; choose from {', '.join(DESIGNS)} or all",
             ExitCode.USAGE)
    from formats.atomic import check_paths

    with library_errors():
        check_paths([("log", log), ("parameter file", params),
                     ("calibration file", calibration)], [])
        machine = load_params(params)
        gains = None
        if true_gains:
            from estimator.evaluate import true_strain_gains

            gains = true_strain_gains(log)
        elif calibration is not None:
            from calibrate.calibration_file import read_calibration

            gains = read_calibration(calibration, nominal=machine.strain.gains()).gains
        with progress("evaluate", len(names), quiet=quiet or as_json) as bar:
            scores = evaluate_log(log, machine, names, strain_gains=gains, consider=consider,
                                  progress=bar)
    if as_json:
        typer.echo(json.dumps({"log": str(log), "scores": [s.as_dict() for s in scores]},
                              indent=2))
        return
    units = {f: ("kNm" if f.startswith("T_") else "kN") for f in FORCE_NAMES}
    head = "".join(f"{f:>9}" for f in FORCE_NAMES)
    width = max(len(s.design) for s in scores) + 10    # design, then "smoother"
    typer.echo(f"{'':{width + 8}}{head}")
    mean = scores[0].fiducial_mean
    typer.echo(f"{'fiducial mean':{width + 8}}" + "".join(
        f"{m / 1e3:>6.1f}{units[f]:>3}" for f, m in zip(FORCE_NAMES, mean, strict=True)))

    def row(label: str, name: str, values: tuple[float, ...], digits: int) -> None:
        cells = ("-" if math.isnan(v) else f"{v:.{digits}f}" for v in values)  # NaN: too short
        typer.echo(f"{label:{width}}{name:>8}" + "".join(f"{c:>9}" for c in cells))

    for s in scores:
        # the mean error to 0.001 %: the criterion is 0.1 %, its sampling sd a few 0.01 %
        row(f"{s.design} {s.variant}", "mean %", s.mean_error_pct, 3)
        row("", "+- sd %", s.mean_error_sd_pct, 3)
        row("", "RMSE %", s.rmse_pct, 2)
        row("", "in 2sd %", tuple(100 * c for c in s.coverage_2sigma), 1)
