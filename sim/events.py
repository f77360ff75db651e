"""Ground-truth events: lost picks and out-of-seam episodes, as they happen.

Out-of-seam episodes are labelled from the simulated cutting itself: an episode of a
drum starts when one of its cutting picks reaches more than ``[faults].contact_min_depth``
into roof or floor rock and ends after ``[faults].contact_gap`` seconds without rock
(longer than a drum revolution, so the thin-chip zone at the top or bottom of the drum
does not split one contact into many). Face positions are the machine's true position
along the face (the chassis CM, ``/truth/state`` ``face_position_m``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from model.params import ShearerParams

from . import _kernels as kern
from .geology import MATERIAL_CODES

__all__ = ["ContactTracker", "TruthEvent"]

_MATERIAL_NAMES = {code: name for name, code in MATERIAL_CODES.items()}
_COL = {name: i for i, name in enumerate(kern.REC_NAMES)}
_DRUMS = ("left", "right")


@dataclass(slots=True)
class TruthEvent:
    """One event of the ``shearer.truth`` metadata list (and of ``/truth/events``)."""

    kind: str
    drum: str
    start_time_ns: int
    face_start_m: float
    end_time_ns: int | None = None
    face_end_m: float | None = None
    extra: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": self.kind,
            "drum": self.drum,
            "start_time_ns": self.start_time_ns,
            "end_time_ns": self.end_time_ns,
            "face_start_m": round(self.face_start_m, 4),
            "face_end_m": None if self.face_end_m is None else round(self.face_end_m, 4),
        }
        out.update(self.extra or {})
        return out


@dataclass(slots=True)
class _Open:
    event: TruthEvent
    depth_m: float
    last_contact_ns: int
    last_face_m: float
    material_code: float


class ContactTracker:
    """Turns the per-step rock penetration of each drum into out-of-seam episodes."""

    def __init__(self, params: ShearerParams, epoch_ns: int, step_ns: int) -> None:
        self._min_depth = params.faults.contact_min_depth
        self._gap_ns = round(params.faults.contact_gap * 1e9)
        self._epoch_ns = epoch_ns
        self._step_ns = step_ns
        self._open: dict[tuple[int, str], _Open] = {}

    def update(self, n0: int, rec: np.ndarray) -> tuple[list[TruthEvent], list[TruthEvent]]:
        """Process a block; return the episodes that started and those that ended in it."""
        started: list[TruthEvent] = []
        ended: list[TruthEvent] = []
        x = rec[:, _COL["x"]]
        for d, drum in enumerate(_DRUMS):
            for contact, depth_col, mat_col in (
                ("roof", kern.R_ROOF + d, kern.R_ROOFMAT + d),
                ("floor", kern.R_FLOOR + d, kern.R_FLOORMAT + d),
            ):
                key = (d, contact)
                depth = rec[:, depth_col]
                hits = np.flatnonzero(depth > self._min_depth)
                if hits.size:
                    # Runs of contact separated by more than the gap (vectorised).
                    gap_steps = self._gap_ns // self._step_ns
                    breaks = np.flatnonzero(np.diff(hits) > gap_steps)
                    firsts = np.concatenate(([0], breaks + 1))
                    lasts = np.concatenate((breaks, [hits.size - 1]))
                    for a, b in zip(firsts, lasts, strict=True):
                        i0, i1 = int(hits[a]), int(hits[b])
                        t0_ns = self._epoch_ns + (n0 + i0) * self._step_ns
                        op = self._open.get(key)
                        if op is not None and t0_ns - op.last_contact_ns > self._gap_ns:
                            ended.append(self._close(key))
                            op = None
                        if op is None:
                            ev = TruthEvent("out_of_seam", drum, t0_ns, float(x[i0]),
                                            extra={"contact": contact})
                            op = _Open(ev, 0.0, t0_ns, float(x[i0]), rec[i0, mat_col])
                            self._open[key] = op
                            started.append(ev)
                        seg = hits[a:b + 1]
                        k = int(seg[np.argmax(depth[seg])])
                        if depth[k] > op.depth_m:
                            op.depth_m = float(depth[k])
                            op.material_code = rec[k, mat_col]
                        op.last_contact_ns = self._epoch_ns + (n0 + i1) * self._step_ns
                        op.last_face_m = float(x[i1])
                op = self._open.get(key)
                t_end_block = self._epoch_ns + (n0 + rec.shape[0] - 1) * self._step_ns
                if op is not None and t_end_block - op.last_contact_ns > self._gap_ns:
                    ended.append(self._close(key))
        return started, ended

    def _close(self, key: tuple[int, str]) -> TruthEvent:
        op = self._open.pop(key)
        ev = op.event
        ev.end_time_ns = op.last_contact_ns
        ev.face_end_m = op.last_face_m
        self._finish(ev, op)
        return ev

    def _finish(self, ev: TruthEvent, op: _Open) -> None:
        extra = dict(ev.extra or {})
        extra["depth_m"] = round(op.depth_m, 4)
        code = round(op.material_code) if math.isfinite(op.material_code) else 0
        extra["material"] = _MATERIAL_NAMES.get(code, "shale")
        ev.extra = extra

    def close_all(self) -> list[TruthEvent]:
        """At the end of the run: episodes still open last to the end (``end`` null)."""
        out = []
        for key in list(self._open):
            op = self._open.pop(key)
            self._finish(op.event, op)
            out.append(op.event)
        return out
