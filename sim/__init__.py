"""The shearer simulator: a mechanistic testbed that writes realistic shift logs.

The forces come from mechanisms (paper Sec. 5; physics.md), never from the estimator's
shaping filters: a per-pick milling model of two laced drums cutting a face with
heterogeneous coal and rock bands (:mod:`sim._kernels`, :mod:`sim.geology`,
:mod:`model.lacing`), induction cutter motors, speed-controlled haulage with load control
and load-share bias, hydraulic ranging cylinders under horizon control and spring-damper
skids with Coulomb friction, all driving the exact rigid-body model of :mod:`model.plant`.
Every machine differs from its parameter file within the file's tolerances, and its
transducers carry gain, zero, bias and drift errors (:mod:`sim.machine`; ``ideal``: the
paper's matched world). Sensors sample the simulated physics at their own rates with
COTS noise (:mod:`sim.sensors`); ground truth goes to ``/truth/...`` channels and
metadata.

- :func:`simulate`: named scenario -> MCAP log (what ``shearer simulate`` calls);
- :func:`run`: the engine, block by block, for analyses and tests;
- :func:`build_scenario`, :data:`SCENARIOS`: the scenario definitions
  (:mod:`sim.scenarios`);
- :func:`parse_duration`: ``90s``, ``10min``, ``8h``.
"""

from __future__ import annotations

from .duration import parse_duration
from .engine import Block, RunResult, run
from .errors import DurationError, ScenarioError, SimError
from .geology import Band
from .machine import DEFAULT_MACHINE, Machine, SensorErrors, draw_machine, ideal_machine
from .recorder import SimulationSummary, simulate, write_log
from .scenarios import (
    SCENARIOS,
    Command,
    PassSpec,
    PickFailure,
    Scenario,
    build_scenario,
    default_duration,
)

__all__ = [
    "DEFAULT_MACHINE",
    "SCENARIOS",
    "Band",
    "Block",
    "Command",
    "DurationError",
    "Machine",
    "PassSpec",
    "PickFailure",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "SensorErrors",
    "SimError",
    "SimulationSummary",
    "build_scenario",
    "default_duration",
    "draw_machine",
    "ideal_machine",
    "parse_duration",
    "run",
    "simulate",
    "write_log",
]
