"""Across shifts: the tidy tables of a batch and its trend page.

From each finished log's ``report.json`` and ``revolutions.parquet`` (``shearer batch``
writes them), :func:`write_set_outputs` writes into the batch directory

- ``shifts.parquet``: one row per log (:data:`SHIFT_COLUMNS`, unit of each column in its
  Parquet field metadata ``unit``);
- ``events.parquet``: every event of every log, with its log;
- ``trend/*.png`` and ``trend.html``: the lost picks per drum accumulated over time,
  the out-of-seam metres per shift, and the specific energy along the face shift by
  shift (a face position x shift map per drum).

A lost pick found at the head of a drum's first full-web cut of a shift (the detector
compares that head with a healthy drum) is counted as carried in from the shift before,
up to the number that shift ended with; the others were lost during the shift: the
picks consumed (``picks_consumed_<drum>``), accumulated on the trend. Picks were
replaced before a shift when its log's metadata says so (simulated sequences) or, for
logs that do not say, when a drum that ended the last shift with lost picks starts this
one with none (marked "inferred"). The first shift's picks found at the head count as
carried in: what happened before the set is not known.
"""

from __future__ import annotations

import html
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .figures import _plt, _png

__all__ = ["SHIFT_COLUMNS", "ShiftEntry", "shift_rows", "write_set_outputs"]

DRUMS = ("left", "right")
#: A lost pick whose event starts within this many revolutions of the drum's first
#: full-web revolution of the shift was lost before the shift: the head test of the
#: first pass reads the level of up to this many revolutions (report.picks refine_revs).
AT_START_REVOLUTIONS = 40

#: Face bin of the specific-energy map [m] (the report's own face bins).
FACE_BIN_M = 5.0
#: Fewest revolutions a map cell needs [-] (a 5 m bin holds about 7 at 6 m/min).
MIN_BIN_REVOLUTIONS = 3

#: shifts.parquet: column -> (Arrow type name, unit)
SHIFT_COLUMNS: dict[str, tuple[str, str]] = {
    "log": ("string", "path"),
    "name": ("string", "subdirectory of the batch"),
    "outcome": ("string", "done, damaged or diverged"),
    "start_time": ("timestamp", "UTC"),
    "duration_s": ("float64", "s"),
    "metres_cut_m": ("float64", "m"),
    "cutting_hours_h": ("float64", "h"),
    "specific_energy_left_mj_m3": ("float64", "MJ/m^3"),
    "specific_energy_right_mj_m3": ("float64", "MJ/m^3"),
    "lost_picks_left": ("int64", "picks"),
    "lost_picks_right": ("int64", "picks"),
    "lost_picks_at_start_left": ("int64", "picks"),
    "lost_picks_at_start_right": ("int64", "picks"),
    "picks_consumed_left": ("int64", "picks"),
    "picks_consumed_right": ("int64", "picks"),
    "out_of_seam_roof_m": ("float64", "m"),
    "out_of_seam_floor_m": ("float64", "m"),
    "out_of_seam_episodes": ("int64", "episodes"),
    "damaged": ("bool", "true: the log lost data, the readable part reported"),
    "diverged": ("bool", "true: the estimator diverged somewhere"),
    "dropouts": ("int64", "sensor dropouts"),
    "prediction_only_s": ("float64", "s"),
    "clock_jumps": ("int64", "count"),
    "clock_overlaps": ("int64", "count"),
    "maintenance_before": ("bool", "true: the log's metadata says picks were replaced "
                                   "before it (simulated sequences); null: not recorded"),
}
EVENT_UNITS = {"start_time_ns": "ns since epoch, UTC", "end_time_ns": "ns since epoch, UTC",
               "detected_time_ns": "ns since epoch, UTC", "face_start_m": "m",
               "face_end_m": "m", "confidence": "1", "severity": "1",
               "pick_angle_rad": "rad", "pick_angle_sd_rad": "rad", "imbalance_step": "1"}


@dataclass(frozen=True, slots=True)
class ShiftEntry:
    """A finished log of the batch: its outcome and its subdirectory."""

    log: str
    name: str
    outcome: str
    log_dir: Path


def _first_cut_ns(revs: Any, drum: str) -> tuple[float, float]:
    """Start of the drum's first full-web cutting revolution and its revolution time."""
    sel = (revs["drum"] == drum) & revs["cutting"] & revs["full_web"]
    if not sel.any():
        return np.inf, 0.0
    t = revs.loc[sel, "t_start_ns"].to_numpy(np.float64)
    dur = (revs.loc[sel, "t_end_ns"] - revs.loc[sel, "t_start_ns"]).to_numpy(np.float64)
    return float(t.min()), float(np.median(dur))


