"""The report as a mine receives it: one HTML file, a JSON contract, dated local times.

- report.html carries its figures (``data:`` URIs) and fetches nothing: checked by
  parsing it and, where Debian's ``chromium`` is installed, by loading it alone in a
  headless browser that counts decoded images and blocked requests;
- report.json meets report/report.schema.json (every report of the suite does, see
  tests/conftest.py), with numbers as numbers and the same bytes for the same input;
- revolutions.parquet has a unit on every column and the report's metadata;
- times are ISO 8601 in the zone asked for, dated, so a shift across midnight reads right.
"""

from __future__ import annotations

import base64
import datetime as dt
import json
import re
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from report import ReportOptions, make_report
from report.schema import schema, schema_text
from shearer_cli.main import app

PNG = b"\x89PNG\r\n\x1a\n"
CHROMIUM = Path("/usr/bin/chromium")


class _Refs(HTMLParser):
    """Every URL-carrying attribute of a page, and its images."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []
        self.images: list[str] = []
        self.csp: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        for key in ("src", "href", "srcset", "poster", "data", "action", "background"):
            if a.get(key):
                self.urls.append(str(a[key]))
        if tag == "img":
            self.images.append(str(a.get("src")))
        if tag == "meta" and (a.get("http-equiv") or "").lower() == "content-security-policy":
            self.csp = a.get("content")


def test_page_carries_its_figures(demo_report: tuple[Path, dict[str, Any]]) -> None:
    out, _ = demo_report
    page = (out / "report.html").read_text(encoding="utf-8")
    refs = _Refs()
    refs.feed(page)
    # nothing outside the page: no link, no relative path, no url() in the style sheet
    assert refs.urls and all(u.startswith("data:image/png;base64,") for u in refs.urls)
    assert not re.search(r"url\(", page)
    assert refs.csp is not None and "default-src 'none'" in refs.csp
    figures = sorted((out / "figures").glob("*.png"))
    assert len(refs.images) == len(figures) >= 4
    embedded = {base64.b64decode(u.split(",", 1)[1]) for u in refs.images}
    assert embedded == {f.read_bytes() for f in figures}
    assert all(png.startswith(PNG) for png in embedded)


_PROBE = """<script>
var blocked = [];
document.addEventListener('securitypolicyviolation', function (e) {
  blocked.push(e.blockedURI); });
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; });
  var fetched = performance.getEntriesByType('resource').map(function (r) { return r.name; });
  var pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify({images: imgs.length, decoded: ok.length,
                                    blocked: blocked, fetched: fetched});
  document.body.appendChild(pre);
});
</script>"""


def _probe(page: str, where: Path) -> dict[str, Any]:
    """Load ``page`` alone in headless Chromium; what it decoded, fetched and was refused.

    The probe script needs the page's policy to allow inline scripts: only that is added.
    """
    where.mkdir()
    probed = page.replace("img-src data:;", "img-src data:; script-src 'unsafe-inline';", 1)
    probed = probed.replace("</head>", _PROBE + "</head>", 1)
    (where / "report.html").write_text(probed, encoding="utf-8")
    run = subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         f"--user-data-dir={where / 'profile'}", "--virtual-time-budget=10000", "--dump-dom",
         (where / "report.html").as_uri()],
        capture_output=True, text=True, timeout=120, check=False)
    m = re.search(r"<pre id=\"probe\">(.*?)</pre>", run.stdout, re.S)
    assert m, f"chromium rendered no probe (exit {run.returncode}): {run.stderr[-500:]}"
    import html

    result: dict[str, Any] = json.loads(html.unescape(m.group(1)))
    return result


@pytest.mark.skipif(not CHROMIUM.exists(), reason="headless check needs Debian's chromium "
                    "package (/usr/bin/chromium: apt-get install chromium)")
def test_page_opens_alone_in_a_browser(demo_report: tuple[Path, dict[str, Any]],
                                       tmp_path: Path) -> None:
    out, _ = demo_report
    page = (out / "report.html").read_text(encoding="utf-8")
    seen = _probe(page, tmp_path / "alone")
    n_figures = len(list((out / "figures").glob("*.png")))
    assert seen["images"] == n_figures and seen["decoded"] == n_figures
    assert seen["blocked"] == [] and seen["fetched"] == []
    # the probe sees an outside request when there is one (the check can fail)
    leaky = page.replace("<body>", "<body><img src='figures/timeline.png'>"
                         "<img src='http://example.invalid/x.png'>", 1)
    seen = _probe(leaky, tmp_path / "leaky")
    assert len(seen["blocked"]) == 2 and seen["decoded"] == n_figures


def test_schema_is_draft_2020_12_and_printed(tmp_path: Path) -> None:
    s = schema()
    assert s["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(s)
    r = CliRunner().invoke(app, ["report", "--schema"])
    assert r.exit_code == 0 and json.loads(r.stdout) == s
    assert r.stdout == schema_text()


def test_report_meets_schema_with_numbers_as_numbers(
        demo_report: tuple[Path, dict[str, Any]]) -> None:
    out, _ = demo_report
    doc = json.loads((out / "report.json").read_text())
    jsonschema.Draft202012Validator(schema()).validate(doc)
    sc = doc["input"]["scenario"]
    assert sc["seed"] == 7 and isinstance(sc["seed"], int)
    assert sc["duration_s"] == 180.0 and isinstance(sc["start_time_ns"], int)
    assert sc["name"] == "demo"
    assert "timing_s" not in doc
    # an off-schema document fails validation (the contract can fail)
    bad = json.loads(json.dumps(doc))
    bad["input"]["scenario"]["seed"] = "7"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.Draft202012Validator(schema()).validate(bad)


def test_same_input_same_bytes(demo_estimate: Path, demo_log: Path, tmp_path: Path,
                               demo_report: tuple[Path, dict[str, Any]]) -> None:
    out, _ = demo_report
    again = tmp_path / "again"
    make_report(demo_estimate, ReportOptions(out_dir=again, log=demo_log, tz="UTC"))
    for name in ("report.json", "report.html", "revolutions.parquet", "events.mcap"):
        assert (again / name).read_bytes() == (out / name).read_bytes(), name
    timed = make_report(demo_estimate, ReportOptions(out_dir=tmp_path / "timed",
                                                     log=demo_log, figures=False,
                                                     timings=True))
    assert set(timed.document["timing_s"]) == {"estimate", "analysis", "figures", "total"}


def test_revolutions_parquet_units_and_metadata(
        demo_report: tuple[Path, dict[str, Any]]) -> None:
    out, doc = demo_report
    pf = pq.ParquetFile(out / "revolutions.parquet")
    sch = pf.schema_arrow
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in sch}
    assert all(units.values()), [n for n, u in units.items() if not u]
    assert units["T_c_mean"] == "N m" and units["F_y_peak"] == "N"
    assert units["T_c_order1_phase_rad"] == "rad" and units["power_w"] == "W"
    meta = {k.decode(): v.decode() for k, v in (sch.metadata or {}).items()}
    assert meta["generator"] == "shearer report" and meta["schema_version"] == "1"
    assert meta["source_estimate"] == doc["input"]["estimate"]
    assert meta["time_zone"] == "UTC" and meta["face_origin_source"] in ("log", "none")


def _iso(s: str) -> dt.datetime:
    return dt.datetime.fromisoformat(s)


def test_times_are_dated_in_the_zone_asked(demo_estimate: Path, demo_log: Path,
                                           tmp_path: Path,
                                           demo_report: tuple[Path, dict[str, Any]]) -> None:
    _, utc = demo_report
    # the demo starts 06:00 UTC: 16:00 in Brisbane (UTC+10, no daylight saving) and
    # 2026-01-04 22:00 in Vancouver (UTC-8), the day before
    for zone, day, hour in (("Australia/Brisbane", 5, 16), ("America/Vancouver", 4, 22)):
        res = make_report(demo_estimate, ReportOptions(out_dir=tmp_path / zone.split("/")[1],
                                                       log=demo_log, tz=zone, figures=False))
        doc = res.document
        start = _iso(doc["input"]["start_time"])
        assert (start.day, start.hour) == (day, hour) and doc["input"]["time_zone"] == zone
        for e, e_utc in zip(doc["events"], utc["events"], strict=True):
            assert e["start_time_ns"] == e_utc["start_time_ns"]      # UTC ns as before
            t = _iso(e["start_time"])
            assert t.timestamp() == pytest.approx(e["start_time_ns"] * 1e-9, abs=1e-3)
            assert t.utcoffset() == start.utcoffset()
        page = (tmp_path / zone.split("/")[1] / "report.html").read_text()
        assert f"2026-01-0{day} {hour}:00:00" in page and zone in page


def test_shift_across_midnight_reads_its_dates() -> None:
    from report.document import _time
    from report.when import iso, resolve_zone

    zone = resolve_zone("Europe/Warsaw")
    before = 1767653940 * 10**9   # 2026-01-05 22:59 UTC = 23:59 in Warsaw
    after = before + 120 * 10**9
    assert _time(iso(before, zone)) == "2026-01-05 23:59:00"
    assert _time(iso(after, zone)) == "2026-01-06 00:01:00"
    # summer time: the offset follows the date (+02:00 in July)
    assert iso(1783000000 * 10**9, zone).endswith("+02:00")  # type: ignore[union-attr]


def test_bad_zone_is_a_usage_error(demo_estimate: Path, tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["report", str(demo_estimate), "-o", str(tmp_path / "r"),
                                 "--tz", "Mars/Olympus", "-q"])
    assert r.exit_code == 2
    assert r.stderr.strip().splitlines() == [
        "shearer: error: --tz: unknown time zone 'Mars/Olympus' (an IANA name such as "
        "Europe/Warsaw or Australia/Brisbane, or UTC)"]
    assert not (tmp_path / "r").exists()


def test_places_from_the_maingate_with_shields(demo_report: tuple[Path, dict[str, Any]],
                                               demo_log: Path) -> None:
    _, doc = demo_report
    frame = doc["input"]["face_frame"]
    # the simulator writes its position system (/face_position): the demo starts at
    # 100 m from the maingate, on shield 58 of 1.75 m
    assert frame["source"] == "log" and frame["origin_m"] == pytest.approx(100.0, abs=0.01)
    assert frame["origin_m"] == pytest.approx(doc["score"]["face_frame_offset_m"], abs=0.05)
    from formats import LogReader

    with LogReader(demo_log) as r:
        truth = json.loads(r.metadata["shearer.truth"]["events"])
        pos = r.read_columns("/face_position", ["maingate_distance_m", "shield"])
        odo = r.read_columns("/haulage", ["face_position_m"])
    # the position system is the odometry referenced to the maingate, and its shield
    dist = np.asarray(pos["maingate_distance_m"])
    at = np.interp(np.asarray(pos.log_time_ns, dtype=float),
                   np.asarray(odo.log_time_ns, dtype=float), np.asarray(odo["face_position_m"]))
    assert np.allclose(dist - at, 100.0, atol=1e-3)
    assert np.array_equal(np.asarray(pos["shield"]), np.floor(dist / 1.75).astype(int) + 1)
    assert len(pos.log_time_ns) == pytest.approx(180 * 5, abs=1)     # 5 Hz
    true_pick = next(t for t in truth if t["kind"] == "pick_failure")
    pick = next(e for e in doc["events"] if e["kind"] == "pick_failure")
    # where the pick was lost, as the truth has it (from the maingate), within 0.5 m
    assert pick["maingate_start_m"] == pytest.approx(true_pick["face_start_m"], abs=0.5)
    assert pick["maingate_start_m"] == pytest.approx(pick["face_start_m"] + 100.0, abs=0.01)
    for e in doc["events"]:
        for key in ("start", "end"):
            if e[f"maingate_{key}_m"] is not None:
                assert e[f"shield_{key}"] == int(e[f"maingate_{key}_m"] // 1.75) + 1
    page = (demo_report[0] / "report.html").read_text()
    assert f"{pick['maingate_start_m']:.1f} m (shield {pick['shield_start']})" in page
    assert "odometry" not in " ".join(r for r in re.findall(r"<td>[^<]*</td>", page)
                                      if " m " in r)


def test_face_origin_for_an_odometry_only_log(demo_estimate: Path, demo_log: Path,
                                              tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    from report import build

    real = build.read_log_extras

    def odometry_only(path: Path) -> Any:   # a log without a position system
        ex = real(path)
        return type(ex)(ex.path, ex.arms, ex.truth_events, ex.scenario)

    monkeypatch.setattr(build, "read_log_extras", odometry_only)
    plain = make_report(demo_estimate, ReportOptions(out_dir=tmp_path / "a", log=demo_log,
                                                     figures=False)).document
    assert plain["input"]["face_frame"]["source"] == "none"
    assert all(e["maingate_start_m"] is None and e["shield_start"] is None
               for e in plain["events"])
    assert "odometry" in (tmp_path / "a" / "report.html").read_text()
    for given, origin in (("shield:58", 57.5 * 1.75), ("100", 100.0)):
        doc = make_report(demo_estimate, ReportOptions(
            out_dir=tmp_path / given.replace(":", ""), log=demo_log, figures=False,
            face_origin=given)).document
        frame = doc["input"]["face_frame"]
        assert (frame["source"], frame["given"]) == ("option", given)
        assert frame["origin_m"] == pytest.approx(origin, abs=1e-9)
        assert "--face-origin" in frame["description"]
        for e, e0 in zip(doc["events"], plain["events"], strict=True):
            assert e["maingate_start_m"] == pytest.approx(e0["face_start_m"] + origin,
                                                          abs=1e-3)


@pytest.mark.parametrize(("value", "says"), [
    ("shield:900", "shield 900 is not on the face (shields 1-171)"),
    ("-3", "-3 m is off the face"), ("middle", "neither metres from the maingate")])
def test_bad_face_origin_is_one_line_exit_2(value: str, says: str, demo_estimate: Path,
                                           demo_log: Path, tmp_path: Path) -> None:
    # an estimate, and a log (refused before the estimate is made: nothing written)
    for source, out in ((demo_estimate, tmp_path / "r"), (demo_log, tmp_path / "r2")):
        r = CliRunner().invoke(app, ["report", str(source), "-o", str(out),
                                     f"--face-origin={value}", "-q"])
        assert r.exit_code == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("shearer: error: --face-origin: ")
        assert says in lines[0]
        assert not out.exists()


def test_docs_describe_every_field() -> None:
    from report.schema import field_rows, field_table

    docs = (Path(__file__).parents[2] / "docs" / "report.md").read_text(encoding="utf-8")
    assert field_table() in docs      # docs/report.md carries the schema's own table
    assert all(text for _, _, text in field_rows() if not _.endswith("[]"))


def test_events_mcap_and_the_foxglove_layout(demo_report: tuple[Path, dict[str, Any]],
                                             demo_log: Path) -> None:
    from formats import LogReader
    from formats.msgdefs import default_registry

    out, doc = demo_report
    with LogReader(out / "events.mcap") as r:
        ev = r.read_columns("/report/events", ["level", "message"])
        assert next(iter(ev.log_time_ns)) == doc["events"][0]["start_time_ns"]
        n_ends = sum(1 for e in doc["events"] if e["end_time_ns"] is not None)
        assert len(ev.log_time_ns) == len(doc["events"]) + n_ends
        forces = r.read_columns("/report/forces", ["t_cr"])
        assert len(forces.log_time_ns) == pytest.approx(doc["input"]["duration_s"] * 10, abs=2)
        topics = {t: c.msgtype for t, c in r.channels.items()}
    with LogReader(demo_log) as r:
        topics.update({t: c.msgtype for t, c in r.channels.items()})
    # every plot path of the shipped layout names a topic and a field the shift's log or
    # events.mcap carries
    layout = json.loads((Path(__file__).parents[2] / "sample_data"
                         / "shift.foxglove-layout.json").read_text())
    reg = default_registry()
    paths = [p["value"] for c in layout["configById"].values() for p in c.get("paths", [])]
    paths += [c["topicToRender"] for c in layout["configById"].values()
              if "topicToRender" in c]
    assert len(paths) >= 7
    for value in paths:
        topic, _, field = value.partition(".")
        assert topic in topics, value
        if field:
            assert field in {f.name for f in reg.get(topics[topic]).fields}, value


def test_plot_axes_are_dated_across_midnight() -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    import numpy as np

    from report import figures as fg
    from report.when import resolve_zone

    zone = resolve_zone("Europe/Warsaw")
    start = 1767653400 * 10**9          # 2026-01-05 23:50 in Warsaw (22:50 UTC)
    t = start + np.arange(0, 20 * 60 * 10**9, 10**9, dtype=np.int64)
    fig, ax = plt.subplots()
    ax.plot(fg._dates(t), np.zeros(t.size))
    fg._time_axis(ax, zone)
    fig.canvas.draw()
    labels = [x.get_text() for x in ax.get_xticklabels()]
    plt.close(fig)
    # local times of day, and the new date where the night shift crosses midnight
    assert "23:55" in labels and "00:00\n2026-01-06" in labels, labels
    assert ax.get_xlabel() == "time (Europe/Warsaw)"
