"""Both detectors over a shift, and their findings as report events.

Out-of-seam detection runs first: rock in a drum moves its load round the drum and
changes its mean torque, so revolutions in an out-of-seam episode (and
:data:`SEAM_MARGIN_REVS` either side) are kept from the pick-failure detector, whose
imbalance is normalised by that torque. Pick-failure detection then uses full-web
cutting at working speed (:mod:`report.passes`) and the late sump-in before it, where
the drum engages at least :attr:`PickSettings.sump_engagement` of the web: picks lost at
a face end are told apart there by their time (:func:`report.picks.detect_pick_failures`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from model.params import ShearerParams

from .passes import RevolutionRoles
from .picks import PickFailure, PickSettings, detect_pick_failures, imbalance, imbalance3
from .revolutions import Revolutions
from .seam import SeamEpisode, SeamFeatures, SeamSettings, detect_out_of_seam
from .signature import LacingPicks

__all__ = ["EVENT_KINDS", "Detections", "ReportEvent", "detect"]

EVENT_KINDS = ("pick_failure", "out_of_seam")
SEAM_MARGIN_REVS = 5


@dataclass(slots=True)
class ReportEvent:
    """One finding, in the shape of the report's JSON ``events`` entries."""

    kind: str
    drum: str
    start_time_ns: int
    end_time_ns: int | None
    face_start_m: float
    face_end_m: float | None
    confidence: float
    detected_time_ns: int
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": self.kind,
            "drum": self.drum,
            "start_time_ns": int(self.start_time_ns),
            "end_time_ns": None if self.end_time_ns is None else int(self.end_time_ns),
            "face_start_m": round(float(self.face_start_m), 3),
            "face_end_m": None if self.face_end_m is None else round(float(self.face_end_m), 3),
            "confidence": round(float(self.confidence), 4),
            "detected_time_ns": int(self.detected_time_ns),
        }
        out.update(self.extra)
        return out


@dataclass(slots=True)
class Detections:
    """The events and the per-revolution series behind them (for figures and tables)."""

    events: list[ReportEvent]
    imbalance: dict[str, NDArray[np.complex128]]
    pick_usable: dict[str, NDArray[np.bool_]]
    imbalance_sigma: dict[str, float]
    seam_score: dict[str, NDArray[np.float64]]
    picks: dict[str, list[PickFailure]]
    episodes: list[SeamEpisode]


def detect(revs: dict[str, Revolutions], roles: dict[str, RevolutionRoles],
           features: dict[str, SeamFeatures], params: ShearerParams, lacing: LacingPicks,
           *, pick_settings: PickSettings | None = None,
           seam_settings: SeamSettings | None = None, order3: bool = False) -> Detections:
    """Run both detectors; events in time order.

    ``order3``: the estimate carries drum order 3 of the horizontal forces (design
    ``harmonic7-odd``), so a pick-failure step's order-3 part helps tell which picks
    were lost (:func:`report.picks.imbalance3`).
    """
    episodes, seam_score = detect_out_of_seam(revs, roles, features, settings=seam_settings)
    events: list[ReportEvent] = []
    for ep in episodes:
        r = revs[ep.drum]
        events.append(ReportEvent(
            "out_of_seam", ep.drum, int(r.t_start_ns[ep.first_rev]),
            None if ep.open_end else int(r.t_end_ns[ep.last_rev]),
            float(r.face_m[ep.first_rev]), None if ep.open_end else float(r.face_m[ep.last_rev]),
            ep.confidence, int(r.t_end_ns[min(ep.first_rev + 1, r.n - 1)]),
            {"contact": ep.contact, "severity": round(ep.severity, 4),
             "load_rise": round(ep.load_rise, 4), "peak_score": round(ep.peak_score, 2),
             "load_direction_change": {"x": round(ep.dx, 4), "y": round(ep.dy, 4)},
             "revolutions": ep.last_rev - ep.first_rev + 1}))
    zs: dict[str, NDArray[np.complex128]] = {}
    usable_all: dict[str, NDArray[np.bool_]] = {}
    sigmas: dict[str, float] = {}
    found: dict[str, list[PickFailure]] = {}
    for drum, r in revs.items():
        ro = roles[drum]
        seam_free = np.ones(r.n, dtype=bool)
        for ep in episodes:
            if ep.drum == drum:
                seam_free[max(0, ep.first_rev - SEAM_MARGIN_REVS):ep.last_rev
                          + SEAM_MARGIN_REVS + 1] = False
        usable = ro.steady & seam_free
        z = imbalance(r, ro, params)
        z3 = imbalance3(r, ro, params) if order3 and r.coef["F_x"].shape[1] > 3 else None
        st = pick_settings or PickSettings()
        sump = (ro.cutting & ro.even_speed & ~ro.full_web & (ro.pass_index >= 0)
                & (ro.engagement >= st.sump_engagement) & seam_free)
        picks, sigma = detect_pick_failures(z, usable, ro.pass_index, drum, lacing, z3=z3,
                                            sump=sump, engagement=ro.engagement,
                                            settings=st)
        zs[drum], usable_all[drum], sigmas[drum], found[drum] = z, usable, sigma, picks
        for pf in picks:
            events.append(ReportEvent(
                "pick_failure", drum, int(r.t_start_ns[pf.onset_rev]), None,
                float(r.face_m[pf.onset_rev]), None, pf.confidence,
                int(r.t_end_ns[pf.detect_rev]),
                {"pick_index": pf.pick_index,
                 "pick_angle_rad": round(pf.angle_rad, 4),
                 "pick_angle_sd_rad": round(_angle_sd(pf), 4),
                 "pick_index_probability": round(pf.pick_index_probability, 3),
                 "candidates": [{"pick_index": j, "probability": round(p, 3)}
                                for j, p in pf.candidates],
                 "imbalance_step": round(pf.share, 5),
                 "glr": round(pf.glr, 1)}))
    events.sort(key=lambda e: (e.start_time_ns, e.kind, e.drum))
    return Detections(events, zs, usable_all, sigmas, seam_score, found, episodes)


def _angle_sd(pf: PickFailure) -> float:
    from .signature import ANGLE_SD_RAD

    noise = pf.sigma_step / max(pf.share, 1e-9) / math.sqrt(2.0)
    return math.hypot(noise, ANGLE_SD_RAD)
