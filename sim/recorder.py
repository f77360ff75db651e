"""Writing a simulated run as a ROS 2 MCAP shift log (data.md).

:func:`simulate` is the library entry point of ``shearer simulate``: it builds the
scenario, runs the engine and streams every block into a :class:`formats.LogWriter`
(atomic: a temporary file renamed into place, nothing left behind on an error). The
metadata records the parameter file (``shearer.params``: the catalogue machine the
estimator is told), the scenario (``shearer.scenario``) and the ground truth
(``shearer.truth``: events, true strain gains, and under ``machine`` the drawn machine and
every transducer error, with ``machine_number`` and ``ideal``). Nothing else in the log
carries the machine's truth. Log times start at ``[simulation].start_epoch_s`` so a seed
and a machine give the same bytes.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from formats import LogWriter, column_names
from model.params import ShearerParams

from .engine import Block, RunResult, Streams, machine_gains, run
from .events import TruthEvent
from .machine import DEFAULT_MACHINE, Machine, draw_machine, ideal_machine
from .scenarios import Scenario, build_scenario
from .sensors import channel_specs

__all__ = ["SimulationSummary", "simulate", "write_log"]

ProgressFn = Callable[[float, float], None]


@dataclass(frozen=True, slots=True)
class SimulationSummary:
    """What :func:`simulate` wrote."""

    path: Path
    scenario: str
    seed: int
    duration_s: float
    messages: int
    events: tuple[dict[str, Any], ...]
    strain_gains: tuple[float, float, float]
    machine: int | None
    ideal: bool
    #: each drum's pick wear at the end of the run (0..1)
    final_wear: tuple[float, float] = (0.0, 0.0)


def _iso(epoch_ns: int) -> str:
    t = _dt.datetime.fromtimestamp(epoch_ns // 1_000_000_000, tz=_dt.UTC)
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def _field_case(msgtype: str) -> dict[str, str]:
    """Lower-case column name -> the type's own spelling (the sensors use the paper's
    ``F_nl``; a ROS 2 field name must be lower case, so a type may spell it ``f_nl``)."""
    return {name.lower(): name for name in column_names(msgtype)}


def _event_message(ev: TruthEvent, phase: str) -> dict[str, Any]:
    detail = ev.to_json()
    for key in ("kind", "drum"):
        detail.pop(key)
    return {"kind": ev.kind, "drum": ev.drum, "phase": phase,
            "detail": json.dumps(detail, sort_keys=True)}


def write_log(scenario: Scenario, params: ShearerParams, out_path: str | os.PathLike[str], *,
              machine: Machine | None = None, overwrite: bool = False,
              progress: ProgressFn | None = None) -> SimulationSummary:
    """Run ``scenario`` on ``machine`` (default: machine :data:`DEFAULT_MACHINE` drawn from
    ``params``) and write the log to ``out_path``.

    Raises
    ------
    formats.errors.OutputExistsError
        ``out_path`` exists and ``overwrite`` is False.
    formats.errors.UnwritableOutputError
        The output cannot be written.
    """
    epoch_ns = round(params.simulation.start_epoch_s + scenario.start_offset_s) * 1_000_000_000
    step_ns = round(params.simulation.step * 1e9)
    path = Path(out_path)
    count = 0
    if machine is None:
        machine = draw_machine(params, DEFAULT_MACHINE)
    streams = Streams.from_seed(scenario.seed)
    gains = machine_gains(machine, params, scenario.seed)
    rng = streams.noise
    specs = channel_specs(machine.params, gains, machine.errors, scenario.x0_m)
    renames = {s.topic: _field_case(s.msgtype) for s in specs}
    with LogWriter(path, overwrite=overwrite) as w:
        channels = [(s, w.add_channel(s.topic, s.msgtype, frame_id=s.frame_id)) for s in specs]
        ev_ch = w.add_channel("/truth/events", "shearer_msgs/msg/Event", frame_id="truth")

        def on_block(block: Block) -> None:
            nonlocal count
            rec = block.rec
            for spec, ch in channels:
                steps = spec.sample_steps(block.n0, rec.shape[0])
                if steps.size == 0:
                    continue
                built = spec.build(rec[steps - block.n0], rng)
                names = renames[spec.topic]
                columns = {names.get(k.lower(), k): v for k, v in built.items()}
                w.write_columns(ch, epoch_ns + steps * step_ns, columns)
                count += steps.size
            if block.turnaround:
                w.write(ev_ch, epoch_ns + block.n0 * step_ns,
                        {"kind": "turnaround", "drum": "", "phase": "instant",
                         "detail": json.dumps({"pass": block.pass_index})})
                count += 1
            for ev in block.started:
                w.write(ev_ch, ev.start_time_ns, _event_message(ev, "start"))
                count += 1
            for ev in block.ended:
                if ev.end_time_ns is not None:
                    w.write(ev_ch, ev.end_time_ns, _event_message(ev, "end"))
                    count += 1

        result: RunResult = run(scenario, params, on_block, machine=machine,
                                epoch_ns=epoch_ns, progress=progress)
        events = [e.to_json() for e in result.events]
        w.add_metadata("shearer.params", {
            "content": json.dumps(params.to_dict(), sort_keys=True),
            "format_version": str(params.format_version),
            "name": params.name,
            "digest": params.digest,
        })
        w.add_metadata("shearer.scenario", {
            "name": scenario.name,
            "seed": str(scenario.seed),
            "duration_s": repr(float(scenario.duration_s)),
            "start_time": _iso(epoch_ns),
            "start_time_ns": str(epoch_ns),
            **dict(scenario.metadata),
        })
        gains_t = tuple(float(g) for g in result.gains)
        w.add_metadata("shearer.truth", {
            "events": json.dumps(events, sort_keys=True),
            "strain_gains": json.dumps(dict(zip(("K_eps_c", "K_eps_l", "K_eps_r"), gains_t,
                                                strict=True)), sort_keys=True),
            "machine": json.dumps(machine.to_json(result.gains), sort_keys=True),
            "machine_number": "" if machine.number is None else str(machine.number),
            "ideal": "true" if machine.ideal else "false",
        })
    return SimulationSummary(path, scenario.name, scenario.seed, scenario.duration_s, count,
                             tuple(events), (gains_t[0], gains_t[1], gains_t[2]),
                             machine.number, machine.ideal, result.final_wear)


def simulate(scenario: str, duration_s: float | None, seed: int, params: ShearerParams,
             out_path: str | os.PathLike[str], *, machine: int = DEFAULT_MACHINE,
             ideal: bool = False, overwrite: bool = False,
             progress: ProgressFn | None = None) -> SimulationSummary:
    """Simulate the named scenario and write its shift log (``shearer simulate``).

    Parameters
    ----------
    scenario : str
        One of :data:`sim.scenarios.SCENARIOS`.
    duration_s : float or None
        Simulated time [s]; None for the scenario's default.
    seed : int
        Fixes the run's random draws (geology, coal, friction field, noise, events): the
        same seed and machine give the same bytes.
    params : ShearerParams
        The machine (:func:`model.params.load_params`).
    out_path : path
        The MCAP log to write.
    machine : int
        The machine number: its true parameters and transducer errors
        (:func:`sim.machine.draw_machine`), the same in every run.
    ideal : bool
        The paper's matched world instead (:func:`sim.machine.ideal_machine`); ``machine``
        is not used.
    overwrite : bool
        Replace an existing file.
    progress : callable, optional
        ``progress(done_s, total_s)`` after every block.

    Raises
    ------
    sim.errors.ScenarioError
        Unknown scenario.
    ValueError
        A negative machine number.
    formats.errors.FormatError
        The output exists (without ``overwrite``) or cannot be written.
    """
    sc = build_scenario(scenario, params, seed, duration_s)
    world = ideal_machine(params) if ideal else draw_machine(params, machine)
    return write_log(sc, params, out_path, machine=world, overwrite=overwrite,
                     progress=progress)
