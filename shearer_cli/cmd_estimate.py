"""`shearer estimate`: offline estimation of the eight unknown forces of a shift log."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from estimator.pipeline import EstimateResult

from ._common import fail, library_errors, progress, warn
from .errors import ExitCode
from .main import app


class Design(StrEnum):
    step = "step"
    offset_sine = "offset-sine"
    harmonic7 = "harmonic7"
    harmonic7_step_normal = "harmonic7-step-normal"
    harmonic7_odd = "harmonic7-odd"


class EngineName(StrEnum):
    numba = "numba"
    filterpy = "filterpy"


@app.command("estimate")
def estimate(
    log: Annotated[Path, typer.Argument(help="Shift log (ROS 2 MCAP).", show_default=False)],
    design: Annotated[Design, typer.Option(
        help="Shaping-filter design (paper Table 2 rows): step, offset-sine, harmonic7, "
        "harmonic7-step-normal (harmonic-7 cutting loads, step normal forces), or "
        "harmonic7-odd (adds odd drum orders for lost picks).")] = Design.harmonic7_step_normal,
    smoother: Annotated[bool, typer.Option(
        "--smoother/--no-smoother",
        help="Smooth offline (look ahead); --no-smoother gives the causal filter.")] = True,
    calibration: Annotated[Path | None, typer.Option(
        help="Strain-gauge calibration (TOML from `shearer calibrate`); nominal gains "
        "without it.", dir_okay=False)] = None,
    params: Annotated[Path | None, typer.Option(
        "--params", help="Machine parameter file (TOML); the built-in defaults without it.",
        dir_okay=False)] = None,
    engine: Annotated[EngineName, typer.Option(
        help="numba (compiled, default) or filterpy (reference EKF, causal only, slow)."
    )] = EngineName.numba,
    step_s: Annotated[float, typer.Option(
        "--step", min=0.005, max=0.05,
        help="Estimator step \\[s]; every sample is modelled at its own time.")] = 0.02,
    output: Annotated[Path | None, typer.Option(
        "-o", "--output",
        help="Output prefix: writes PREFIX.parquet and PREFIX.mcap \\[default: the log's "
        "stem plus .estimate, in the current directory].")] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace existing outputs.")] = False,
    consider: Annotated[bool, typer.Option(
        "--consider", help="Add the parameter file's tolerances (masses, geometry, friction, "
        "transducer gains and zeros) to the sigmas; costs one more causal filter run per "
        "uncertain constant.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Estimate F_n, F_x, F_y and T_c of both drums from the sensors of LOG."""
    from estimator.pipeline import EstimateOptions, estimate_log, output_paths
    from formats.atomic import check_paths, printable_path
    from model.params import load_params

    prefix = output if output is not None else Path.cwd() / f"{log.stem}.estimate"
    with library_errors():
        check_paths([("log", log), ("parameter file", params),
                     ("calibration file", calibration)], output_paths(prefix))
        machine = load_params(params)
        gains, source = None, "nominal"
        if calibration is not None:
            from calibrate.calibration_file import read_calibration

            cal = read_calibration(calibration, nominal=machine.strain.gains())
            gains, source = cal.gains, printable_path(calibration)
        try:
            options = EstimateOptions(design=design.value, smoother=smoother, dt=step_s,
                                      engine=engine.value, strain_gains=gains,
                                      calibration_source=source, consider=consider)
        except ValueError as err:
            fail(str(err), ExitCode.USAGE)
        with progress("estimate", 1.0, quiet=quiet) as bar:
            result = estimate_log(log, prefix, machine, options, overwrite=force,
                                  progress=bar)
    if calibration is None:
        warn("no --calibration given: used the nominal strain gains of "
             f"{machine.source} (forces that lean on the strains may be biased)")
    _report(log, result, quiet=quiet)