def shift_rows(entries: Sequence[ShiftEntry]) -> tuple[list[dict[str, Any]],
                                                        list[dict[str, Any]], dict[str, Any]]:
    """The rows of shifts.parquet and events.parquet, and the face-bin energies per log."""
    import pandas as pd

    rows: list[dict[str, Any]] = []
    events: list[dict[str, Any]] = []
    energy: dict[str, Any] = {}
    for e in entries:
        doc = json.loads((e.log_dir / "report.json").read_text(encoding="utf-8"))
        revs = pd.read_parquet(e.log_dir / "revolutions.parquet",
                               columns=["drum", "t_start_ns", "t_end_ns", "cutting",
                                        "full_web", "face_position_m",
                                        "specific_energy_j_m3"])
        inp, stats, q = doc["input"], doc["statistics"], doc["estimate_quality"]
        shift = stats["shift"]
        row: dict[str, Any] = {
            "log": e.log, "name": e.name, "outcome": e.outcome,
            "start_time": pd.Timestamp(int(inp["start_time_ns"]), unit="ns", tz="UTC"),
            "duration_s": float(inp["duration_s"]),
            "metres_cut_m": float(sum(abs(p["face_end_m"] - p["face_start_m"])
                                      for p in stats["passes"])),
            "cutting_hours_h": max(float(shift[d]["cutting_time_s"]) for d in DRUMS) / 3600.0,
        }
        for d in DRUMS:
            se = shift[d].get("specific_energy_mj_m3", {}).get("mean")
            row[f"specific_energy_{d}_mj_m3"] = float("nan") if se is None else float(se)
            picks = [ev for ev in doc["events"]
                     if ev["kind"] == "pick_failure" and ev["drum"] == d]
            t0, t_rev = _first_cut_ns(revs, d)
            at_start = [ev for ev in picks
                        if ev["start_time_ns"] <= t0 + AT_START_REVOLUTIONS * t_rev]
            row[f"lost_picks_{d}"] = len(picks)
            row[f"lost_picks_at_start_{d}"] = len(at_start)
        seam = [ev for ev in doc["events"] if ev["kind"] == "out_of_seam"]
        for contact in ("roof", "floor"):
            row[f"out_of_seam_{contact}_m"] = float(sum(
                abs((ev["face_end_m"] if ev["face_end_m"] is not None else ev["face_start_m"])
                    - ev["face_start_m"]) for ev in seam if ev.get("contact") == contact))
        row["out_of_seam_episodes"] = len(seam)
        row["damaged"] = bool(q.get("damaged"))
        row["diverged"] = bool(q.get("diverged"))
        row["dropouts"] = len(q.get("dropouts", []))
        row["prediction_only_s"] = float(q.get("prediction_only_steps", 0)) * _step_s(doc)
        row["clock_jumps"] = len(q.get("clock_jumps", []))
        row["clock_overlaps"] = len(q.get("clock_overlaps", []))
        mb = inp.get("scenario", {}).get("maintenance_before")
        row["maintenance_before"] = None if mb is None else mb == "true"
        rows.append(row)
        for ev in doc["events"]:
            flat = {k: (json.dumps(v) if isinstance(v, list | dict) else v)
                    for k, v in ev.items()}
            events.append({"log": e.log, "name": e.name, **flat})
        steady = revs[revs["cutting"] & revs["full_web"]]
        energy[e.name] = {d: (steady.loc[steady["drum"] == d, "face_position_m"].to_numpy(),
                              steady.loc[steady["drum"] == d, "specific_energy_j_m3"]
                              .to_numpy() * 1e-6) for d in DRUMS}
    return rows, events, energy


def _step_s(doc: dict[str, Any]) -> float:
    dur = float(doc["input"]["duration_s"])
    q = doc["estimate_quality"]
    n = q.get("steps")
    return dur / float(n) if n else 0.02   # the estimator's default step [s]


