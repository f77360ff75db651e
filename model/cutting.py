r"""Pick-scale pieces of the cutting model shared by the simulator and the report.

The simulator's milling model (``sim/_kernels.py`` :func:`cut_drum`; physics.md
"Cutting mechanics", domain-facts 2.3) and the report's lost-pick templates
(:mod:`report.signature`) use the same chip at the bench and the same edge force, so
they live here, below both.
"""

from __future__ import annotations

from ._jit import kernel

__all__ = ["BREAKOUT_CHIPS", "EDGE_FULL_CHIP_M", "bench_chip", "ramp_integral"]

# Pick-scale constants of the cutting model: physics of a pick, not machine data, so
# [cutting] has no keys for them.

#: Chip thickness at which a pick's edge (rubbing) force is fully built up [m]. The
#: edge force is carried by the part of the tip that is in the coal: a conical tungsten
#: carbide tip about 25 mm across with a cone angle of about 90 deg is buried at a depth
#: of about half its width, so the force grows with the chip over its first ~ 12 mm (at
#: entry, where the milling chip starts from zero, and at the bench) instead of
#: switching on and off with the engagement.
EDGE_FULL_CHIP_M = 0.012

#: Breakout length at a free surface, in chip thicknesses [-]
#: (:func:`bench_chip`). A pick frees a chip by a tensile crack from its
#: tip to the nearest free surface (Evans); for breakout angles of 20-30 deg that crack
#: reaches about 2-3 chip thicknesses ahead, and where in its chip cycle (another chip
#: length) a pick arrives near the bench is random. Once the bench is within that reach
#: the rest of the ligament spalls out to it, so on average the force fades out over
#: the last ~ 4 chip thicknesses of path (~ 0.25 m at 6 m/min).
BREAKOUT_CHIPS = 4.0



@kernel
def ramp_integral(z: float) -> float:
    """Antiderivative of ``clip(z, 0, 1)`` that is zero for ``z <= 0``."""
    if z <= 0.0:
        return 0.0
    if z >= 1.0:
        return z - 0.5
    return 0.5 * z * z


@kernel
def bench_chip(gap: float, h: float, s_up: float, c_up: float, breakout: float) -> float:
    r"""Chip thickness a trailing-drum pick still cuts as it rises to the bench [m].

    The bench is the free surface the leading drum left, ``gap`` above the pick tip
    (negative once the tip is past it). Two mechanisms replace the step to zero that a
    tip-only test (cut while the tip is below the bench) would give:

    - *Chip depth.* The chip is the layer from the tip (radius :math:`R`) inwards to
      the previous pick's path (:math:`R - h`). Layer :math:`u \in [0, h]` inwards of
      the tip lies :math:`u s` lower (``s_up`` = :math:`\sin` of the pick's angle above
      the drum's horizontal, :math:`s > 0` above the axis), so its gap to the bench is
      :math:`\gamma + u s`: the deeper part of the chip reaches the bench after the tip.
    - *Breakout to the free surface.* A pick breaks coal by tensile cracks from its tip
      that run to the nearest free surface (Evans). Once the ligament between a layer
      and the bench, along the pick's path, is shorter than one breakout length
      :math:`\ell_b` = ``breakout`` chip thicknesses, the ligament spalls out to the
      bench instead of forming a full chip. Where in its chip cycle a pick arrives is
      random, so on average the force of that layer falls linearly over the last
      :math:`\ell_b` of path. The tip rises at ``c_up`` (:math:`\cos` of its angle from
      the travel direction) per unit path, so the fall spans the vertical gap
      :math:`L = \ell_b c`.

    Together :math:`h_{eff} = \int_0^h \mathrm{clip}((\gamma + u s)/L, 0, 1)\,du`, in
    closed form through :func:`ramp_integral`. The coal in the ligament still comes away
    (with the last chip), at lower specific energy: relieved cutting next to a free face.
    """
    L = max(breakout * h * c_up, 1e-9)
    z0 = gap / L
    if abs(s_up) * h < 1e-6 * L:
        return h * min(max(z0, 0.0), 1.0)
    z1 = (gap + h * s_up) / L
    return max(L / s_up * (ramp_integral(z1) - ramp_integral(z0)), 0.0)
