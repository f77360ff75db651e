"""Passes, drum roles and which revolutions count as cutting, from the face position alone.

A pass is a run of travel in one direction along the face (the machine reverses at the
gate ends); the drum at the front in the travel direction leads (ranged to the roof),
the other trails (at the floor). A pass may start with a sump-in: the machine runs at
reduced speed along the snake while the web engagement tapers in, so the leading drum
cuts the full web only once the machine reaches cutting speed and the trailing drum one
drum spacing later (it follows the snake at that distance). The pick-failure detector
works on full-web revolutions and on the late sump-in, whose engaged share of the web
(:attr:`RevolutionRoles.engagement`) tells which lines, and so which lost picks, it
sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from model.params import ShearerParams

from .revolutions import Revolutions

__all__ = ["Pass", "RevolutionRoles", "find_passes", "roles_of"]

#: Haulage speed below which the machine counts as stopped, over the cutting speed [-].
STOPPED_FRACTION = 0.2
#: A sump-in: slower than this share of the cutting speed ...
SUMP_FRACTION = 0.7
#: ... for longer than this at the start of a pass [s].
SUMP_MIN_S = 20.0
#: A drum cuts when its mean torque exceeds this share of the rated drum torque [-] ...
CUTTING_TORQUE_FRACTION = 0.15
#: ... and is in the coal at all above this share (the first lines of a sump-in, which
#: the out-of-seam detector watches too and learns the sump-in's baseline on) [-]. A
#: free-running drum's drag reads 0.1-0.3 % (median between passes, simulated shifts
#: 1, 11, 20, 25); at 4 % the baseline of a sump-in that met rock in its first lines was
#: learned on the rock (tuning shift 11, fresh shift 25: episodes 0.21-0.23 m deep
#: missed), at 1 % both are found and no episode is added on the tuning and
#: development shifts.
TOUCHING_TORQUE_FRACTION = 0.01
#: Steady cutting: the torque is at least this share of its local median [-] ...
STEADY_TORQUE_FRACTION = 0.8
#: ... over this many cutting revolutions either side.
STEADY_HALF_WINDOW = 15
#: Steady speed: the haulage speed changes by less than this share of the cutting speed
#: from the revolution before to the one after (a speed ramp changes every pick's chip
#: within the turn, and that trend leaks into the drum orders) [-].
STEADY_SPEED_CHANGE = 0.04
#: Revolutions left out when a drum starts cutting after a pause (entry into the coal:
#: the chips of steady cutting build up over about a drum radius of travel) [-] ...
ENTRY_REVS = 10
#: ... a pause being at least this long without cutting [s].
ENTRY_PAUSE_S = 10.0


@dataclass(frozen=True, slots=True)
class Pass:
    """One run along the face in one direction."""

    index: int
    direction: int            # +1 towards +x (right drum leads), -1 back
    start_ns: int
    end_ns: int
    face_start_m: float
    face_end_m: float
    full_web_face_m: float    # face position where the leading drum cuts the full web

    @property
    def leading(self) -> str:
        return "right" if self.direction > 0 else "left"

    @property
    def trailing(self) -> str:
        return "left" if self.direction > 0 else "right"


@dataclass(frozen=True, slots=True)
class RevolutionRoles:
    """Per revolution of one drum (arrays ``(n,)``)."""

    pass_index: NDArray[np.int64]   # -1 outside any pass
    direction: NDArray[np.int64]    # +1 / -1, 0 while stopped
    leading: NDArray[np.bool_]
    cutting: NDArray[np.bool_]      # valid turn, moving, loaded
    full_web: NDArray[np.bool_]     # cutting and past the sump-in
    steady: NDArray[np.bool_]       # full web, at working speed, load near its local level
    even_speed: NDArray[np.bool_]   # in the coal (light loads too), speed not ramping
    slow: NDArray[np.bool_]         # below the sump-in speed share of the cutting speed
    #: Share of the web the drum engages, from the snake (1 at full web, 0 outside a
    #: pass): it tapers in linearly over ``[shift].snake_length`` up to where the drum
    #: cuts the full web.
    engagement: NDArray[np.float64]


def drum_spacing_m(params: ShearerParams) -> float:
    """Distance between the drum axes along the face, upper bound ``2 (P + L_r)`` [m]."""
    return 2.0 * (params.chassis.P + params.arm.L_r)


def rated_drum_torque(params: ShearerParams) -> float:
    """Rated cutter motor torque at the drum: rated power over nominal drum speed [N m]."""
    return params.cutter_motor.rated_power / params.drum.speed


def find_passes(t_ns: NDArray[np.int64], face_m: NDArray[np.float64],
                params: ShearerParams) -> list[Pass]:
    """Split the shift into passes from the face position (odometry) of the estimate."""
    if t_ns.shape[0] < 2:
        return []
    v_cut = params.haulage.cut_speed
    # Speed over 1 s windows (odometry is smooth; its derivative per sample is noisy).
    step_s = float(np.median(np.diff(t_ns))) * 1e-9
    w = max(1, round(1.0 / step_s))
    v = np.zeros_like(face_m)
    if face_m.shape[0] > w:
        v[w:] = (face_m[w:] - face_m[:-w]) / (w * step_s)
        v[:w] = v[w]
    moving = np.abs(v) > STOPPED_FRACTION * v_cut
    sign = np.sign(v).astype(np.int64) * moving
    idx = np.flatnonzero(moving)
    passes: list[Pass] = []
    if idx.size == 0:
        return passes
    # A pass ends where the direction of travel reverses.
    flips = np.flatnonzero(np.diff(sign[idx]) != 0)
    bounds = np.concatenate(([0], flips + 1, [idx.size]))
    for k in range(bounds.size - 1):
        a, b = idx[bounds[k]], idx[bounds[k + 1] - 1]
        direction = int(sign[a])
        seg_v = np.abs(v[a:b + 1])
        slow = seg_v < SUMP_FRACTION * v_cut
        # The sump-in: from the pass start until the machine first reaches cutting speed.
        first_fast = int(np.argmax(~slow)) if (~slow).any() else seg_v.size - 1
        sump_s = (t_ns[a + first_fast] - t_ns[a]) * 1e-9
        full_web = float(face_m[a + first_fast]) if sump_s > SUMP_MIN_S else float(face_m[a])
        passes.append(Pass(len(passes), direction, int(t_ns[a]), int(t_ns[b]),
                           float(face_m[a]), float(face_m[b]), full_web))
    return passes


def roles_of(revs: Revolutions, passes: list[Pass], params: ShearerParams) -> RevolutionRoles:
    """The role of each revolution of a drum and whether it cuts the full web."""
    n = revs.n
    t = revs.t_mid_ns
    pass_index = np.full(n, -1, dtype=np.int64)
    direction = np.zeros(n, dtype=np.int64)
    full_web = np.zeros(n, dtype=bool)
    engagement = np.zeros(n)
    spacing = drum_spacing_m(params)
    snake = max(params.shift.snake_length, 1e-3)
    for p in passes:
        m = (t >= p.start_ns) & (t <= p.end_ns)
        pass_index[m] = p.index
        direction[m] = p.direction
        lead = (p.direction > 0) == (revs.drum == "right")
        start = p.full_web_face_m
        if not lead and p.full_web_face_m != p.face_start_m:
            start = p.full_web_face_m + p.direction * spacing
        full_web[m] = p.direction * (revs.face_m[m] - start) >= 0.0
        to_go = p.direction * (start - revs.face_m[m]) if p.full_web_face_m != p.face_start_m \
            else np.zeros(int(m.sum()))
        engagement[m] = np.clip(1.0 - to_go / snake, 0.0, 1.0)
    v_cut = params.haulage.cut_speed
    moving = (np.sign(revs.haul_m_s) == direction) & (
        np.abs(revs.haul_m_s) > STOPPED_FRACTION * v_cut)
    load = np.abs(revs.mean["T_c"])
    touching = revs.valid & moving & (direction != 0) & (
        load > TOUCHING_TORQUE_FRACTION * rated_drum_torque(params))
    cutting = touching & (load > CUTTING_TORQUE_FRACTION * rated_drum_torque(params))
    leading = (direction > 0) == (revs.drum == "right")
    fast = np.abs(revs.haul_m_s) >= SUMP_FRACTION * v_cut
    v = revs.haul_m_s
    dv = np.full(n, np.inf)
    if n >= 3:
        dv[1:-1] = np.abs(v[2:] - v[:-2])
    even = touching & (dv <= STEADY_SPEED_CHANGE * v_cut)
    steady = (even & cutting & full_web & fast
              & _near_local_level(np.abs(revs.mean["T_c"]), cutting)
              & ~_entries(revs.t_mid_ns, cutting))
    return RevolutionRoles(pass_index, direction, leading & (direction != 0), cutting,
                           cutting & full_web, steady, even, ~fast, engagement)


def _entries(t_ns: NDArray[np.int64], cutting: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The first :data:`ENTRY_REVS` cutting revolutions after each pause in cutting."""
    idx = np.flatnonzero(cutting)
    out = np.zeros(cutting.shape[0], dtype=bool)
    if idx.size == 0:
        return out
    gaps = np.diff(t_ns[idx]) * 1e-9 > ENTRY_PAUSE_S
    starts = np.concatenate(([0], np.flatnonzero(gaps) + 1))
    for s0 in starts:
        out[idx[s0:s0 + ENTRY_REVS]] = True
    return out


def _near_local_level(load: NDArray[np.float64], cutting: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Revolutions whose load is not far below the median of their cutting neighbours.

    Keeps the drum out of its entry into the coal (load still building) and the run-out
    before a stop, whose chips are not those of steady cutting.
    """
    idx = np.flatnonzero(cutting)
    out = np.zeros(load.shape[0], dtype=bool)
    if idx.size == 0:
        return out
    x = load[idx]
    w = STEADY_HALF_WINDOW
    padded = np.pad(x, w, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1)
    med = np.median(windows, axis=1)
    out[idx] = x >= STEADY_TORQUE_FRACTION * med
    return out