def _shift_table(rows: list[dict[str, Any]]) -> Any:
    import pyarrow as pa

    types = {"string": pa.string(), "timestamp": pa.timestamp("ns", tz="UTC"),
             "float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_()}
    fields = [pa.field(c, types[t], metadata={"unit": u}) for c, (t, u) in SHIFT_COLUMNS.items()]
    schema = pa.schema(fields, metadata={"generator": "shearer batch",
                                         "rows": "one per log (shift)"})
    cols = {c: [r[c] for r in rows] for c in SHIFT_COLUMNS}
    return pa.table(cols, schema=schema)


def _event_table(events: list[dict[str, Any]]) -> Any:
    import pandas as pd
    import pyarrow as pa

    base = ["log", "name", "kind", "drum", "start_time_ns", "end_time_ns", "face_start_m",
            "face_end_m", "confidence", "detected_time_ns"]
    keys = list(dict.fromkeys([*base, *(k for ev in events for k in ev)]))
    frame = pd.DataFrame(events, columns=keys)
    for c in ("start_time_ns", "end_time_ns", "detected_time_ns"):
        frame[c] = frame[c].astype("Int64")
    table = pa.Table.from_pandas(frame, preserve_index=False)
    fields = [f.with_metadata({"unit": EVENT_UNITS[f.name]}) if f.name in EVENT_UNITS else f
              for f in table.schema]
    return table.cast(pa.schema(fields, metadata={"generator": "shearer batch",
                                                  "rows": "one per event"}))


def _parquet_bytes(table: Any) -> bytes:
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    return buf.getvalue()




_RC = {"font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 9,
       "xtick.labelsize": 9, "ytick.labelsize": 9, "axes.grid": True, "grid.alpha": 0.3}
DRUM_COLOURS = {"left": "#1f77b4", "right": "#d62728"}
CONTACT_COLOURS = {"roof": "#8c564b", "floor": "#2ca02c"}


def _maintenance(rows: list[dict[str, Any]]) -> list[str | None]:
    """Picks replaced before each shift: "log" when its metadata says so (simulated
    sequences), "inferred" when a drum that ended the last shift with lost picks starts
    this one with none, else None."""
    out: list[str | None] = []
    for k, r in enumerate(rows):
        said = r["maintenance_before"]
        if said is not None:
            out.append("log" if said else None)
            continue
        cleared = k > 0 and any(r[f"lost_picks_at_start_{d}"] == 0
                                and rows[k - 1][f"lost_picks_{d}"] > 0 for d in DRUMS)
        out.append("inferred" if cleared else None)
    return out


def consumed(rows: list[dict[str, Any]], maint: list[str | None], drum: str) -> list[int]:
    """Picks lost during each shift: those found less those carried in from the last
    shift (found at the head of the first cut, and no more than the last shift ended
    with, none across a maintenance break; the first shift's are carried in)."""
    out = []
    for k, r in enumerate(rows):
        at_start = r[f"lost_picks_at_start_{drum}"]
        if k == 0:
            carried = at_start
        elif maint[k] is not None:
            carried = 0
        else:
            carried = min(at_start, rows[k - 1][f"lost_picks_{drum}"])
        out.append(max(r[f"lost_picks_{drum}"] - carried, 0))
    return out


def _labels(rows: list[dict[str, Any]]) -> list[str]:
    return [r["start_time"].strftime("%d %b %H:%M") for r in rows]


def _picks_figure(rows: list[dict[str, Any]], maint: list[str | None]) -> bytes:
    plt = _plt()
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(10, 3.8))
        x = np.arange(len(rows))
        top = 1
        for j, d in enumerate(DRUMS):
            cum = np.cumsum(consumed(rows, maint, d))
            missing = max(r[f"lost_picks_{d}"] for r in rows)
            top = max(top, int(cum.max()) if cum.size else 0, missing)
            # the total after each shift, flat across it
            ax.step(np.r_[x - 0.5, x[-1] + 0.5], np.r_[cum, cum[-1]], where="post",
                    color=DRUM_COLOURS[d], lw=2, label=f"{d} drum: picks lost, accumulated")
            ax.plot(x + (j - 0.5) * 0.12, [r[f"lost_picks_{d}"] for r in rows], "o", ms=6,
                    mfc="none", mew=1.5, color=DRUM_COLOURS[d],
                    label=f"{d} drum: picks missing at shift end")
        for k, m in enumerate(maint):
            if m is not None:
                ax.axvline(k - 0.5, color="0.3", ls="--", lw=1)
                ax.text(k - 0.45, top + 0.9, "picks replaced" + (" (inferred)"
                                                                  if m == "inferred" else ""),
                        fontsize=8, ha="left", va="top", color="0.3")
        ax.set_ylim(-0.2, top + 1.0)
        ax.set_xlim(-0.5, len(rows) - 0.5)
        ax.yaxis.get_major_locator().set_params(integer=True)
        ax.set_xticks(x, _labels(rows), rotation=30, ha="right")
        ax.set_ylabel("picks")
        ax.set_title("Pick consumption per drum over the shifts")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        return _png(fig)


