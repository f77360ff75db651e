"""events.mcap: the report's events where people look, on Foxglove's timeline.

Opened in Foxglove next to the shift log, the report's findings show in the Log panel
and on the timeline, with the estimated forces beside them:

- ``/report/events`` (``foxglove_msgs/msg/Log``, Foxglove's published schema): one
  message where each event starts (level WARNING), and where an out-of-seam episode
  ends (INFO), saying what, which drum, where on the face (metres from the maingate and
  shield) and when, in the report's words;
- ``/report/forces`` (``shearer_msgs/msg/ForceEstimate``): the estimate's forces as
  :data:`FORCE_RATE_HZ` block means, for a shift's plot; the full-rate forces are in the
  estimate's own MCAP.

Metadata ``shearer.report``: the verdict, the time zone and the face frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .document import stretch

__all__ = ["FORCE_RATE_HZ", "write_events_mcap"]

#: Rate of /report/forces [Hz]: block means of the estimate, fine enough to see a
#: shift's trends and each event's load change (an episode lasts several 1.3 s drum
#: revolutions) at a tenth of the estimate's size.
FORCE_RATE_HZ = 10.0
#: foxglove_msgs/msg/Log levels
INFO, WARNING = 2, 3
FORCES = ("F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr")


def _text(e: dict[str, Any], end: bool) -> str:
    where = stretch(e)
    if e["kind"] == "pick_failure":
        return (f"{e['drum']} drum: lost pick {e['pick_index']} at "
                f"{np.degrees(e['pick_angle_rad']):.0f} deg (p={e['pick_index_probability']:.2f})"
                f", {where}; confidence {e['confidence']:.2f}")
    if end:
        return f"{e['drum']} drum: back in coal after {e['contact']} contact, {where}"
    return (f"{e['drum']} drum: {e['contact']} contact (out of seam), severity "
            f"{e['severity']:.2f}, {where}; confidence {e['confidence']:.2f}")


def _block_means(t_ns: np.ndarray, cols: dict[str, np.ndarray],
                 rate_hz: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Means over consecutive blocks of 1/rate_hz, time-stamped at each block's middle."""
    period = round(1e9 / rate_hz)
    block = (t_ns - t_ns[0]) // period
    starts = np.flatnonzero(np.r_[True, np.diff(block) != 0])
    counts = np.diff(np.r_[starts, t_ns.size])
    t_mid = (t_ns[0] + block[starts] * period + period // 2).astype(np.int64)
    out = {}
    for k, v in cols.items():
        x = np.where(np.isfinite(v), v, 0.0)
        n = np.add.reduceat(np.isfinite(v).astype(float), starts)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[k] = np.where(n > 0, np.add.reduceat(x, starts) / np.maximum(n, 1), np.nan)
    out["_count"] = counts
    return t_mid, out


def write_events_mcap(path: Path, doc: dict[str, Any], t_ns: np.ndarray,
                      columns: dict[str, np.ndarray], *, overwrite: bool) -> None:
    """Write ``path``: the events of ``doc`` and the forces ``columns`` at ``t_ns``.

    ``columns`` holds the eight forces and, when the estimate has them, ``sigma_<force>``,
    ``nis`` and ``gap`` (each shape ``(N,)``).
    """
    import json

    from formats import LogWriter

    with LogWriter(path, overwrite=overwrite) as w:
        ev = w.add_channel("/report/events", "foxglove_msgs/msg/Log")
        fo = w.add_channel("/report/forces", "shearer_msgs/msg/ForceEstimate",
                           frame_id="shearer")
        inp = doc["input"]
        w.add_metadata("shearer.report", {
            "verdict": str(doc["summary"]["verdict"]), "time_zone": str(inp["time_zone"]),
            "face_frame": json.dumps(inp["face_frame"], sort_keys=True),
            "source_estimate": str(inp["estimate"]), "source_log": str(inp["log"] or ""),
            "forces_rate_hz": repr(FORCE_RATE_HZ),
        })
        marks: list[tuple[int, int, str]] = []
        for e in doc["events"]:
            marks.append((int(e["start_time_ns"]), WARNING, _text(e, False)))
            if e["kind"] == "out_of_seam" and e["end_time_ns"] is not None:
                marks.append((int(e["end_time_ns"]), INFO, _text(e, True)))
        for t, level, text in sorted(marks):
            sec, nsec = divmod(t, 1_000_000_000)
            w.write(ev, t, {"timestamp": {"sec": sec, "nanosec": nsec}, "level": level,
                            "message": text, "name": "shearer report", "file": "",
                            "line": 0})
        if t_ns.size == 0:
            return
        t_mid, means = _block_means(t_ns, {k: np.asarray(v, dtype=float)
                                           for k, v in columns.items()}, FORCE_RATE_HZ)
        n = t_mid.size
        cols: dict[str, Any] = {}
        for f in FORCES:
            cols[f.lower()] = means[f]
            cols[f"sigma_{f.lower()}"] = means.get(f"sigma_{f}", np.full(n, np.nan))
        cols["nis"] = means.get("nis", np.full(n, np.nan))
        gap = means.get("gap")
        cols["gap"] = (np.zeros(n, dtype=np.uint8) if gap is None
                       else (gap > 0).astype(np.uint8))
        w.write_columns(fo, t_mid, cols)
