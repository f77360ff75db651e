"""``shearer simulate``: write a simulated shift log (a thin adapter over :func:`sim.simulate`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from formats.atomic import check_paths
from formats.errors import FormatError, OutputExistsError, UnwritableOutputError
from model.errors import ParamsError
from model.params import load_params
from sim import (
    DEFAULT_MACHINE,
    SCENARIOS,
    DurationError,
    ScenarioError,
    SimError,
    default_duration,
    parse_duration,
    simulate,
)

from ._common import fail, library_errors, progress
from .errors import ExitCode
from .main import app

_HELP = (
    "Simulate a longwall shearer and write its sensor log (ROS 2 MCAP).\n\n"
    "Scenarios (deterministic for a seed):\n\n"
    "plain-coal (600 s): the paper's Table 2 conditions: start from standstill, drums spin "
    "up, haulage accelerates to 6 m/min, steady cutting in plain coal, right drum leading.\n\n"
    "shift (8 h): bi-directional passes on a 300 m face with turnarounds, sump-in, load "
    "control, stops, rock bands, lost picks and wear.\n\n"
    "calibration (576 s): flitting with the drums off while the haulage load-share bias is "
    "stepped, then a cut each way: the manoeuvres the strain-gauge calibration needs.\n\n"
    "demo (180 s): start-up, a lost pick, a roof contact and a floor contact.\n\n"
    "The machine is not its parameter file: --machine N draws machine N's true masses, "
    "geometry and transducer errors within the file's tolerances (the same machine for "
    "every seed), and the skid friction varies along the face and drifts. --ideal runs "
    "the matched world instead: the file's machine, perfect transducers, constant friction."
)


@app.command("simulate", help=_HELP)
def simulate_cmd(
    scenario: Annotated[
        str, typer.Option("--scenario", metavar="NAME",
                          help=f"Scenario to simulate: {', '.join(SCENARIOS)} (see above).")
    ] = "demo",
    duration: Annotated[
        str | None,
        typer.Option("--duration", metavar="DUR",
                     help="Simulated time \\[s]: 90s, 10min, 8h or plain seconds "
                          "(default: the scenario's)."),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Random seed of the run (coal, "
                                      "friction, noise, events), >= 0 \\[-].")] = 1,
    machine: Annotated[
        int | None,
        typer.Option("--machine", metavar="N",
                     help=f"Machine number, >= 0: its true parameters and transducer errors "
                          f"(default: {DEFAULT_MACHINE}).")] = None,
    ideal: Annotated[bool, typer.Option(
        "--ideal", help="The matched world: the file's machine, perfect transducers, "
                        "constant friction (not with --machine).")] = False,
    params_file: Annotated[
        Path | None,
        typer.Option("--params", metavar="FILE",
                     help="Machine parameter file (TOML; default: the built-in machine)."),
    ] = None,
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="PATH", help="Log to write (.mcap).")
    ] = Path("shift.mcap"),
    force: Annotated[bool, typer.Option("--force", help="Replace an existing log.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    shifts: Annotated[
        int | None,
        typer.Option("--shifts", metavar="N", min=1,
                     help="With --scenario shift: N shifts of one machine whose state "
                     "carries over (lost picks, wear, the face, start times); -o is then "
                     "a directory for shift-01.mcap, ..."),
    ] = None,
) -> None:
    if seed < 0:
        fail(f"--seed must be >= 0, got {seed}", ExitCode.USAGE)
    if machine is not None and machine < 0:
        fail(f"--machine must be >= 0, got {machine}", ExitCode.USAGE)
    if machine is not None and ideal:
        fail("--machine and --ideal exclude each other (the ideal machine is the file's)",
             ExitCode.USAGE)
    if shifts is not None:
        _sequence(scenario, duration, seed, params_file, output, shifts, force=force,
                  quiet=quiet, machine=DEFAULT_MACHINE if machine is None else machine,
                  ideal=ideal)
        return
    try:
        duration_s = None if duration is None else parse_duration(duration)
    except DurationError as err:
        fail(str(err), ExitCode.USAGE)
    with library_errors():
        check_paths([("parameter file", params_file)], [output])
    try:
        params = load_params(params_file)
    except ParamsError as err:
        fail(str(err), ExitCode.BAD_INPUT)
    try:
        total_s = default_duration(scenario, params) if duration_s is None else duration_s
    except ScenarioError as err:
        fail(str(err), ExitCode.USAGE)
    if output.exists() and not force:
        fail(f"{output}: exists (use --force to replace it)", ExitCode.USAGE)
    try:
        with progress(f"simulating {scenario}", total_s, quiet=quiet) as update:
            simulate(scenario, duration_s, seed, params, output, overwrite=force,
                     machine=DEFAULT_MACHINE if machine is None else machine, ideal=ideal,
                     progress=update)
    except OutputExistsError as err:
        fail(f"{err} (use --force to replace it)", ExitCode.USAGE)
    except ScenarioError as err:
        fail(str(err), ExitCode.USAGE)
    except (UnwritableOutputError, OSError) as err:  # missing directory, disk full, ...
        fail(str(err), ExitCode.USAGE)
    except FormatError as err:
        fail(str(err), ExitCode.BAD_INPUT)
    except SimError as err:
        fail(str(err), ExitCode.BAD_INPUT)


def _sequence(scenario: str, duration: str | None, seed: int, params_file: Path | None,
              output: Path, shifts: int, *, force: bool, quiet: bool, machine: int,
              ideal: bool) -> None:
    """``--shifts N``: a sequence of shifts into the directory ``output``."""
    from sim.sequence import simulate_sequence

    if scenario != "shift":
        fail(f"--shifts needs --scenario shift, got {scenario!r}", ExitCode.USAGE)
    try:
        duration_s = None if duration is None else parse_duration(duration)
    except DurationError as err:
        fail(str(err), ExitCode.USAGE)
    try:
        params = load_params(params_file)
    except ParamsError as err:
        fail(str(err), ExitCode.BAD_INPUT)
    if output.exists() and not output.is_dir():
        fail(f"{output}: exists and is not a directory (--shifts writes a directory)",
             ExitCode.USAGE)
    try:
        output.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        fail(f"{output}: cannot create the directory: {err.strerror or err}", ExitCode.USAGE)
    total_s = (default_duration(scenario, params) if duration_s is None else duration_s)
    try:
        with progress(f"simulating {shifts} shifts", total_s * shifts, quiet=quiet) as update:
            simulate_sequence(shifts, duration_s, seed, params, output, overwrite=force,
                              machine=machine, ideal=ideal, progress=update)
    except OutputExistsError as err:
        fail(f"{err} (use --force to replace it)", ExitCode.USAGE)
    except (UnwritableOutputError, OSError) as err:
        fail(str(err), ExitCode.USAGE)
    except (ScenarioError, FormatError, SimError) as err:
        fail(str(err), ExitCode.BAD_INPUT)
