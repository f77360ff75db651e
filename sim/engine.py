"""The simulation loop: integrate in blocks, hand each block to a consumer.

:func:`run` is the engine: it builds the face, the lacing and the start state, then
integrates the scenario block by block (``[simulation].block`` seconds in one compiled
call into a preallocated buffer, so memory does not grow with the duration) and gives
each block's 1 kHz record to ``on_block``. Passes start at block boundaries: at a pass
start the travel direction is set, the coal of the new web gets a new hardness field,
the bench is reset and the pick state re-armed.

Random streams are independent children of one :class:`numpy.random.SeedSequence` of
the seed (geology, hardness, chip breakage, sensor noise, the ideal machine's strain
gains, skid friction), so a seed and a machine (:func:`sim.machine.draw_machine`, its
own stream) fix every byte of the output. The run integrates the machine's true
parameters; the skid friction follows the face's friction field and drifts with time
unless the machine is the ideal one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from model.lacing import Lacing, build_lacing
from model.params import ShearerParams

from . import _kernels as kern
from .events import ContactTracker, TruthEvent
from .geology import build_face, hardness_profile, random_bands
from .machine import (
    DEFAULT_MACHINE,
    Machine,
    draw_machine,
    friction_drift,
    friction_field,
    pack_constants,
    rest_state,
    true_strain_gains,
)
from .scenarios import PassSpec, Scenario

__all__ = ["Block", "RunResult", "Streams", "machine_gains", "run"]

_NO_FRONT = -1.0e12
_DRUM_INDEX = {"left": 0, "right": 1}


@dataclass(frozen=True, slots=True)
class Block:
    """One integrated block: global step ``n0`` and the record rows (``REC_NAMES``)."""

    n0: int
    rec: np.ndarray
    pass_index: int
    started: tuple[TruthEvent, ...]
    ended: tuple[TruthEvent, ...]
    turnaround: bool


@dataclass(slots=True)
class RunResult:
    """What a run leaves besides its blocks."""

    scenario: Scenario
    gains: np.ndarray
    lacing: Lacing
    machine: Machine
    events: list[TruthEvent] = field(default_factory=list)
    n_steps: int = 0
    #: each drum's pick wear at the end (0..1), for the next shift of a sequence
    final_wear: tuple[float, float] = (0.0, 0.0)


@dataclass(slots=True)
class Streams:
    """The independent random streams of one seed."""

    geology: np.random.Generator
    hardness: np.random.Generator
    chip: np.random.Generator
    noise: np.random.Generator
    gains: np.random.Generator
    friction: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> Streams:
        children = np.random.SeedSequence(seed).spawn(6)
        return cls(*(np.random.default_rng(c) for c in children))


ProgressFn = Callable[[float, float], None]


def _pick_lost_times(scenario: Scenario, lacing: Lacing) -> np.ndarray:
    lost = np.full((2, lacing.n_picks), np.inf)
    for f in scenario.pick_failures:
        if not 0 <= f.pick_index < lacing.n_picks:
            raise ValueError(f"pick index {f.pick_index} outside 0..{lacing.n_picks - 1}")
        d = _DRUM_INDEX[f.drum]
        lost[d, f.pick_index] = min(lost[d, f.pick_index], f.t_s)
    return lost


def _start_pass(spec: PassSpec, z: np.ndarray, params: ShearerParams, *, face_rows: np.ndarray,
                lacing: Lacing, pk: np.ndarray, s_last: np.ndarray, ps: np.ndarray) -> None:
    """Arm a pass: direction, fronts, snake, bench and pick state (see :class:`PassSpec`)."""
    pv = params.plant_vector()
    R = params.drum.radius
    direction = spec.direction
    X_l, _, X_r, _ = kern.drum_centres(z, pv)
    s = (direction * X_l, direction * X_r)
    ps[kern.P_DIR] = direction
    for d, key in ((0, kern.P_FRONT_L), (1, kern.P_FRONT_R)):
        ps[key] = _NO_FRONT if spec.front_gap_m is None else s[d] + R + spec.front_gap_m
        s_last[d, :] = s[d]
    lead = 1 if direction > 0 else 0
    ps[kern.P_SNAKE_S0] = s[lead]
    ps[kern.P_SNAKE_LEN] = spec.snake_length_m
    ps[kern.P_BENCH_IDX] = -1.0
    for d in range(2):
        theta = z[kern.Z_Q + 5 + d] + lacing.phase_rad
        pk[kern.K_PREV, d] = direction * np.cos(theta)
    pk[kern.K_ACTIVE] = 0.0
    pk[kern.K_FEED] = 0.0
    pk[kern.K_MULT] = 1.0
    face_rows[kern.F_BENCH] = face_rows[kern.F_ROOF_PLAN] - params.drum.diameter


def _command_table(scenario: Scenario) -> np.ndarray:
    cmd = np.zeros((len(scenario.commands), kern.N_CMD_COLS))
    for i, c in enumerate(scenario.commands):
        cmd[i] = (c.t_s, c.v_cmd_m_s, float(c.drum_left_on), float(c.drum_right_on), c.bias_n)
    return cmd


def machine_gains(machine: Machine, params: ShearerParams, seed: int) -> np.ndarray:
    """The strain gains of ``machine`` in a run of ``seed`` (the ideal one draws them from
    the seed, :func:`sim.machine.ideal_machine`)."""
    if machine.strain_gains is not None:
        return np.array(machine.strain_gains)
    return true_strain_gains(params, Streams.from_seed(seed).gains)


def run(scenario: Scenario, params: ShearerParams, on_block: Callable[[Block], None], *,
        machine: Machine | None = None, epoch_ns: int = 0, progress: ProgressFn | None = None,
        kernel: Callable[..., None] | None = None) -> RunResult:
    """Integrate ``scenario`` and give every block to ``on_block`` (in time order).

    ``params`` is the parameter file (the catalogue machine); ``machine`` the machine
    that runs (default: :func:`sim.machine.draw_machine` of :data:`DEFAULT_MACHINE`),
    whose true parameters the physics integrates. ``kernel`` replaces
    :func:`sim._kernels.integrate_block` (the tests pass its NumPy twin). The block's
    ``rec`` is a view into a reused buffer: consume it in ``on_block``.
    """
    if machine is None:
        machine = draw_machine(params, DEFAULT_MACHINE)
    gains = machine_gains(machine, params, scenario.seed)
    params = machine.params
    dt = params.simulation.step
    step_ns = round(dt * 1e9)
    integrate = kern.integrate_block if kernel is None else kernel
    streams = Streams.from_seed(scenario.seed)
    bands = scenario.bands if scenario.bands is not None else random_bands(params,
                                                                           streams.geology)
    face = build_face(params, bands, streams.geology)
    lacing = build_lacing(params.drum)
    pv = params.plant_vector()
    cv = pack_constants(params)
    cv[kern.C_GX0] = face.x0_m
    cv[kern.C_GDX] = face.dx_m
    if machine.friction_varies:
        cv[kern.C_MU_FIELD] = 1.0
        face.rows[kern.F_MU] = friction_field(face.rows.shape[1], params, streams.friction)
    drift = friction_drift(None, 0.0, params, streams.friction)
    theta_d0 = (float(streams.geology.uniform(0, 2 * math.pi)),
                float(streams.geology.uniform(0, 2 * math.pi)))
    z = rest_state(params, face, scenario.x0_m, scenario.passes[0].direction, theta_d0)
    lac_cos = np.cos(lacing.phase_rad)
    lac_sin = np.sin(lacing.phase_rad)
    lost = _pick_lost_times(scenario, lacing)
    pk = np.zeros((kern.N_PK, 2, lacing.n_picks))
    s_last = np.zeros((2, lacing.n_lines))
    ps = np.zeros(kern.N_PS)
    wear = np.array(scenario.initial_wear, dtype=np.float64)
    cmd = _command_table(scenario)
    block_steps = max(1, round(params.simulation.block / dt))
    rec = np.zeros((block_steps, kern.N_REC))
    n_rand = lacing.n_picks * (math.ceil(block_steps * dt * cv[kern.C_SYNC] / (2 * math.pi)) + 2)
    rnd_idx = np.zeros(2, dtype=np.int64)
    n_total = round(scenario.duration_s / dt)
    pass_steps = [round(p.t_start_s / dt) for p in scenario.passes] + [n_total]
    tracker = ContactTracker(params, epoch_ns, step_ns)
    result = RunResult(scenario, gains, lacing, machine)
    failures = sorted(scenario.pick_failures, key=lambda f: f.t_s)
    f_next = 0
    for p_index, spec in enumerate(scenario.passes):
        n_start, n_end = pass_steps[p_index], min(pass_steps[p_index + 1], n_total)
        if n_start >= n_end:
            continue
        face.rows[kern.F_HARD] = hardness_profile(face.rows.shape[1], params, streams.hardness)
        _start_pass(spec, z, params, face_rows=face.rows, lacing=lacing, pk=pk, s_last=s_last,
                    ps=ps)
        n = n_start
        turnaround = p_index > 0
        while n < n_end:
            nb = min(block_steps, n_end - n)
            rnd = streams.chip.standard_normal((2, n_rand))
            rnd_idx[:] = 0
            block_rec = rec[:nb]
            # the friction drift, linear over the block between its values at the ends
            drift_end = friction_drift(drift, nb * dt, params, streams.friction)
            cv[kern.C_MU_D0] = drift
            cv[kern.C_MU_D1] = (drift_end - drift) / nb
            drift = drift_end
            integrate(z, n, nb, pv, cv, face.rows, ps, lac_cos, lac_sin, lacing.line_of_pick,
                      lacing.line_width_m, lacing.line_start_m, lost, pk, s_last, rnd,
                      rnd_idx, wear, cmd, block_rec)
            if not np.all(np.isfinite(z)):
                raise FloatingPointError(
                    f"scenario {scenario.name!r}: the integration diverged near "
                    f"t = {(n + nb) * dt:.3f} s")
            started, ended = tracker.update(n, block_rec)
            x_col = block_rec[:, 0]
            while f_next < len(failures) and round(failures[f_next].t_s / dt) < n + nb:
                f = failures[f_next]
                k = min(max(round(f.t_s / dt) - n, 0), nb - 1)
                ev = TruthEvent("pick_failure", f.drum, epoch_ns + round(f.t_s / dt) * step_ns,
                                float(x_col[k]), extra={
                                    "pick_index": f.pick_index,
                                    "pick_angle_rad": float(lacing.phase_rad[f.pick_index])})
                started.append(ev)
                f_next += 1
            started.sort(key=lambda e: e.start_time_ns)
            result.events.extend(started)
            on_block(Block(n, block_rec, p_index, tuple(started), tuple(ended), turnaround))
            turnaround = False
            n += nb
            if progress is not None:
                progress(n * dt, n_total * dt)
    result.events.extend(tracker.close_all())
    # every event object is in the list once (ended ones were appended when they started)
    seen: set[int] = set()
    unique = []
    for ev in result.events:
        if id(ev) not in seen:
            seen.add(id(ev))
            unique.append(ev)
    result.events = sorted(unique, key=lambda e: (e.start_time_ns, e.kind, e.drum))
    result.n_steps = n_total
    result.final_wear = (float(wear[0]), float(wear[1]))
    return result
