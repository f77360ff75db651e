r"""Pick lacing of a drum (physics.md "Cutting mechanics", domain-facts 1.2).

Two-start lacing: every cutting line carries two picks 180 deg apart, one on each vane
("pick lacing repeated twice", paper Sec. 6, footnote 3), which is why a healthy drum's
loads hold only even orders of drum speed. ``vane_lines`` lines share the vane part of
the web, ``ring_lines`` finer lines the end ring at the face side. A vane wraps
``vane_wrap`` over the web, which gives each vane line its phase; the end-ring picks are
spread evenly round the ring.

Axial positions ``a0`` are measured from the face side (the end ring, which enters the
coal first when the drum sumps in) towards the goaf side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from model.params import DrumParams

__all__ = ["Lacing", "build_lacing", "pick_orders"]


@dataclass(frozen=True, slots=True)
class Lacing:
    """Pick layout arrays (shapes: picks ``(n_picks,)``, lines ``(n_lines,)``)."""

    phase_rad: np.ndarray      # pick angle relative to the drum reference angle theta_d
    line_of_pick: np.ndarray   # int64 line index of each pick
    line_width_m: np.ndarray   # s_j, the line's share of the web
    line_start_m: np.ndarray   # a0_j, axial start of the line from the face side

    @property
    def n_picks(self) -> int:
        return int(self.phase_rad.shape[0])

    @property
    def n_lines(self) -> int:
        return int(self.line_width_m.shape[0])


def build_lacing(drum: DrumParams) -> Lacing:
    """Lay out ``2 (vane_lines + ring_lines)`` picks from the drum parameters."""
    ring_width = drum.web * drum.ring_fraction
    vane_width = drum.web - ring_width
    s_vane = vane_width / drum.vane_lines
    s_ring = ring_width / drum.ring_lines
    phases: list[float] = []
    lines: list[int] = []
    widths: list[float] = []
    starts: list[float] = []
    for j in range(drum.vane_lines):
        widths.append(s_vane)
        starts.append(ring_width + j * s_vane)
        phi = drum.vane_wrap * (j + 0.5) / drum.vane_lines
        phases += [phi, phi + math.pi]
        lines += [j, j]
    for m in range(drum.ring_lines):
        line = drum.vane_lines + m
        widths.append(s_ring)
        starts.append(m * s_ring)
        phi = math.pi * (m + 0.5) / drum.ring_lines
        phases += [phi, phi + math.pi]
        lines += [line, line]
    return Lacing(
        phase_rad=np.mod(np.array(phases), 2.0 * math.pi),
        line_of_pick=np.array(lines, dtype=np.int64),
        line_width_m=np.array(widths),
        line_start_m=np.array(starts),
    )


def pick_orders(drum: DrumParams) -> tuple[int, ...]:
    r"""The drum orders at which a drum's picks pass, one by one (even orders only: the
    lacing repeats every half turn).

    - the end ring's ``2 ring_lines`` picks, spread evenly round it: order
      :math:`2 n_{ring}`;
    - the vanes' picks, one line every :math:`w / n_{vane}` of drum angle along each
      vane's wrap :math:`w`: a local rate of :math:`2\pi n_{vane} / w` picks a turn
      (35.2 for the built-in drum), which a pattern repeating every half turn puts on
      the even orders either side of it (34 and 36).

    A force whose chips start full at each pick (the trailing drum's, at the leading
    drum's bench) carries these lines (``benchmarks/order_floor.py``).
    """
    rate = 2.0 * math.pi * drum.vane_lines / drum.vane_wrap if drum.vane_wrap > 0 else 0.0
    below = 2 * math.floor(rate / 2.0)
    orders = {2 * drum.ring_lines} if drum.ring_lines > 0 else set()
    if rate > 0:
        orders |= {below, below + 2} - {0}
    return tuple(sorted(orders))
