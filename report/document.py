"""The human report (one HTML file, figures inside) and the short summary table.

The HTML is one self-contained page, its figures embedded as ``data:`` URIs: a verdict,
the events table, the figures, the per-pass statistics and, for a simulated log, the
scores against the truth. Times are dated, in the report's time zone; places on the face
are metres from the maingate with shield numbers (odometry when the log's origin is
unknown). Every value comes from the JSON report, so the two never disagree.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
from typing import Any

__all__ = ["CSP", "data_uri", "event_rows", "place", "render_html", "stretch",
           "summary_rows"]


def _time(iso_time: str | None) -> str:
    """A table cell from an ISO 8601 time of the JSON: ``2026-01-05 07:00:56`` (or open)."""
    if iso_time is None:
        return "open"
    return _dt.datetime.fromisoformat(iso_time).strftime("%Y-%m-%d %H:%M:%S")


def _f(x: Any, fmt: str = "{:.1f}") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return "-"
    return fmt.format(x)


def place(mg_m: float | None, shield: int | None, odometry_m: float | None) -> str:
    """Where on the face: ``104.7 m (shield 60)``, or odometry when the origin is unknown."""
    if mg_m is not None:
        return f"{mg_m:.1f} m" + (f" (shield {shield})" if shield is not None else "")
    if odometry_m is None:
        return "-"
    return f"{odometry_m:.1f} m (odometry)"


def stretch(item: dict[str, Any], start: str = "start", end: str = "end") -> str:
    """Where on the face a stretch lies: ``104.7-108.2 m (shields 60-62)``."""
    a_mg, b_mg = item.get(f"maingate_{start}_m"), item.get(f"maingate_{end}_m")
    a_sh, b_sh = item.get(f"shield_{start}"), item.get(f"shield_{end}")
    a_od, b_od = item.get(f"face_{start}_m"), item.get(f"face_{end}_m")
    if b_od is None:
        return place(a_mg, a_sh, a_od)
    if a_mg is None:
        return f"{a_od:.1f}-{b_od:.1f} m (odometry)"
    lo, hi = sorted((a_sh or 0, b_sh or 0))
    shields = f"shield {lo}" if lo == hi else f"shields {lo}-{hi}"
    return f"{a_mg:.1f}-{b_mg:.1f} m ({shields})"


def event_rows(doc: dict[str, Any], *, compact: bool = False) -> list[list[str]]:
    """One row per event: kind, drum, start, end, face, detail, confidence."""
    rows = []
    for e in doc["events"]:
        if e["kind"] == "pick_failure":
            if compact:
                detail = (f"pick {e['pick_index']} @ {math.degrees(e['pick_angle_rad']):.0f} deg"
                          f" (p {e['pick_index_probability']:.2f})")
            else:
                detail = (f"pick {e['pick_index']} at {math.degrees(e['pick_angle_rad']):.0f} "
                          f"deg (p={e['pick_index_probability']:.2f}); imbalance "
                          f"{100 * e['imbalance_step']:.1f} % of web")
        elif compact:
            detail = f"{e['contact']}, severity {e['severity']:.2f}"
        else:
            detail = (f"{e['contact']}, severity {e['severity']:.2f} (rock share of load),"
                      f" load {100 * e['load_rise']:+.0f} %")
        rows.append([e["kind"].replace("_", " "), e["drum"], _time(e.get("start_time")),
                     _time(e.get("end_time")), stretch(e), detail, f"{e['confidence']:.2f}"])
    return rows


def zone_heading(doc: dict[str, Any]) -> str:
    """The time zone the tables' times are in, for a column heading."""
    return str(doc["input"].get("time_zone", "UTC"))


