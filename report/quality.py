"""What the estimate says about its own log: damage, dropouts, clock trouble, divergence.

``shearer estimate`` writes its findings into the estimate's metadata (JSON strings;
``estimator.pipeline._audit_metadata``) and flags prediction-only steps in the ``gap``
column. The report carries them on, so a report made from a damaged or diverged
estimate says so in its JSON, its page, its timeline and its exit code, whether it ran
the estimate itself or was given one.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["EstimateQuality", "TimeWindow", "estimate_quality", "gap_windows"]

_NS = 1_000_000_000
#: gaps shorter than this are a late sample, not a dropout worth listing [s]
MIN_GAP_S = 0.5
MAX_LISTED = 50


@dataclass(frozen=True, slots=True)
class TimeWindow:
    """A stretch of the estimate [ns] and what happened there."""

    start_ns: int
    end_ns: int
    what: str


@dataclass(slots=True)
class EstimateQuality:
    """The estimate's own findings, for the report's JSON, page, figures and exit code."""

    document: dict[str, Any]
    warnings: list[str] = field(default_factory=list)
    #: prediction-only stretches (sensor dropouts) and diverged stretches, for figures
    windows: list[TimeWindow] = field(default_factory=list)
    #: data was lost (damaged log, samples dropped where time went backwards): exit 4
    damaged: str | None = None
    #: the estimator diverged somewhere: exit 5
    diverged: bool = False


def _json(meta: dict[str, str], key: str, default: Any) -> Any:
    raw = meta.get(key)
    if not raw:
        return default
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return default


def gap_windows(t_ns: NDArray[np.int64], gap: NDArray[np.bool_],
                min_s: float = MIN_GAP_S) -> list[tuple[int, int]]:
    """Runs of prediction-only steps at least ``min_s`` long, as (start, end) [ns]."""
    if gap.size == 0 or not gap.any():
        return []
    g = np.concatenate(([False], gap.astype(bool), [False]))
    edges = np.flatnonzero(np.diff(g.astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2] - 1
    out = [(int(t_ns[a]), int(t_ns[b])) for a, b in zip(starts, ends, strict=True)]
    return [(a, b) for a, b in out if (b - a) / _NS >= min_s]


def estimate_quality(meta: dict[str, str], t_ns: NDArray[np.int64],
                     gap: NDArray[np.bool_], source: str) -> EstimateQuality:
    """Read the estimate's findings (``meta``: its metadata; ``source``: name for messages)."""
    t_ref = int(t_ns[0]) if t_ns.size else 0

    def at(ns: int) -> float:
        return round((ns - t_ref) / _NS, 1)

    warnings: list[str] = []
    windows: list[TimeWindow] = []
    damaged = meta.get("damaged") or None
    overlaps = _json(meta, "clock_overlaps", [])
    if damaged is None and overlaps:
        damaged = (f"{len(overlaps)} stretch(es) where time went backwards; their samples "
                   "were dropped")

    dropouts = _json(meta, "dropouts", [])
    counts = _json(meta, "dropout_counts", {})
    gaps = gap_windows(t_ns, gap)
    for a, b in gaps[:MAX_LISTED]:
        windows.append(TimeWindow(a, b, "dropout"))
    if dropouts:
        longest = max(dropouts, key=lambda d: d.get("duration_s", 0.0))
        warnings.append(
            f"{source}: {sum(counts.values()) if counts else len(dropouts)} sensor dropouts "
            f"on {len(counts) or len({d.get('channel') for d in dropouts})} channel(s), the "
            f"longest {longest.get('duration_s', 0.0):.1f} s on {longest.get('channel')} at "
            f"{longest.get('start_s', 0.0):.1f} s; "
            + (f"{len(gaps)} stretch(es) of the estimate are prediction only"
               if gaps else "the estimate kept other measurements there"))
    elif gaps:
        warnings.append(f"{source}: {len(gaps)} stretch(es) of the estimate are prediction "
                        "only (no measurement)")

    diverged = _json(meta, "diverged", [])
    for d in diverged:
        windows.append(TimeWindow(int(d["start_ns"]), int(d["end_ns"]), "diverged"))
        warnings.append(
            f"{source}: the estimator diverged from {at(int(d['start_ns'])):.1f} s for "
            f"{d.get('duration_s', 0.0):.0f} s (normalised innovations "
            f"{d.get('mean_nis_per_row', 0.0):.1f} per row, expected 1); events there are "
            "unreliable")
    jumps = _json(meta, "clock_jumps", [])
    if jumps:
        warnings.append(f"{source}: {len(jumps)} clock jump(s), the first on "
                        f"{jumps[0].get('channel')} at {jumps[0].get('start_s', 0.0):.1f} s")
    nan = {k: int(v) for k, v in _json(meta, "nan_samples", {}).items() if v}
    if nan:
        warnings.append(f"{source}: {sum(nan.values())} samples with NaN or infinite values "
                        f"skipped ({', '.join(sorted(nan))})")
    dup = {k: int(v) for k, v in _json(meta, "duplicates", {}).items() if v}

    doc = {
        "damaged": damaged,
        "diverged": diverged,
        "dropouts": dropouts,
        "dropout_counts": counts,
        "prediction_only": [{"start_ns": a, "end_ns": b, "start_s": at(a),
                             "duration_s": round((b - a) / _NS, 3)}
                            for a, b in gaps[:MAX_LISTED]],
        "prediction_only_steps": int(np.count_nonzero(gap)),
        "clock_jumps": jumps,
        "clock_overlaps": overlaps,
        "duplicates": dup,
        "nan_samples": nan,
    }
    return EstimateQuality(doc, warnings, windows, damaged, bool(diverged))
