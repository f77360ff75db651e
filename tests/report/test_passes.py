"""Drum roles per revolution: which turns are in the coal, cutting, in a sump-in."""

from __future__ import annotations

import numpy as np

from model.params import ShearerParams
from report.passes import Pass, rated_drum_torque, roles_of
from report.revolutions import Revolutions

N = 120
PERIOD_NS = 1_350_000_000   # a turn at 4.65 rad/s


def _sump_in(params: ShearerParams, torque_share: np.ndarray) -> tuple[Revolutions, Pass]:
    """The right drum leading a sump-in towards +x at half speed, its mean torque the
    given share of the rated drum torque per turn."""
    t0 = 1_767_592_800_000_000_000
    start = t0 + PERIOD_NS * np.arange(N)
    v = 0.5 * params.haulage.cut_speed
    face = 10.0 + v * PERIOD_NS * 1e-9 * (np.arange(N) + 0.5)
    torque = torque_share * rated_drum_torque(params)
    z = np.zeros(N)
    revs = Revolutions(
        drum="right", first=np.arange(N), last=np.arange(N), t_start_ns=start,
        t_end_ns=start + PERIOD_NS - 1, face_m=face, haul_m_s=np.full(N, v),
        speed_rad_s=np.full(N, params.drum.speed), valid=np.ones(N, dtype=bool),
        mean={"T_c": torque, "F_x": z, "F_y": z, "F_n": z},
        rms={}, peak={}, coef={})
    p = Pass(index=0, direction=1, start_ns=int(start[0]), end_ns=int(start[-1] + PERIOD_NS),
             face_start_m=10.0, face_end_m=float(face[-1]), full_web_face_m=float(face[-1]) + 5)
    return revs, p


def test_the_first_lines_of_a_sump_in_are_in_the_coal(params: ShearerParams) -> None:
    # The out-of-seam detector learns a sump-in's baseline on its "even" turns: a drum
    # entering the coal loads up from nothing, and rock met in its first lines must find
    # a baseline of coal before it. A free-running drum's drag, 0.1-0.3 % of the rated
    # torque on the simulated shifts (median over the turns between passes), is not coal;
    # 2 % is (the tangential load of 1.7 kN where shift 11's and fresh shift 25's roof
    # and floor episodes began, missed while the threshold was 4 %).
    share = np.concatenate([np.full(40, 0.002), np.full(40, 0.02), np.full(40, 0.3)])
    revs, p = _sump_in(params, share)
    ro = roles_of(revs, [p], params)
    even = ro.even_speed[1:-1]                      # the ends have no speed change
    assert not even[:38].any()
    assert even[40:].all()
    assert ro.slow[1:-1].all()
    # cutting proper (the pick detector's turns) starts only with real loads
    assert not ro.cutting[:80].any() and ro.cutting[80:].all()
