"""Acceptance on seeds the detectors were not tuned on (slow: minutes to hours).

The thresholds were chosen on seeds 1-3 and the shift of seed 11 (docs/report.md).
Here: ``demo`` seeds 21-23, the full ``plain-coal`` log for seeds 21-22 and 2-hour
``shift`` slices of seeds 12-16 with twelve lost picks per drum and shift (the default,
one, gives too few to count),
each simulated, estimated with ``harmonic7-odd`` and reported. The criteria (the
issue's): lost picks recall and precision >= 95 %, median latency <= 20 revolutions;
out-of-seam episodes at least 2 m long and 0.1 m deep recall >= 95 %, precision >= 95 %,
start and end within 2 m; nothing at all on healthy plain coal; the report of an 8-hour
shift in under a minute beyond the estimate.
"""

from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from estimator.pipeline import EstimateOptions, estimate_log
from model.params import ShearerParams, default_params_path, load_params
from report import ReportOptions, make_report
from sim import simulate

pytestmark = pytest.mark.slow


def _report(tmp: Path, scenario: str, seed: int, duration: float | None,
            params: ShearerParams) -> dict[str, Any]:
    log = tmp / f"{scenario}{seed}.mcap"
    # the matched world (the detectors' thresholds were chosen there, docs/report.md)
    simulate(scenario, duration, seed, params, log, ideal=True)
    est = estimate_log(log, tmp / f"{scenario}{seed}.estimate", params,
                       EstimateOptions(design="harmonic7-odd"))
    res = make_report(est.parquet, ReportOptions(out_dir=tmp / f"{scenario}{seed}.report",
                                                 log=log, figures=False))
    return res.document


def _many_picks(tmp: Path) -> ShearerParams:
    text = default_params_path().read_text()
    many = re.sub(r"^lost_pick_rate\s*=\s*[0-9.]+", "lost_pick_rate = 12.0", text,
                  flags=re.MULTILINE)
    assert many != text
    path = tmp / "picks12.toml"
    path.write_text(many)
    return load_params(path)


def test_healthy_plain_coal_has_no_event(tmp_path: Path, params: ShearerParams) -> None:
    for seed in (21, 22):
        doc = _report(tmp_path, "plain-coal", seed, None, params)
        assert doc["events"] == [], seed


def _totals(docs: list[dict[str, Any]]) -> dict[str, Any]:
    p = {"true": 0, "detected": 0, "matched": 0}
    s = {"true": 0, "detected": 0, "found_elig": 0, "elig": 0, "correct": 0}
    lat: list[float] = []
    face: list[float] = []
    for d in docs:
        sp, ss = d["score"]["pick_failure"], d["score"]["out_of_seam"]
        p["true"] += sp["true"]
        p["detected"] += sp["detected"]
        p["matched"] += sp["matched"]
        s["true"] += ss["true"]
        s["detected"] += ss["detected"]
        s["elig"] += ss["acceptance_subset"]["true"]
        s["found_elig"] += ss["acceptance_subset"]["found"]
        s["correct"] += ss["detected"] - len(ss["false"])
        if sp["latency_revolutions"]["median"] is not None:
            lat.append(sp["latency_revolutions"]["median"])
        for k in ("face_start_error_m", "face_end_error_m"):
            if ss[k]["max"] is not None:
                face.append(ss[k]["max"])
    return {"picks": p, "seam": s, "latency_medians": lat, "face_max": face}


def test_demo_and_shift_slices(tmp_path: Path, params: ShearerParams) -> None:
    docs = [_report(tmp_path, "demo", s, None, params) for s in (21, 22, 23)]
    many = _many_picks(tmp_path)
    docs += [_report(tmp_path, "shift", s, 7200.0, many) for s in (12, 13, 14, 15, 16)]
    tot = _totals(docs)
    p, s = tot["picks"], tot["seam"]
    assert p["matched"] / p["true"] >= 0.95, tot
    assert p["matched"] / p["detected"] >= 0.95, tot
    assert float(np.median(tot["latency_medians"])) <= 20, tot
    assert s["found_elig"] / s["elig"] >= 0.95, tot
    assert s["correct"] / s["detected"] >= 0.95, tot
    assert max(tot["face_max"]) <= 2.0, tot


def test_eight_hour_shift_reports_in_under_a_minute(tmp_path: Path) -> None:
    # An 8-hour estimate: a 2-hour one repeated four times along the shift (the report's
    # cost does not depend on what it finds).
    params = load_params()
    log = tmp_path / "shift.mcap"
    simulate("shift", 7200.0, 21, params, log)
    est = estimate_log(log, tmp_path / "shift2h", params,
                       EstimateOptions(design="harmonic7-odd"))
    table = pq.read_table(est.parquet)
    t = table.column("log_time_ns").to_numpy()
    span = int(t[-1] - t[0]) + 20_000_000
    col = table.schema.get_field_index("log_time_ns")
    parts = [table.set_column(col, "log_time_ns", pa.array(t + k * span)) for k in range(4)]
    eight = tmp_path / "shift8h.parquet"
    pq.write_table(pa.concat_tables(parts).replace_schema_metadata(table.schema.metadata),
                   eight)
    started = time.perf_counter()
    make_report(eight, ReportOptions(out_dir=tmp_path / "rep"))
    assert time.perf_counter() - started < 60.0