def summary_rows(doc: dict[str, Any]) -> list[list[str]]:
    """Rows of the short summary the CLI prints (quantity, left, right)."""
    sh = doc["statistics"]["shift"]
    rows: list[list[str]] = []

    def drum(d: str, *keys: str, scale: float = 1.0, fmt: str = "{:.1f}") -> str:
        v: Any = sh.get(d, {})
        for k in keys:
            v = v.get(k) if isinstance(v, dict) else None
        return _f(None if v is None else float(v) * scale, fmt)

    rows.append(["cutting revolutions", drum("left", "revolutions", fmt="{:.0f}"),
                 drum("right", "revolutions", fmt="{:.0f}")])
    rows.append(["mean T_c [kN m]", drum("left", "T_c", "mean", scale=1e-3),
                 drum("right", "T_c", "mean", scale=1e-3)])
    rows.append(["peak |T_c| [kN m]", drum("left", "T_c", "peak", scale=1e-3),
                 drum("right", "T_c", "peak", scale=1e-3)])
    rows.append(["specific energy [MJ/m^3]",
                 drum("left", "specific_energy_mj_m3", "mean", fmt="{:.2f}"),
                 drum("right", "specific_energy_mj_m3", "mean", fmt="{:.2f}")])
    for kind in ("pick_failure", "out_of_seam"):
        n = {d: sum(1 for e in doc["events"] if e["kind"] == kind and e["drum"] == d)
             for d in ("left", "right")}
        rows.append([kind.replace("_", " ") + " events", str(n["left"]), str(n["right"])])
    return rows


