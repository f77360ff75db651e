"""The pick orders of a lacing (model.lacing.pick_orders) from its pick layout."""

from __future__ import annotations

import dataclasses

import numpy as np

from model.lacing import build_lacing, pick_orders
from model.params import ShearerParams

#: Even drum orders searched for the picks' lines.
ORDERS = np.arange(2, 100, 2)


def _comb(phases: np.ndarray) -> np.ndarray:
    """|sum over picks of exp(i k phi)| at ORDERS: the lines of equal impulses at the
    picks' angles, one a turn each."""
    return np.abs(np.exp(1j * np.outer(ORDERS, phases)).sum(axis=1))


def test_builtin_drum_passes_its_picks_at_orders_16_34_36(params: ShearerParams) -> None:
    assert pick_orders(params.drum) == (16, 34, 36)


def test_pick_orders_are_the_strongest_lines_of_ring_and_vanes(params: ShearerParams) -> None:
    """The ring's picks put their first line at its order, the vanes' their two
    strongest between half and twice their rate (below it: the wrap's envelope, lacing
    orders the designs hold) at the orders either side of it (exact geometry: the
    comb's zeros to 1e-9 of its largest line)."""
    for drum in (params.drum, dataclasses.replace(params.drum, vane_lines=12, vane_wrap=2.0,
                                                  ring_lines=6)):
        lac = build_lacing(drum)
        ring = lac.line_of_pick >= drum.vane_lines
        ring_comb = _comb(lac.phase_rad[ring])
        first_ring = int(ORDERS[np.argmax(ring_comb > 1e-9 * ring_comb.max())])
        vane_comb = _comb(lac.phase_rad[~ring])
        rate = 2 * np.pi * drum.vane_lines / drum.vane_wrap
        below = np.logical_and(0.5 * rate < ORDERS, 2.0 * rate - 2.0 > ORDERS)
        strongest = sorted(int(k) for k in ORDERS[below][np.argsort(vane_comb[below])[-2:]])
        assert set(pick_orders(drum)) == {first_ring, *strongest}, (drum, first_ring, strongest)
