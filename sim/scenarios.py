r"""Named scenarios: deterministic for a seed, built from the machine parameters.

``plain-coal`` (default 600 s)
    The paper's Table 2 conditions (Sec. 6, Fig. 5). The machine stands 60 m along the
    face with the right drum ranged to the roof and the left one to the floor, drums
    stopped and 0.25 m short of the coal. The drums spin up, the haulage accelerates to
    6 m/min in the +x direction, the drums engage (right leading at the roof, left
    trailing at the floor, cutting what the leading drum left) and cut steadily in plain
    coal, homogeneous apart from the hardness heterogeneity and chip-breakage randomness.
    Ten minutes (60 m of face), so that `shearer evaluate`'s steady span of about 575 s
    averages the sensors' noise out of the mean error: over 97 s (a 120 s log) the mean of
    the left cylinder moment transducer's white noise alone moves `F_yl`'s mean error by
    about 9 N sd, 0.03-0.05 % of its mean, against the 0.1 % an unbiased estimator must
    meet; over 575 s by about 4 N.

``shift`` (default 8 h)
    A production shift on a 300 m face, cutting bi-directionally from the maingate: each
    pass sumps in along a 35 m snake at half speed (the web engagement tapers in line by
    line), then cuts at 6 m/min with load control to the far gate, where a 2-4 min
    turnaround stops the machine, re-ranges the arms and reverses it so the leading drum
    swaps sides. Unplanned stops (Poisson, ``[shift].stop_rate``), a crib break with the
    drums off, coal hardness drawn anew for every web, seam undulation that brings roof or
    floor rock (shale or sandstone, 0.05-0.3 m) into the drums on 5-15 % of the face, lost
    picks as a Poisson process (``[faults].lost_pick_rate`` per drum per shift) and slow
    pick wear (``r_n`` rising with the cutting energy).

``calibration`` (default 576 s)
    The manoeuvres of the strain-gauge calibration (docs/calibration.md). (1) Flitting at
    0.3 m/s with the drums off and stopped (no cutting loads) while the haulage drives'
    load-share bias steps through 0, +40, 0, -40, +80, -80, 0, +160, -160, 0 kN (one
    drive +dF, the other -dF, 12 s each, same total force): the chassis strain then
    changes by exactly the change in ``F_hr - F_hl`` (Eq. 24), which fixes ``K_eps_c``.
    (2) The machine stops, the drums spin up, the arms re-range for cutting towards -x (left drum
    leading), and it sumps at half speed into the coal ahead and cuts at 6 m/min for
    150 s; (3) it stops, re-ranges for +x (right drum leading), sumps and cuts again for
    150 s. Each arm thus trails (at the floor, where its axial load is large) in one of
    the two cuts, so the arm strains fix ``K_eps_l`` and ``K_eps_r``; the leading arm,
    ranged up at the roof, carries almost no axial load. The machine's true gains differ
    from nominal (up to +-15 %; drawn with the machine, :func:`sim.machine.draw_machine`,
    or from the seed for the ideal machine).

``demo`` (default 180 s)
    Start-up as in ``plain-coal``, steady cutting, then a lost pick on the leading (right)
    drum at 55 s (it stays lost), a 0.15 m sandstone roof band reached by the leading drum
    at about 85-110 s and a 0.10 m shale floor band reached by the trailing drum at about
    130-155 s: each event stands alone and can be seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from model.params import ShearerParams

from .errors import ScenarioError
from .geology import Band

__all__ = [
    "SCENARIOS",
    "Command",
    "PassSpec",
    "PickFailure",
    "Scenario",
    "build_scenario",
    "default_duration",
]

Drum = Literal["left", "right"]


@dataclass(frozen=True, slots=True)
class Command:
    """From ``t_s`` on: haulage speed reference (signed, +x positive) [m/s], which cutter
    drives run, and the haulage load-share bias ``F_hr - F_hl = 2 bias_n`` [N]."""

    t_s: float
    v_cmd_m_s: float
    drum_left_on: bool
    drum_right_on: bool
    bias_n: float = 0.0


@dataclass(frozen=True, slots=True)
class PassSpec:
    """One web cut in one direction, from ``t_start_s`` (the turnaround belongs to it).

    ``front_gap_m``: a flat coal front that far ahead of both drums' tips when the pass
    starts (a machine that stopped and backed off); ``None``: no front (the web itself
    decides). ``snake_length_m``: the web engagement tapers in over this distance from
    the leading drum's position at the start; 0 means the full web everywhere.
    """

    t_start_s: float
    direction: float
    front_gap_m: float | None = None
    snake_length_m: float = 0.0


@dataclass(frozen=True, slots=True)
class PickFailure:
    """Pick ``pick_index`` of a drum is lost at ``t_s`` (it stops cutting from its next
    engagement on)."""

    t_s: float
    drum: Drum
    pick_index: int


@dataclass(frozen=True, slots=True)
class Scenario:
    """A complete, deterministic run definition."""

    name: str
    duration_s: float
    seed: int
    x0_m: float
    commands: tuple[Command, ...]
    passes: tuple[PassSpec, ...]
    bands: tuple[Band, ...] | None  # None: random bands from [geology]
    pick_failures: tuple[PickFailure, ...] = ()
    description: str = ""
    turnarounds: tuple[float, ...] = field(default=())
    #: each drum's pick wear at the start, 0..1 (a shift of a sequence: sim.sequence)
    initial_wear: tuple[float, float] = (0.0, 0.0)
    #: start after ``[simulation].start_epoch_s`` [s] (a later shift of a sequence)
    start_offset_s: float = 0.0
    #: extra ``shearer.scenario`` metadata (key, value), e.g. the place in a sequence
    metadata: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if not self.commands or self.commands[0].t_s > 0.0:
            raise ScenarioError(f"scenario {self.name!r}: the first command must be at t = 0")
        if not self.passes or self.passes[0].t_start_s != 0.0:
            raise ScenarioError(f"scenario {self.name!r}: the first pass must start at t = 0")
        times = [c.t_s for c in self.commands]
        if times != sorted(times):
            raise ScenarioError(f"scenario {self.name!r}: commands are not in time order")


_DEFAULTS: dict[str, float] = {
    "plain-coal": 600.0,
    "shift": 0.0,        # [shift].duration
    "calibration": 576.0,
    "demo": 180.0,
}

#: The scenario names, in the order ``--help`` lists them.
SCENARIOS: tuple[str, ...] = tuple(_DEFAULTS)

# Start-up script shared by plain-coal and demo (Fig. 5 of the paper).
_DRUMS_ON_S = 1.0
_HAUL_ON_S = 4.0
_FRONT_GAP_M = 0.25
# Calibration cuts: time to re-range both arms for the other direction at
# [hydraulics].ram_rate, the sump at half speed (from moving off, the approach to the
# front included) and the cut at full speed [s]. The arm gains are only as good as the
# estimated mean axial force of the trailing arm, whose error (mostly the haulage force
# noise) averages down as 1/sqrt(cut time): 150 s gives about 0.035 % (seeds 1-6).
_RERANGE_S = 30.0
_SUMP_S = 25.0
_CUT_S = 150.0


def default_duration(name: str, params: ShearerParams) -> float:
    """The default simulated time of a scenario [s]."""
    if name not in _DEFAULTS:
        raise ScenarioError(f"unknown scenario {name!r} (choose from {', '.join(SCENARIOS)})")
    return params.shift.duration if name == "shift" else _DEFAULTS[name]


def _travel(commands: tuple[Command, ...], accel: float, t_end: float) -> float:
    """Distance the ramped speed reference covers from 0 to ``t_end`` [m] (kinematic).

    The speed controller tracks the ramped reference closely; load control only slows
    the machine, so this is an upper bound of the real travel.
    """
    dt = 0.05
    v = 0.0
    x = 0.0
    i = 0
    for k in range(round(t_end / dt)):
        t = k * dt
        while i + 1 < len(commands) and commands[i + 1].t_s <= t:
            i += 1
        target = commands[i].v_cmd_m_s
        v += max(-accel * dt, min(accel * dt, target - v))
        x += v * dt
    return x


def _drum_reach(params: ShearerParams) -> float:
    """Approximate horizontal distance from the chassis CM to a drum axis [m]."""
    return params.chassis.P + params.arm.L_r


def _plain_coal(params: ShearerParams, duration: float, seed: int) -> Scenario:
    v = params.haulage.cut_speed
    commands = (
        Command(0.0, 0.0, False, False),
        Command(_DRUMS_ON_S, 0.0, True, True),
        Command(_HAUL_ON_S, v, True, True),
    )
    return Scenario("plain-coal", duration, seed, 60.0, commands,
                    (PassSpec(0.0, 1.0, front_gap_m=_FRONT_GAP_M),), bands=(),
                    description="Table 2 conditions: start-up, then steady plain-coal cutting")


def _demo(params: ShearerParams, duration: float, seed: int) -> Scenario:
    base = _plain_coal(params, duration, seed)
    x0 = 100.0
    accel = params.drives.haulage_accel
    reach = _drum_reach(params)

    def at(t: float) -> float:
        return _travel(base.commands, accel, t)

    roof_x = x0 + reach + at(85.0)
    floor_x = x0 - reach + at(130.0)
    band_len = 25.0 * params.haulage.cut_speed
    bands = (
        Band(roof_x, roof_x + band_len, "roof", 0.15, "sandstone"),
        Band(floor_x, floor_x + band_len, "floor", 0.10, "shale"),
    )
    failures = (PickFailure(55.0, "right", 12),)
    return Scenario("demo", duration, seed, x0, base.commands, base.passes, bands, failures,
                    description="start-up, lost pick, roof contact, floor contact")


def _calibration(params: ShearerParams, duration: float, seed: int) -> Scenario:
    h = params.haulage
    # The last three steps are the large ones: they carry most of the information on
    # K_eps_c, whose error the arm gains inherit (about one for one).
    levels_kn = (0.0, 40.0, 0.0, -40.0, 80.0, -80.0, 0.0, 160.0, -160.0, 0.0)
    hold = 12.0
    t_bias0 = 20.0
    cmds = [Command(0.0, 0.0, False, False), Command(2.0, h.flit_speed, False, False)]
    for k, level in enumerate(levels_kn):
        cmds.append(Command(t_bias0 + k * hold, h.flit_speed, False, False, level * 1e3))
    t_stop = t_bias0 + len(levels_kn) * hold
    cmds.append(Command(t_stop, 0.0, False, False))
    cmds.append(Command(t_stop + 6.0, 0.0, True, True))
    v_sump, v_cut = h.cut_speed * h.sump_speed_ratio, h.cut_speed
    # Each cut: the machine stands while the arms re-range for the new direction
    # (``_RERANGE_S``), sumps at half speed, then cuts at full speed.
    t_rev = t_stop + 16.0            # stopped: pass towards -x, left drum leading
    t_go = t_rev + _RERANGE_S
    cmds.append(Command(t_go, -v_sump, True, True))
    cmds.append(Command(t_go + _SUMP_S, -v_cut, True, True))
    t_fwd_stop = t_go + _SUMP_S + _CUT_S
    cmds.append(Command(t_fwd_stop, 0.0, True, True))
    t_fwd = t_fwd_stop + 10.0        # stopped: pass towards +x, right drum leading
    t_go = t_fwd + _RERANGE_S
    cmds.append(Command(t_go, v_sump, True, True))
    cmds.append(Command(t_go + _SUMP_S, v_cut, True, True))
    commands = tuple(cmds)
    # Flitting ends short of the coal front; each cut's front lies just ahead of both
    # drums when its pass starts (the machine stands there).
    travel = _travel(commands, params.drives.haulage_accel, t_rev)
    passes = (PassSpec(0.0, 1.0, front_gap_m=travel + _FRONT_GAP_M),
              PassSpec(t_rev, -1.0, front_gap_m=_FRONT_GAP_M),
              PassSpec(t_fwd, 1.0, front_gap_m=_FRONT_GAP_M))
    return Scenario("calibration", duration, seed, 40.0, commands, passes, bands=(),
                    description="flitting with load-share bias steps, then a cut in each "
                    "direction", turnarounds=(t_rev, t_fwd))


def _shift(params: ShearerParams, duration: float, seed: int) -> Scenario:
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5417]))
    h, sh = params.haulage, params.shift
    face = params.seam.face_length
    accel = params.drives.haulage_accel
    x_lo, x_hi = sh.end_margin, face - sh.end_margin
    x0 = x_lo
    t = 0.0
    x = x0
    direction = 1.0
    cmds = [Command(0.0, 0.0, False, False), Command(5.0, 0.0, True, True)]
    passes = [PassSpec(0.0, direction, None, sh.snake_length)]
    turnarounds: list[float] = []
    t = 10.0
    on_break = False

    def ramp(v0: float, v1: float) -> float:
        return abs(v1 - v0) / accel

    while t < duration:
        # Sump-in along the snake at reduced speed, then steady cutting to the far end.
        v_sump = direction * h.cut_speed * h.sump_speed_ratio
        v_cut = direction * h.cut_speed
        cmds.append(Command(t, v_sump, True, True))
        t_sump = sh.snake_length / abs(v_sump) + ramp(0.0, v_sump)
        t += t_sump
        x += direction * sh.snake_length
        remaining = (x_hi - x) if direction > 0 else (x - x_lo)
        cmds.append(Command(t, v_cut, True, True))
        # Unplanned stops and the crib break interrupt the steady cut.
        while remaining > 0.0 and t < duration:
            leg_time = remaining / h.cut_speed
            gap = rng.exponential(3600.0 / sh.stop_rate) if sh.stop_rate > 0 else math.inf
            # The break falls due at break_start, or at the first steady cut after it.
            to_break = max(sh.break_start - t, 0.0) if not on_break else math.inf
            step = min(leg_time, gap, to_break)
            t += step
            remaining -= step * h.cut_speed
            x += direction * step * h.cut_speed
            if step == leg_time:
                break
            if step == to_break:
                on_break = True
                cmds.append(Command(t, 0.0, True, True))
                cmds.append(Command(t + ramp(v_cut, 0.0) + 5.0, 0.0, False, False))
                t += sh.break_duration
                cmds.append(Command(t - 10.0, 0.0, True, True))
            else:
                cmds.append(Command(t, 0.0, True, True))
                t += rng.uniform(sh.stop_min, sh.stop_max)
            remaining -= 0.5 * ramp(v_cut, 0.0) * h.cut_speed
            x += direction * (-0.5 * ramp(v_cut, 0.0) * h.cut_speed)
            cmds.append(Command(t, v_cut, True, True))
        # Turnaround at the gate end: stop, re-range (new pass), reverse.
        cmds.append(Command(t, 0.0, True, True))
        t += ramp(v_cut, 0.0) + 2.0
        x -= direction * 0.5 * ramp(v_cut, 0.0) * h.cut_speed
        direction = -direction
        passes.append(PassSpec(t, direction, None, sh.snake_length))
        turnarounds.append(t)
        t += rng.uniform(sh.turnaround_min, sh.turnaround_max)
    commands = tuple(c for c in cmds if c.t_s < duration)
    passes_t = tuple(p for p in passes if p.t_start_s < duration)
    rate = params.faults.lost_pick_rate * duration / sh.duration
    n_picks = 2 * (params.drum.vane_lines + params.drum.ring_lines)
    failures: list[PickFailure] = []
    for drum in ("left", "right"):
        taken: set[int] = set()
        for _ in range(rng.poisson(rate)):
            pick = int(rng.integers(n_picks))
            if pick in taken:
                continue
            taken.add(pick)
            failures.append(PickFailure(float(rng.uniform(0.0, duration)), drum, pick))
    failures.sort(key=lambda f: f.t_s)
    return Scenario("shift", duration, seed, x0, commands, passes_t, None, tuple(failures),
                    description="bi-directional production shift",
                    turnarounds=tuple(tt for tt in turnarounds if tt < duration))


def build_scenario(name: str, params: ShearerParams, seed: int,
                   duration_s: float | None = None) -> Scenario:
    """The named scenario for ``seed`` (``duration_s`` None: its default).

    Raises
    ------
    ScenarioError
        Unknown name.
    """
    duration = default_duration(name, params) if duration_s is None else duration_s
    builders = {"plain-coal": _plain_coal, "shift": _shift, "calibration": _calibration,
                "demo": _demo}
    return builders[name](params, duration, seed)
