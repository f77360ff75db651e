"""`shearer report` end to end on the demo scenario: events, JSON, HTML, figures, CLI.

The estimate here is the simulator's truth plus estimator-sized noise
(:func:`tests.report.helpers.estimate_from_truth`); ``test_report_of_a_log`` runs the
estimator itself.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from report import ReportOptions, build, make_report
from report.document import data_uri
from shearer_cli.main import app

PNG = b"\x89PNG\r\n\x1a\n"
EVENT_KEYS = {"kind", "drum", "start_time_ns", "end_time_ns", "face_start_m", "face_end_m",
              "confidence"}


def test_demo_events_are_found(demo_report: tuple[Path, dict[str, Any]]) -> None:
    _, doc = demo_report
    ev = doc["events"]
    picks = [e for e in ev if e["kind"] == "pick_failure"]
    seams = [e for e in ev if e["kind"] == "out_of_seam"]
    assert len(picks) == 1 and len(seams) == 2
    p = picks[0]
    t0 = doc["input"]["start_time_ns"]
    assert p["drum"] == "right"
    assert 55.0 <= (p["start_time_ns"] - t0) * 1e-9 <= 60.0   # lost at 55 s
    assert (p["detected_time_ns"] - t0) * 1e-9 <= 55.0 + 20 * 1.35
    # pick 12 sits at 1.161 rad (model/lacing.py); the neighbouring vane lines are
    # 0.18 rad away
    assert abs(math.remainder(p["pick_angle_rad"] - 1.161, 2 * math.pi)) < 0.15
    assert 12 in [c["pick_index"] for c in p["candidates"]]
    assert p["end_time_ns"] is None and p["face_end_m"] is None
    roof, floor = sorted(seams, key=lambda e: e["start_time_ns"])
    assert (roof["drum"], roof["contact"]) == ("right", "roof")
    assert (floor["drum"], floor["contact"]) == ("left", "floor")
    assert 83.0 <= (roof["start_time_ns"] - t0) * 1e-9 <= 92.0
    assert 128.0 <= (floor["start_time_ns"] - t0) * 1e-9 <= 137.0


def test_demo_scores_itself(demo_report: tuple[Path, dict[str, Any]]) -> None:
    _, doc = demo_report
    sc = doc["score"]
    assert sc["pick_failure"]["recall"] == 1.0 and sc["pick_failure"]["precision"] == 1.0
    assert sc["out_of_seam"]["recall"] == 1.0 and sc["out_of_seam"]["precision"] == 1.0
    assert sc["pick_failure"]["latency_revolutions"]["max"] <= 20
    # face positions in the truth frame: the demo starts 100 m along the face
    assert sc["face_frame_offset_m"] == pytest.approx(100.0, abs=0.5)
    assert sc["out_of_seam"]["face_start_error_m"]["max"] < 2.0
    assert sc["out_of_seam"]["face_end_error_m"]["max"] < 2.0
    assert sc["out_of_seam"]["contact_correct"] == 1.0


def test_json_schema(demo_report: tuple[Path, dict[str, Any]]) -> None:
    out, doc = demo_report
    on_disk = json.loads((out / "report.json").read_text())
    assert on_disk["schema_version"] == 1
    assert on_disk["events"] == doc["events"]
    for e in on_disk["events"]:
        assert set(e) >= EVENT_KEYS
        assert e["kind"] in ("pick_failure", "out_of_seam")
        assert e["drum"] in ("left", "right")
        assert 0.0 <= e["confidence"] <= 1.0
        if e["kind"] == "pick_failure":
            assert isinstance(e["pick_index"], int) and 0 <= e["pick_angle_rad"] < 2 * math.pi
        else:
            assert e["contact"] in ("roof", "floor") and e["end_time_ns"] > e["start_time_ns"]
    stats = on_disk["statistics"]
    assert set(stats["shift"]) == {"left", "right"}
    right = stats["shift"]["right"]
    assert {"mean", "rms", "peak"} <= set(right["T_c"])
    assert [o["order"] for o in right["drum_orders"]["T_c"]] == [1, 2, 3, 4, 5, 6]
    # the default machine cuts coal at about 1.5 MJ/m^3 (K_c of coal)
    assert 1.0 < stats["shift"]["right"]["specific_energy_mj_m3"]["mean"] < 2.5
    assert len(stats["passes"]) == 1 and stats["passes"][0]["leading_drum"] == "right"
    assert stats["face_bins"] and stats["face_bin_m"] == 5.0


def test_outputs_written(demo_report: tuple[Path, dict[str, Any]]) -> None:
    out, _ = demo_report
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert {"timeline.png", "face.png", "evidence.png", "angle_pick1.png",
            "spectrum_pick1.png"} <= set(figs)
    for f in figs:
        assert (out / "figures" / f).read_bytes()[:8] == PNG
    page = (out / "report.html").read_text()
    for f in figs:  # each figure inside the page, as the PNG written beside it
        assert data_uri((out / "figures" / f).read_bytes()) in page
    table = pq.read_table(out / "revolutions.parquet")
    assert {"drum", "t_start_ns", "T_c_mean", "T_c_order1_amplitude", "specific_energy_j_m3",
            "imbalance_share", "out_of_seam_score"} <= set(table.column_names)
    # nothing half-written left behind
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]


def test_detection_never_reads_the_truth(demo_estimate: Path, demo_log: Path,
                                         tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         demo_report: tuple[Path, dict[str, Any]]) -> None:
    real = build.read_log_extras

    def without_truth(path: Path) -> Any:
        ex = real(path)
        return dataclasses.replace(ex, truth_events=None)

    monkeypatch.setattr(build, "read_log_extras", without_truth)
    res = make_report(demo_estimate, ReportOptions(out_dir=tmp_path, log=demo_log,
                                                   figures=False))
    assert res.document["events"] == demo_report[1]["events"]
    assert res.document["score"] is None


def test_healthy_plain_coal_has_no_event(plain_estimate: Path, plain_log: Path,
                                         tmp_path: Path) -> None:
    res = make_report(plain_estimate, ReportOptions(out_dir=tmp_path, log=plain_log,
                                                    figures=False))
    assert res.document["events"] == []
    assert res.document["summary"]["verdict"].startswith("No pick failure")


def test_report_without_log(demo_estimate: Path, tmp_path: Path) -> None:
    # the estimate names its source log; moved away, the report still works (odometry
    # only for the drum motion, no self-score)
    table = pq.read_table(demo_estimate)
    meta = dict(table.schema.metadata or {})
    meta[b"source_log"] = b"/nonexistent/demo.mcap"
    moved = tmp_path / "moved.parquet"
    pq.write_table(table.replace_schema_metadata(meta), moved)
    res = make_report(moved, ReportOptions(out_dir=tmp_path / "r", figures=False))
    assert res.document["score"] is None
    assert any("no log found" in w for w in res.warnings)
    kinds = sorted(e["kind"] for e in res.document["events"])
    assert kinds == ["out_of_seam", "out_of_seam", "pick_failure"]


runner = CliRunner()


@pytest.fixture
def no_figures(monkeypatch: pytest.MonkeyPatch) -> None:
    """The CLI tests are about exit codes and text: skip drawing (seconds a report)."""
    monkeypatch.setattr(build, "_figures", lambda *a, **k: [])


def _cli(*args: str) -> Any:
    return runner.invoke(app, ["report", *args])


def test_cli_fail_on_exit_codes(demo_estimate: Path, demo_log: Path, plain_estimate: Path,
                                plain_log: Path, tmp_path: Path, no_figures: None) -> None:
    r = _cli(str(demo_estimate), "--log", str(demo_log), "--out-dir", str(tmp_path / "a"),
             "--fail-on", "pick_failure", "-q")
    assert r.exit_code == 1, r.output
    assert "pick_failure" in r.stderr
    r = _cli(str(plain_estimate), "--log", str(plain_log), "--out-dir", str(tmp_path / "b"),
             "--fail-on", "pick_failure,out_of_seam", "-q")
    assert r.exit_code == 0, r.output
    r = _cli(str(plain_estimate), "--out-dir", str(tmp_path / "c"), "--fail-on", "rocks")
    assert r.exit_code == 2
    assert "unknown event kind 'rocks'" in r.output + r.stderr


def test_cli_summary_and_json(demo_estimate: Path, demo_log: Path, tmp_path: Path,
                              no_figures: None) -> None:
    r = _cli(str(demo_estimate), "--log", str(demo_log), "--out-dir", str(tmp_path / "s"))
    assert r.exit_code == 0, r.output
    assert "Found 1 lost pick and 2 out-of-seam episodes." in r.stdout
    assert "specific energy" in r.stdout and "[MJ/m^3]" in r.stdout
    r = _cli(str(demo_estimate), "--log", str(demo_log), "--out-dir", str(tmp_path / "j"),
             "--json")
    assert r.exit_code == 0
    doc = json.loads(r.stdout)
    assert doc["schema_version"] == 1 and len(doc["events"]) == 3


def test_cli_refuses_existing_outputs(plain_estimate: Path, tmp_path: Path,
                                      no_figures: None) -> None:
    out = tmp_path / "o"
    assert _cli(str(plain_estimate), "--out-dir", str(out), "-q").exit_code == 0
    before = (out / "report.json").stat().st_mtime_ns
    r = _cli(str(plain_estimate), "--out-dir", str(out), "-q")
    assert r.exit_code == 2
    assert "already exists (use --force" in r.stderr and "Traceback" not in r.output
    assert (out / "report.json").stat().st_mtime_ns == before
    assert _cli(str(plain_estimate), "--out-dir", str(out), "-q", "--force").exit_code == 0


@pytest.mark.parametrize("case", ["missing", "text", "columns", "directory", "not-shearer"])
def test_cli_bad_input_is_one_line_exit_3(case: str, tmp_path: Path,
                                          no_figures: None) -> None:
    if case == "missing":
        target = tmp_path / "nothing.parquet"
        msg = "no such file"
    elif case == "text":
        target = tmp_path / "notes.parquet"
        target.write_text("not parquet\n")
        msg = "not a Parquet file"
    elif case == "columns":
        target = tmp_path / "other.parquet"
        pq.write_table(pa.table({"a": np.arange(3)}), target)
        msg = "not a shearer estimate: missing columns log_time_ns"
    elif case == "directory":
        target = tmp_path
        msg = "is a directory"
    else:
        from formats import LogWriter

        target = tmp_path / "chatter.mcap"
        with LogWriter(target) as w:
            ch = w.add_channel("/chatter", "shearer_msgs/msg/Inclinometer")
            w.write_columns(ch, np.arange(10, dtype=np.int64), {"pitch_rad": np.zeros(10)})
        msg = "not a shearer log"
    r = _cli(str(target), "--out-dir", str(tmp_path / "out"), "-q")
    assert r.exit_code == 3, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("shearer: error: ") and msg in lines[0]
    assert not (tmp_path / "out" / "report.json").exists()


def test_failure_midway_leaves_no_report(demo_estimate: Path, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*_: object, **__: object) -> bytes:
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(build, "render_html", broken, raising=False)
    from report import document

    monkeypatch.setattr(document, "render_html", broken)
    with pytest.raises(RuntimeError, match="disk on fire"):
        make_report(demo_estimate, ReportOptions(out_dir=tmp_path, figures=False))
    assert not (tmp_path / "report.json").exists()
    assert not [p for p in tmp_path.rglob("*") if p.name.startswith(".")]


def test_cli_damaged_log_exit_4(plain_estimate: Path, tmp_path: Path,
                                no_figures: None) -> None:
    # shearer estimate marks the estimate of a damaged log; the report says so and
    # exits with 4 after reporting the readable part
    table = pq.read_table(plain_estimate)
    meta = dict(table.schema.metadata or {})
    meta[b"damaged"] = b"chunk at byte 1234 lost (CRC)"
    damaged = tmp_path / "damaged.parquet"
    pq.write_table(table.replace_schema_metadata(meta), damaged)
    r = _cli(str(damaged), "--out-dir", str(tmp_path / "d"), "-q")
    assert r.exit_code == 4, r.output
    assert "damaged (chunk at byte 1234 lost (CRC))" in r.stderr
    assert (tmp_path / "d" / "report.json").exists()


def _with_meta(src: Path, dst: Path, **meta: str) -> Path:
    table = pq.read_table(src)
    m = dict(table.schema.metadata or {})
    m.update({k.encode(): v.encode() for k, v in meta.items()})
    pq.write_table(table.replace_schema_metadata(m), dst)
    return dst


def test_cli_diverged_estimate_exit_5(plain_estimate: Path, tmp_path: Path,
                                      no_figures: None) -> None:
    # the estimate's metadata 'diverged' (shearer estimate exits 5 on it) reaches the
    # report: a warning, the JSON, and exit 5 after the report is written
    t0 = int(pq.read_table(plain_estimate, columns=["log_time_ns"]).column(0)[0].as_py())
    div = [{"start_ns": t0 + 20_000_000_000, "end_ns": t0 + 80_000_000_000, "start_s": 20.0,
            "duration_s": 60.0, "mean_nis_per_row": 7.5, "peak_nis_per_row": 12.0}]
    est = _with_meta(plain_estimate, tmp_path / "div.parquet", diverged=json.dumps(div))
    r = _cli(str(est), "--out-dir", str(tmp_path / "d"), "-q")
    assert r.exit_code == 5, r.output
    assert "estimator diverged from 20.0 s for 60 s" in r.stderr
    doc = json.loads((tmp_path / "d" / "report.json").read_text())
    assert doc["estimate_quality"]["diverged"] == div
    assert any("diverged" in w for w in doc["warnings"])
    html_page = (tmp_path / "d" / "report.html").read_text()
    assert "estimator diverged from 20.0 s" in html_page
    # a --fail-on gate that finds nothing still exits 5: the verdict is not to be trusted
    r = _cli(str(est), "--out-dir", str(tmp_path / "d"), "-q", "--force",
             "--fail-on", "pick_failure")
    assert r.exit_code == 5, r.output


def test_dropouts_are_visible_in_the_report(plain_estimate: Path, tmp_path: Path) -> None:
    # a 3 s dropout of every sensor: prediction-only steps flagged in 'gap' and the
    # channel spans in the metadata; the report lists them, warns and hatches the timeline
    table = pq.read_table(plain_estimate)
    t = table.column("log_time_ns").to_numpy()
    gap = table.column("gap").to_numpy(zero_copy_only=False).copy()
    t_a, t_b = int(t[0]) + 50_000_000_000, int(t[0]) + 53_000_000_000
    gap[(t >= t_a) & (t <= t_b)] = True
    col = table.schema.get_field_index("gap")
    table = table.set_column(col, table.schema.field("gap"), pa.array(gap))
    drop = [{"channel": "/imu/chassis", "start_ns": t_a, "end_ns": t_b, "start_s": 50.0,
             "duration_s": 3.0}]
    meta = dict(table.schema.metadata or {})
    meta[b"dropouts"] = json.dumps(drop).encode()
    meta[b"dropout_counts"] = json.dumps({"/imu/chassis": 1}).encode()
    src = tmp_path / "gap.parquet"
    pq.write_table(table.replace_schema_metadata(meta), src)
    res = make_report(src, ReportOptions(out_dir=tmp_path / "r"))
    q = res.document["estimate_quality"]
    assert q["dropouts"] == drop
    (span,) = q["prediction_only"]
    assert span["start_s"] == pytest.approx(50.0, abs=0.05)
    assert span["duration_s"] == pytest.approx(3.0, abs=0.05)
    assert any("longest 3.0 s on /imu/chassis at 50.0 s" in w for w in res.warnings)
    assert not res.diverged and res.damaged is None
    assert (tmp_path / "r" / "figures" / "timeline.png").read_bytes().startswith(PNG)