def _table(head: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def _score_html(score: dict[str, Any] | None) -> str:
    if not score:
        return "<p>No ground truth in the log (a real shift): no self-scoring.</p>"
    p, s = score["pick_failure"], score["out_of_seam"]

    def pct(x: Any) -> str:
        return "-" if x is None else f"{100 * x:.0f} %"

    def metres(x: Any) -> str:
        return "-" if x is None else f"{x:.2f} m"

    lat = p["latency_revolutions"]["median"]
    rows = [
        ["pick failure", str(p["true"]), str(p["detected"]), pct(p["recall"]),
         pct(p["precision"]),
         "-" if lat is None else f"{lat:.0f} rev. ({_f(p['latency_s']['median'])} s)",
         metres(p["face_error_m"]["median"]), "-"],
        ["out of seam", str(s["true"]), str(s["detected"]), pct(s["recall"]),
         pct(s["precision"]), "-", metres(s["face_start_error_m"]["median"]),
         metres(s["face_end_error_m"]["median"])],
    ]
    acc = s["acceptance_subset"]
    if p["matched"]:
        index_text = (f"Pick index right for {pct(p['pick_index_correct'])} of the "
                      f"{p['matched']} matched lost pick{'s' if p['matched'] > 1 else ''}; "
                      f"median angle error {_f(p['angle_error_rad']['median'], '{:.2f}')} "
                      "rad. ")
    else:
        index_text = "No lost pick to match, so no pick index or angle to check. "
    frame_text = ("Face positions compared in the simulator's frame, where the log starts "
                  f"{score['face_frame_offset_m']:.2f} m from the maingate."
                  if p["true"] or s["true"] else "")
    return (_table(["kind", "true", "detected", "recall", "precision", "median latency",
                    "median face error (start)", "median face error (end)"], rows)
            + f"<p>Out-of-seam episodes {html.escape(acc['rule'])}: {acc['found']} of "
              f"{acc['true']} found. {index_text}{frame_text}</p>")


_CSS = """
body { font-family: -apple-system, Segoe UI, Helvetica, Arial, sans-serif; margin: 2em auto;
       max-width: 1100px; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
th { background: #f0f0f0; }
.verdict { font-size: 1.15em; padding: 0.6em 1em; border-radius: 4px; }
.ok { background: #e7f5e7; } .alert { background: #fdecea; }
figure { margin: 1em 0; } figcaption { font-size: 0.9em; color: #555; }
img { max-width: 100%; border: 1px solid #ddd; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""


def data_uri(png: bytes) -> str:
    """A PNG as a ``data:`` URI, so the page carries its figures."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


#: The page fetches nothing: images only from data: URIs, its one inline style sheet.
CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"


def render_html(doc: dict[str, Any], figures: list[tuple[str, bytes, str]]) -> str:
    """The report page, one file that needs nothing beside it.

    ``figures`` are (file name, PNG bytes, caption): each is embedded as a ``data:`` URI
    (the same PNGs are in ``figures/`` for slides and mail), so the page opens offline,
    mailed alone. A Content-Security-Policy forbids any other fetch.
    """
    inp = doc["input"]
    n_ev = len(doc["events"])
    verdict = doc["summary"]["verdict"]
    cls = "ok" if n_ev == 0 else "alert"
    zone = html.escape(zone_heading(doc))
    frame = inp.get("face_frame") or {}
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<meta http-equiv='Content-Security-Policy' content=\"{CSP}\">",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<title>Shift report: {html.escape(str(inp.get('estimate', '')))}</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>Shearer shift report</h1>",
        f"<p>Estimate <code>{html.escape(str(inp.get('estimate')))}</code>"
        + (f", log <code>{html.escape(str(inp['log']))}</code>" if inp.get("log") else "")
        + f"; {_time(inp.get('start_time'))} to {_time(inp.get('end_time'))} ({zone}, "
          f"{inp['duration_s'] / 3600:.2f} h); machine <code>"
          f"{html.escape(str(inp.get('params_name')))}</code>; estimator design "
          f"<code>{html.escape(str(inp.get('design')))}</code>.</p>",
    ]
    if frame.get("description"):
        parts.append(f"<p class='frame'>{html.escape(str(frame['description']))}</p>")
    parts.append(f"<p class='verdict {cls}'>{html.escape(verdict)}</p>")
    if doc.get("warnings"):
        parts.append("<h2>What the log and the estimate say about themselves</h2><ul "
                     "class='warnings'>" + "".join(f"<li>{html.escape(str(w))}</li>"
                                                   for w in doc["warnings"]) + "</ul>")
    parts.append("<h2>Events</h2>")
    if n_ev:
        parts.append(_table(["kind", "drum", f"start ({zone})", f"end ({zone})",
                             "face position", "detail", "confidence"], event_rows(doc)))
    else:
        parts.append("<p>No pick failure and no out-of-seam cutting found.</p>")
    parts.append("<h2>Summary</h2>")
    parts.append(_table(["", "left drum", "right drum"], summary_rows(doc)))
    parts.append("<h2>Figures</h2>")
    for name, png, caption in figures:
        parts.append(f"<figure id='{html.escape(name.removesuffix('.png'))}'><img "
                     f"src='{data_uri(png)}' alt='{html.escape(caption)}'>"
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    parts.append("<h2>Passes</h2>")
    prow = []
    for p in doc["statistics"]["passes"]:
        for d in ("left", "right"):
            s = p["drums"].get(d, {})
            if not s.get("revolutions"):
                continue
            prow.append([str(p["index"] + 1), _time(p.get("start_time")),
                         "from the maingate" if p["direction"] > 0 else "to the maingate",
                         d + (" (lead)" if p["leading_drum"] == d else " (trail)"),
                         stretch(p), str(s["revolutions"]), _f(s["T_c"]["mean"] * 1e-3),
                         _f(s["T_c"]["peak"] * 1e-3), _f(s["F_y"]["mean"] * 1e-3),
                         _f(s.get("specific_energy_mj_m3", {}).get("mean"), "{:.2f}")])
    parts.append(_table(["pass", f"start ({zone})", "travel", "drum", "face", "cutting rev.",
                         "mean T_c [kN m]", "peak |T_c| [kN m]", "mean F_y [kN]",
                         "specific energy [MJ/m^3]"], prow))
    parts.append("<h2>Self-score against the simulator's truth</h2>")
    parts.append(_score_html(doc.get("score")))
    parts.append("<h2>How to read this</h2><p>Pick failures show as a step in the drum's "
                 "once-per-revolution imbalance (odd drum orders; a healthy two-start drum "
                 "has even orders only); out-of-seam cutting as a change in where on the "
                 "drum the load acts (rock at the top or bottom of the drum) with the "
                 "vertical force telling roof from floor. Thresholds are relative to each "
                 "drum's own running baseline; see <code>docs/report.md</code>. Times are "
                 f"local to {zone}; places on the face are metres from the maingate with the "
                 "shield over the machine, numbered from the maingate. Per-revolution "
                 "statistics are in <code>revolutions.parquet</code>, everything else in "
                 "<code>report.json</code>.</p>")
    parts.append("</body></html>")
    return "\n".join(parts)