def _report(log: Path, result: EstimateResult, *, quiet: bool) -> None:
    """Warnings for what was found in the log, then the exit code it calls for."""
    from estimator.consistency import describe_divergence

    for topic, n in result.dropped_nan.items():
        warn(f"{log}: {topic}: skipped {n} samples with NaN or infinite values")
    lines = [] if result.times is None else result.times.describe()
    for line in lines:
        warn(f"{log}: {line}")
    routine, odd = _gated_shares(result)
    for topic, n, share in odd:
        warn(f"{log}: {topic}: {n} updates rejected as outliers (innovation gate, "
             f"{100 * share:.1f} % of its updates)")
    if routine and not quiet:
        n = sum(c for _, c, _ in routine)
        top = max(s for _, _, s in routine)
        typer.echo(f"innovation gate: {n} updates rejected on {len(routine)} channel(s), at "
                   f"most {100 * top:.2f} % of a channel's (routine, below "
                   f"{100 * ROUTINE_GATED_SHARE:.0f} %)", err=True)
    if result.gap_steps:
        warn(f"{log}: {result.gap_steps} steps without measurements (prediction only, "
             "flagged in the output column 'gap')")
    if not quiet:
        speed = result.duration_s / max(result.wall_s, 1e-9)
        typer.echo(f"wrote {result.parquet} and {result.mcap}: {result.n_steps} steps, "
                   f"{result.duration_s:.1f} s of log in {result.wall_s:.1f} s "
                   f"({speed:.0f}x real time)", err=True)
    t_ref = result.times.start_ns if result.times is not None else result.span_ns[0]
    code = ExitCode.OK
    if result.damaged:
        head, *problems = result.damaged.splitlines()
        a, b = ((t - t_ref) * 1e-9 for t in result.span_ns)
        ends = "" if result.times is None else _channel_ends(result, t_ref)
        warn(f"{head}; estimated the readable part, {a:.1f} s to {b:.1f} s{ends} "
             "(`shearer recover` writes a repaired copy)")
        for p in problems[:5]:
            typer.echo(f"  {p.strip()}", err=True)
        if len(problems) > 5:
            typer.echo(f"  ... and {len(problems) - 5} more", err=True)
        code = ExitCode.DAMAGED
    elif result.times is not None and result.times.lost_data:
        code = ExitCode.DAMAGED   # samples dropped where time went backwards (warned above)
    for line in describe_divergence(result.divergence, t_ref):
        warn(f"{log}: {line}; outputs written, flagged in their metadata 'diverged'")
        code = ExitCode.DIVERGED
    if code != ExitCode.OK:
        raise typer.Exit(int(code))


#: Innovation-gate rejections below this share of a channel's samples are routine (the
#: filter's transients at start-up, sump-in and turnarounds): one summary line, no
#: warning. Clean simulated logs reject at most 0.2 % of a channel's updates (plain-coal
#: 60 s: 10 of 6000 on /haulage); a share above 1 % points at the sensor.
ROUTINE_GATED_SHARE = 0.01


def _gated_shares(result: EstimateResult) -> tuple[list[tuple[str, int, float]],
                                                    list[tuple[str, int, float]]]:
    """Gated counts per channel, split into routine and worth a warning (share of samples).

    Without the channels' sample counts every count is worth a warning.
    """
    routine: list[tuple[str, int, float]] = []
    odd: list[tuple[str, int, float]] = []
    for topic, n in result.gated.items():
        ch = None if result.times is None else result.times.channels.get(topic)
        share = n / ch.samples if ch is not None and ch.samples else 1.0
        (routine if share < ROUTINE_GATED_SHARE else odd).append((topic, n, share))
    return routine, odd


def _channel_ends(result: EstimateResult, t_ref: int) -> str:
    """Which channel ends first, if the readable channels end at different times."""
    assert result.times is not None
    ends = {t: c.last_ns for t, c in result.times.channels.items() if c.samples}
    first = min(ends, key=ends.__getitem__)
    spread = (max(ends.values()) - ends[first]) * 1e-9
    if spread < 1.0:
        return ""
    return (f" (the readable part of {first} ends first; other channels go on to "
            f"{(max(ends.values()) - t_ref) * 1e-9:.1f} s)")