def _seam_figure(rows: list[dict[str, Any]]) -> bytes:
    plt = _plt()
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(10, 3.5))
        ax.set_axisbelow(True)
        x = np.arange(len(rows))
        roof = np.array([r["out_of_seam_roof_m"] for r in rows])
        floor = np.array([r["out_of_seam_floor_m"] for r in rows])
        ax.bar(x, roof, color=CONTACT_COLOURS["roof"], label="roof (cutting into the roof)")
        ax.bar(x, floor, bottom=roof, color=CONTACT_COLOURS["floor"],
               label="floor (cutting into the floor)")
        cut = np.array([r["metres_cut_m"] for r in rows])
        for xi, tot, c in zip(x, roof + floor, cut, strict=True):
            if c > 0:
                ax.annotate(f"{100 * tot / c:.0f} %", (xi, tot), ha="center", va="bottom",
                            fontsize=8)
        ax.set_ylim(0.0, max(float((roof + floor).max()), 0.5) * 1.2)
        ax.set_xticks(x, _labels(rows), rotation=30, ha="right")
        ax.set_ylabel("face cut out of seam [m]")
        ax.set_title("Out-of-seam cutting per shift (labels: share of the metres cut)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        return _png(fig)


def _energy_figure(rows: list[dict[str, Any]], energy: dict[str, Any]) -> bytes:
    """Median specific energy of the full-web cutting revolutions per face bin and shift
    (the sump-in, cutting part of the web, is left out: its energy per volume of a full
    web would read as soft coal)."""
    plt = _plt()
    with plt.rc_context(_RC):
        hi = max((float(x.max()) for r in rows for x, _ in energy[r["name"]].values()
                  if x.size), default=FACE_BIN_M)
        n_bins = max(1, int(np.ceil(hi / FACE_BIN_M)))
        grids = {d: np.full((n_bins, len(rows)), np.nan) for d in DRUMS}
        for k, r in enumerate(rows):
            for d in DRUMS:
                x, se = energy[r["name"]][d]
                idx = np.clip((x // FACE_BIN_M).astype(int), 0, n_bins - 1)
                for i in np.unique(idx):
                    sel = (idx == i) & np.isfinite(se)
                    if sel.sum() >= MIN_BIN_REVOLUTIONS:
                        grids[d][i, k] = float(np.median(se[sel]))
        vals = np.concatenate([g[np.isfinite(g)] for g in grids.values()])
        lo, top = ((float(np.percentile(vals, 2)), float(np.percentile(vals, 98)))
                   if vals.size else (0.0, 1.0))
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True,
                                 constrained_layout=True)
        im = None
        for ax, d in zip(axes, DRUMS, strict=True):
            im = ax.imshow(grids[d], origin="lower", aspect="auto", cmap="viridis",
                           vmin=lo, vmax=max(top, lo + 1e-6),
                           extent=(-0.5, len(rows) - 0.5, 0.0, n_bins * FACE_BIN_M),
                           interpolation="nearest")
            ax.set_title(f"{d} drum")
            ax.set_xticks(np.arange(len(rows)), _labels(rows), rotation=45, ha="right")
            ax.grid(False)
        axes[0].set_ylabel("face position from the maingate [m]")
        fig.colorbar(im, ax=axes, label="specific energy [MJ/m^3]")
        fig.suptitle("Specific energy along the face, shift by shift (full-web cutting; "
                     "blank: not cut)")
        return _png(fig)


def _page(rows: list[dict[str, Any]], figures: list[tuple[str, str]],
          maint: list[str | None]) -> str:
    head = ("shift start", "log", "outcome", "duration", "metres cut", "cutting h",
            "lost picks L/R", "at start L/R", "out of seam roof/floor", "SE L/R [MJ/m^3]",
            "quality")
    trs = []
    for r, m in zip(rows, maint, strict=True):
        quality = ", ".join(k for k in ("damaged", "diverged") if r[k]) or (
            f"{r['dropouts']} dropouts" if r["dropouts"] else "ok")
        cells = (r["start_time"].strftime("%Y-%m-%d %H:%M") + (" (picks replaced before)"
                                                               if m else ""),
                 r["name"], r["outcome"], f"{r['duration_s'] / 60:.0f} min",
                 f"{r['metres_cut_m']:.1f} m", f"{r['cutting_hours_h']:.2f}",
                 f"{r['lost_picks_left']} / {r['lost_picks_right']}",
                 f"{r['lost_picks_at_start_left']} / {r['lost_picks_at_start_right']}",
                 f"{r['out_of_seam_roof_m']:.1f} / {r['out_of_seam_floor_m']:.1f} m",
                 f"{r['specific_energy_left_mj_m3']:.2f} / "
                 f"{r['specific_energy_right_mj_m3']:.2f}", quality)
        link = f'<a href="{html.escape(r["name"])}/report.html">'
        tds = [f"<td>{link if i == 1 else ''}{html.escape(c)}{'</a>' if i == 1 else ''}</td>"
               for i, c in enumerate(cells)]
        trs.append("<tr>" + "".join(tds) + "</tr>")
    figs = "".join(f'<figure><img src="{html.escape(p)}" alt=""><figcaption>'
                   f"{html.escape(c)}</figcaption></figure>" for p, c in figures)
    style = ("body{font-family:sans-serif;max-width:1100px;margin:1em auto}"
             "table{border-collapse:collapse;font-size:90%}"
             "td,th{border:1px solid #ccc;padding:2px 6px}img{max-width:100%}")
    return ("<!doctype html><html><head><meta charset='utf-8'><title>shearer: trend over "
            f"{len(rows)} shifts</title><style>{style}</style></head><body>"
            f"<h1>Trend over {len(rows)} shifts</h1><table><tr>"
            + "".join(f"<th>{h}</th>" for h in head) + "</tr>" + "".join(trs)
            + f"</table>{figs}<p>Tables: shifts.parquet, events.parquet.</p></body></html>")


def write_set_outputs(out_dir: Path, entries: Sequence[ShiftEntry], *,
                      figures: bool = True) -> tuple[list[Path], list[str]]:
    """Write shifts.parquet, events.parquet, trend/*.png and trend.html (each atomically).

    ``entries`` are the logs with finished outputs; a log whose report cannot be read is
    left out with a warning. Returns the files written and the warnings.
    """
    from formats.atomic import write_atomic as put

    warnings: list[str] = []
    good: list[ShiftEntry] = []
    for e in entries:
        try:
            json.loads((e.log_dir / "report.json").read_text(encoding="utf-8"))
            if not (e.log_dir / "revolutions.parquet").is_file():
                raise OSError("revolutions.parquet missing")
            good.append(e)
        except (OSError, ValueError) as err:
            warnings.append(f"{e.log_dir}: left out of the trend ({err})")
    rows, events, energy = shift_rows(good)
    order = sorted(range(len(rows)), key=lambda i: rows[i]["start_time"])
    rows = [rows[i] for i in order]
    maint = _maintenance(rows)
    for d in DRUMS:
        for r, n in zip(rows, consumed(rows, maint, d), strict=True):
            r[f"picks_consumed_{d}"] = n
    written: list[Path] = []
    p = out_dir / "shifts.parquet"
    put(p, _parquet_bytes(_shift_table(rows)))
    written.append(p)
    p = out_dir / "events.parquet"
    put(p, _parquet_bytes(_event_table(events)))
    written.append(p)
    if not figures or not rows:
        return written, warnings
    (out_dir / "trend").mkdir(exist_ok=True)
    figs = [("trend/lost_picks.png", _picks_figure(rows, maint),
             "Picks lost per drum, accumulated over the shifts (lines: lost during a shift; "
             "circles: missing at the shift's end; dashed: picks replaced)."),
            ("trend/out_of_seam.png", _seam_figure(rows),
             "Metres of face cut out of seam per shift, roof and floor."),
            ("trend/specific_energy.png", _energy_figure(rows, energy),
             "Specific energy along the face, per face bin and shift: hard coal and rock "
             "show as bright cells that persist from shift to shift.")]
    for rel, png, _ in figs:
        put(out_dir / rel, png)
        written.append(out_dir / rel)
    p = out_dir / "trend.html"
    put(p, _page(rows, [(rel, cap) for rel, _, cap in figs], maint).encode("utf-8"))
    written.append(p)
    return written, warnings
