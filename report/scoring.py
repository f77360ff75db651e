"""The report scoring itself against a simulated log's ground truth.

Only for logs that carry it (``shearer.truth`` metadata, key ``events``; see
``sim/recorder.py``), and only after detection: no detector reads it. Matching rules:

- out-of-seam: a true episode is found when a detection of the same drum overlaps it in
  time (:data:`OVERLAP_TOLERANCE_S` either side); a detection is correct when it
  overlaps a true episode of its drum. Face errors compare the start (end) of the true
  episode with the earliest start (latest end) of the detections overlapping it: the
  report ends an episode at a pause of the cutting, the truth does not (the drum stays
  in the rock while the machine stands), so one true episode may be reported in
  pieces. The contact is that of the detection overlapping it most. The acceptance
  subset holds the episodes at least :data:`ACCEPT_LENGTH_M` long and
  :data:`ACCEPT_DEPTH_M` deep.
- pick failure: one detection per lost pick, in time order: a detection of a drum is
  matched to the latest unmatched loss of that drum that started before it was
  detected (within :data:`PICK_TOLERANCE_S`) and at most :data:`PICK_MAX_WAIT_S` before.
  Latency counts the drum's cutting revolutions from the loss to the detection (a pick
  lost while the machine stands is seen only once it cuts again) and the time. A loss
  after the drum's last cutting revolution in the log is not scored (``not_scored``):
  nothing in the data shows it.

Face positions: the truth gives the machine's position on the face; the estimate the
odometry, which starts at zero. The offset between the two frames is the median of
(truth face position - odometry at the same time) over the truth events.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .detect import ReportEvent

__all__ = ["face_offset", "score"]

OVERLAP_TOLERANCE_S = 2.0
ACCEPT_LENGTH_M = 2.0
ACCEPT_DEPTH_M = 0.1
PICK_TOLERANCE_S = 5.0
PICK_MAX_WAIT_S = 3600.0


def face_offset(truth: list[dict[str, Any]], t_ns: NDArray[np.int64],
                face_m: NDArray[np.float64]) -> float:
    """Truth frame minus odometry frame [m] (0 when nothing to compare)."""
    d = []
    for e in truth:
        t, f = e.get("start_time_ns"), e.get("face_start_m")
        if isinstance(t, int) and isinstance(f, int | float) and t_ns[0] <= t <= t_ns[-1]:
            d.append(float(f) - float(np.interp(t, t_ns, face_m)))
    return float(np.median(d)) if d else 0.0


def _stats(x: list[float]) -> dict[str, float | None]:
    if not x:
        return {"median": None, "mean": None, "max": None}
    a = np.asarray(x, dtype=float)
    return {"median": round(float(np.median(a)), 3), "mean": round(float(np.mean(a)), 3),
            "max": round(float(np.max(a)), 3)}


def _ratio(a: int, b: int) -> float | None:
    return None if b == 0 else round(a / b, 4)


def score(events: list[ReportEvent], truth: list[dict[str, Any]], *, offset_m: float,
          end_ns: int, cutting_times: dict[str, NDArray[np.int64]]) -> dict[str, Any]:
    """Recall, precision, latency and face-position errors per event kind."""
    return {
        "face_frame_offset_m": round(offset_m, 3),
        "pick_failure": _score_picks([e for e in events if e.kind == "pick_failure"],
                                     [t for t in truth if t.get("kind") == "pick_failure"],
                                     offset_m, cutting_times),
        "out_of_seam": _score_seam([e for e in events if e.kind == "out_of_seam"],
                                   [t for t in truth if t.get("kind") == "out_of_seam"],
                                   offset_m, end_ns),
    }


def _score_picks(det: list[ReportEvent], truth_all: list[dict[str, Any]], offset_m: float,
                 cutting_times: dict[str, NDArray[np.int64]]) -> dict[str, Any]:
    # A pick lost after its drum's last cutting revolution left no trace in the data.
    def cut_after(t: dict[str, Any]) -> int:
        ct = cutting_times.get(str(t.get("drum")), np.zeros(0, dtype=np.int64))
        return int(np.count_nonzero(ct > int(t["start_time_ns"])))

    truth = [t for t in truth_all if cut_after(t) > 0]
    unseen = [_brief(t) for t in truth_all if cut_after(t) == 0]
    matched: dict[int, int] = {}
    for i in sorted(range(len(det)), key=lambda k: det[k].detected_time_ns):
        e = det[i]
        best = None
        for j, t in enumerate(truth):
            if j in matched.values() or t.get("drum") != e.drum:
                continue
            t0 = int(t["start_time_ns"])
            if t0 - PICK_TOLERANCE_S * 1e9 <= e.detected_time_ns <= t0 + PICK_MAX_WAIT_S * 1e9 \
                    and (best is None or t0 > int(truth[best]["start_time_ns"])):
                best = j
        if best is not None:
            matched[i] = best
    latency_s: list[float] = []
    latency_revs: list[float] = []
    face_err: list[float] = []
    angle_err: list[float] = []
    index_ok = 0
    matches: list[dict[str, Any]] = []
    for i, j in matched.items():
        e, t = det[i], truth[j]
        t0 = int(t["start_time_ns"])
        latency_s.append(max(0.0, (e.detected_time_ns - t0) * 1e-9))
        ct = cutting_times.get(e.drum, np.zeros(0, dtype=np.int64))
        latency_revs.append(float(np.count_nonzero((ct > t0) & (ct <= e.detected_time_ns))))
        face_err.append(abs(e.face_start_m + offset_m - float(t["face_start_m"])))
        err = None
        if "pick_angle_rad" in t:
            d = float(e.extra["pick_angle_rad"]) - float(t["pick_angle_rad"])
            err = abs(math.remainder(d, 2.0 * math.pi))
            angle_err.append(err)
        if e.extra.get("pick_index") == t.get("pick_index"):
            index_ok += 1
        matches.append({"drum": e.drum, "true_start_time_ns": t0,
                        "detected_time_ns": e.detected_time_ns,
                        "latency_s": round(latency_s[-1], 2),
                        "latency_revolutions": latency_revs[-1],
                        "face_error_m": round(face_err[-1], 3),
                        "true_pick_index": t.get("pick_index"),
                        "pick_index": e.extra.get("pick_index"),
                        "angle_error_rad": None if err is None else round(err, 4)})
    n_t, n_d, tp = len(truth), len(det), len(matched)
    return {
        "true": n_t, "detected": n_d, "matched": tp,
        "recall": _ratio(tp, n_t), "precision": _ratio(tp, n_d),
        "latency_s": _stats(latency_s), "latency_revolutions": _stats(latency_revs),
        "face_error_m": _stats(face_err), "angle_error_rad": _stats(angle_err),
        "pick_index_correct": _ratio(index_ok, tp),
        "matches": sorted(matches, key=lambda m: m["true_start_time_ns"]),
        "missed": [_brief(truth[j]) for j in range(n_t) if j not in matched.values()],
        "false": [_brief(det[i].to_json()) for i in range(n_d) if i not in matched],
        "not_scored": unseen,
    }


def _interval(t: dict[str, Any], end_ns: int) -> tuple[int, int]:
    t1 = t.get("end_time_ns")
    return int(t["start_time_ns"]), int(t1) if t1 is not None else end_ns


def _score_seam(det: list[ReportEvent], truth: list[dict[str, Any]], offset_m: float,
                end_ns: int) -> dict[str, Any]:
    tol = int(OVERLAP_TOLERANCE_S * 1e9)
    d_iv = [(e.start_time_ns, e.end_time_ns if e.end_time_ns is not None else end_ns)
            for e in det]

    def overlap(a: tuple[int, int], b: tuple[int, int]) -> int:
        return min(a[1], b[1]) + tol - max(a[0], b[0])

    found: list[int | None] = []
    pieces: list[list[int]] = []
    for t in truth:
        iv = _interval(t, end_ns)
        best: int | None = None
        best_ov = 0
        hits: list[int] = []
        for i, e in enumerate(det):
            if e.drum != t.get("drum"):
                continue
            ov = overlap(iv, d_iv[i])
            if ov > 0:
                hits.append(i)
            if ov > best_ov:
                best, best_ov = i, ov
        found.append(best)
        pieces.append(hits)
    correct = [any(det[i].drum == t.get("drum") and overlap(_interval(t, end_ns), d_iv[i]) > 0
                   for t in truth) for i in range(len(det))]

    def eligible(t: dict[str, Any]) -> bool:
        f0, f1 = t.get("face_start_m"), t.get("face_end_m")
        length = abs(float(f1) - float(f0)) if f0 is not None and f1 is not None else math.inf
        return length >= ACCEPT_LENGTH_M and float(t.get("depth_m", 0.0)) >= ACCEPT_DEPTH_M

    start_err: list[float] = []
    end_err: list[float] = []
    contact_ok = 0
    matches: list[dict[str, Any]] = []
    for t, hit, hits in zip(truth, found, pieces, strict=True):
        if hit is None:
            continue
        e = det[hit]
        first = min(hits, key=lambda i: d_iv[i][0])
        last = max(hits, key=lambda i: d_iv[i][1])
        start_err.append(abs(det[first].face_start_m + offset_m - float(t["face_start_m"])))
        end_e = None
        face_end = det[last].face_end_m
        if t.get("face_end_m") is not None and face_end is not None:
            end_e = abs(face_end + offset_m - float(t["face_end_m"]))
            end_err.append(end_e)
        if e.extra.get("contact") == t.get("contact"):
            contact_ok += 1
        matches.append({"drum": e.drum, "true_start_time_ns": int(t["start_time_ns"]),
                        "depth_m": t.get("depth_m"), "eligible": eligible(t),
                        "detections": len(hits),
                        "face_start_error_m": round(start_err[-1], 3),
                        "face_end_error_m": None if end_e is None else round(end_e, 3),
                        "contact_correct": e.extra.get("contact") == t.get("contact")})
    elig = [k for k, t in enumerate(truth) if eligible(t)]
    found_elig = [k for k in elig if found[k] is not None]
    depths = [float(truth[k].get("depth_m", math.nan)) for k in range(len(truth))
              if found[k] is not None]
    n_found = sum(1 for f in found if f is not None)
    return {
        "true": len(truth), "detected": len(det), "found": n_found,
        "recall": _ratio(n_found, len(truth)),
        "precision": _ratio(sum(correct), len(det)),
        "acceptance_subset": {"true": len(elig), "found": len(found_elig),
                              "recall": _ratio(len(found_elig), len(elig)),
                              "rule": f">= {ACCEPT_LENGTH_M} m long and "
                                      f">= {ACCEPT_DEPTH_M} m deep"},
        "face_start_error_m": _stats(start_err), "face_end_error_m": _stats(end_err),
        "contact_correct": _ratio(contact_ok, n_found),
        "shallowest_found_depth_m": (round(min(depths), 4) if depths else None),
        "matches": matches,
        "missed": [_brief(truth[k]) for k in range(len(truth)) if found[k] is None],
        "false": [_brief(det[i].to_json()) for i in range(len(det)) if not correct[i]],
    }


def _brief(e: dict[str, Any]) -> dict[str, Any]:
    keys = ("kind", "drum", "start_time_ns", "end_time_ns", "face_start_m", "face_end_m",
            "contact", "depth_m", "pick_index")
    return {k: e[k] for k in keys if k in e}
