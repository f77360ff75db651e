r"""A sequence of shifts of one machine, its state carried from each shift to the next.

``shearer simulate --scenario shift --shifts N`` writes N logs. Each is the ``shift``
scenario (:func:`sim.scenarios.build_scenario`) of its own seed, with what the machine
and the face bring from the shift before (:class:`ShiftState`):

- *picks*: a pick lost stays lost (it is lost from the next shift's start on, a
  :class:`sim.scenarios.PickFailure` at t = 0) until a maintenance break replaces the
  lost picks and the worn ones (every ``maintenance_every`` production shifts, a
  maintenance shift of one roster slot: the crews' usual "two production, one
  maintenance" day);
- *wear*: each drum's pick wear continues from where the last shift left it;
- *the face*: it advances one web per pass cut; the rock bands (seam rolls, washouts)
  are drawn once and shift along the face as it advances, each at its own rate
  (a feature crossing the face at an angle ``a`` moves ``cot a`` metres along it per
  metre of advance), so the same hard ground reappears shift after shift, a little
  further along;
- *time*: shift ``k`` starts one roster slot (``[shift].duration``, or the log's duration
  when longer) after shift ``k - 1``, a maintenance slot later after a break.

Each shift starts at the maingate with a fresh pass (the scenario's start); every log
records its place in the sequence in its ``shearer.scenario`` metadata.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from model.params import ShearerParams

from .errors import ScenarioError
from .geology import Band, random_bands
from .machine import DEFAULT_MACHINE, draw_machine, ideal_machine
from .recorder import SimulationSummary, write_log
from .scenarios import PickFailure, Scenario, build_scenario

__all__ = ["SequenceSettings", "ShiftState", "carry_over", "first_state", "scenario_of",
           "simulate_sequence"]

ProgressFn = Callable[[float, float], None]


@dataclass(frozen=True, slots=True)
class SequenceSettings:
    """How a sequence of shifts is laid out."""

    #: production shifts between maintenance breaks [-] (two production shifts, then a
    #: maintenance shift, three shifts a day)
    maintenance_every: int = 2
    #: spread of the bands' along-face drift per metre of face advance [m/m]: features
    #: cross the face at 45 deg or steeper in most panels (cot 45 deg = 1)
    band_drift_sd: float = 1.0

    def __post_init__(self) -> None:
        if self.maintenance_every < 1:
            raise ValueError(f"maintenance_every must be >= 1, got {self.maintenance_every}")
        if self.band_drift_sd < 0.0:
            raise ValueError(f"band_drift_sd must be >= 0, got {self.band_drift_sd}")


@dataclass(frozen=True, slots=True)
class ShiftState:
    """What the machine and the face bring into a shift."""

    index: int
    start_offset_s: float
    lost_picks: tuple[tuple[str, int], ...]
    wear: tuple[float, float]
    bands: tuple[Band, ...]
    drift_m_per_m: tuple[float, ...]
    advance_m: float
    maintenance_before: bool
    production_since_maintenance: int


def _shift_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, 0x5E0, index]).generate_state(1)[0])


def _drifted(bands: tuple[Band, ...], drift: tuple[float, ...], advance_m: float,
             face_length: float) -> tuple[Band, ...]:
    """The bands after ``advance_m`` of face advance, clipped to the face (those that
    left it dropped)."""
    out = []
    for b, rate in zip(bands, drift, strict=True):
        shift = rate * advance_m
        start, end = max(b.start_m + shift, 0.0), min(b.end_m + shift, face_length)
        if end - start > 0.5 * (b.end_m - b.start_m):
            out.append(dataclasses.replace(b, start_m=start, end_m=end))
    return tuple(out)


def carry_over(state: ShiftState, scenario: Scenario, wear_end: tuple[float, float],
               params: ShearerParams, settings: SequenceSettings) -> ShiftState:
    """The state the next shift starts from, given the shift just simulated.

    Lost picks stay lost and the wear stays, unless a maintenance break falls between
    the two shifts; the face advances one web per pass; the next shift starts one roster
    slot later (two across a maintenance break).
    """
    lost = set(state.lost_picks)
    lost |= {(f.drum, f.pick_index) for f in scenario.pick_failures
             if f.t_s < scenario.duration_s}
    wear = wear_end
    produced = state.production_since_maintenance + 1
    maintenance = produced >= settings.maintenance_every
    slot = max(params.shift.duration, scenario.duration_s)
    offset = state.start_offset_s + slot
    if maintenance:
        lost, wear, produced = set(), (0.0, 0.0), 0
        offset += slot
    advance = state.advance_m + len(scenario.passes) * params.drum.web
    return ShiftState(state.index + 1, offset, tuple(sorted(lost)), wear, state.bands,
                      state.drift_m_per_m, advance, maintenance, produced)


def scenario_of(state: ShiftState, params: ShearerParams, seed: int,
                 duration_s: float | None) -> Scenario:
    """The shift scenario of ``state``: its own seed's shift, with the picks lost before,
    the wear, the drifted bands and the start time carried in."""
    base = build_scenario("shift", params, _shift_seed(seed, state.index), duration_s)
    carried = [PickFailure(0.0, drum, pick) for drum, pick in state.lost_picks]  # type: ignore[arg-type]
    new = [f for f in base.pick_failures if (f.drum, f.pick_index) not in state.lost_picks]
    bands = _drifted(state.bands, state.drift_m_per_m, state.advance_m,
                     params.seam.face_length)
    meta = (("sequence_index", str(state.index)),
            ("sequence_seed", str(seed)),
            ("maintenance_before", str(state.maintenance_before).lower()),
            ("lost_picks_at_start", ",".join(f"{d}:{p}" for d, p in state.lost_picks)),
            ("wear_at_start", f"{state.wear[0]:.6f},{state.wear[1]:.6f}"),
            ("face_advance_m", f"{state.advance_m:.2f}"))
    return dataclasses.replace(base, pick_failures=tuple(carried + new), bands=bands,
                               initial_wear=state.wear, start_offset_s=state.start_offset_s,
                               metadata=meta)


def first_state(params: ShearerParams, seed: int,
                settings: SequenceSettings | None = None) -> ShiftState:
    """The state the first shift starts from: every pick in place, no wear, the face's
    bands drawn from ``seed``."""
    settings = settings or SequenceSettings()
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5E0]))
    bands = random_bands(params, rng)
    drift = tuple(float(x) for x in rng.normal(0.0, settings.band_drift_sd, len(bands)))
    return ShiftState(0, 0.0, (), (0.0, 0.0), bands, drift, 0.0, False, 0)


def simulate_sequence(n_shifts: int, duration_s: float | None, seed: int,
                      params: ShearerParams, out_dir: str | os.PathLike[str], *,
                      machine: int = DEFAULT_MACHINE, ideal: bool = False,
                      overwrite: bool = False, settings: SequenceSettings | None = None,
                      progress: ProgressFn | None = None) -> list[SimulationSummary]:
    """Write ``n_shifts`` logs ``shift-01.mcap``, ... into ``out_dir`` (which must exist),
    all of one machine (number ``machine`` drawn from ``params``, or the ideal one).

    ``progress(done_s, total_s)`` counts simulated time over the whole sequence. Raises
    what :func:`sim.recorder.write_log` raises; logs already written stay (each is
    written atomically).
    """
    if n_shifts < 1:
        raise ScenarioError(f"--shifts must be at least 1, got {n_shifts}")
    settings = settings or SequenceSettings()
    state = first_state(params, seed, settings)
    world = ideal_machine(params) if ideal else draw_machine(params, machine)
    out = Path(out_dir)
    width = max(2, len(str(n_shifts)))
    summaries: list[SimulationSummary] = []
    done_s = 0.0
    for k in range(n_shifts):
        scenario = scenario_of(state, params, seed, duration_s)
        total_s = scenario.duration_s * n_shifts

        def step(done: float, _total: float, base: float = done_s,
                 total: float = total_s) -> None:
            if progress is not None:
                progress(base + done, total)

        summary = write_log(scenario, params, out / f"shift-{k + 1:0{width}d}.mcap",
                            machine=world, overwrite=overwrite, progress=step)
        summaries.append(summary)
        done_s += scenario.duration_s
        state = carry_over(state, scenario, summary.final_wear, params, settings)
    return summaries
