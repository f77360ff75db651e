"""Samples: NaN and infinities, duplicated and out-of-order times, clock jumps, dropouts.

End to end through ``shearer estimate`` on synthetic logs with one defect each, and the
checks of :mod:`estimator.timebase` and :func:`estimator.problem.unwrap_angle` alone.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from estimator.pipeline import required_topics
from estimator.problem import unwrap_angle
from estimator.timebase import BIN_S, DROPOUT_S, audit_channel
from tests.estimator.synthetic import T0_NS

from .conftest import Invoke, estimate, warnings
from .logs import S, Span, select, set_stamps, variant, write

BITS = {t: i for i, t in enumerate(required_topics())}


def _meta(prefix: Path) -> dict[str, Any]:
    m = pq.read_schema(f"{prefix}.parquet").metadata
    return {k.decode(): json.loads(v) for k, v in m.items()
            if k in (b"dropouts", b"clock_overlaps", b"clock_jumps", b"duplicates",
                     b"nan_samples", b"diverged")}


def _columns(prefix: Path, *names: str) -> dict[str, np.ndarray]:
    t = pq.read_table(f"{prefix}.parquet", columns=list(names))
    return {n: t.column(n).to_numpy() for n in names}


def _warned(result: Any, *parts: str) -> str:
    found = [w for w in warnings(result) if all(p in w for p in parts)]
    assert len(found) == 1, (parts, result.output)
    return found[0]


# --- end to end -----------------------------------------------------------------------


def test_nan_and_infinite_samples_are_skipped_and_counted(shearer: Invoke, span: Span,
                                                          tmp_path: Path) -> None:
    def spoil(s: Span) -> None:
        s["/strain"]["arm_left_microstrain"][[100, 200, 300]] = np.nan
        s["/haulage"]["force_left_n"][50] = np.inf        # a known input, not a measurement
        s["/imu/chassis_left"]["linear_acceleration.y"][10:15] = -np.inf

    log = write(tmp_path / "log.mcap", variant(span, spoil))
    r = estimate(shearer, log, tmp_path / "est", code=0)
    _warned(r, "/strain: skipped 3 samples with NaN or infinite values")
    _warned(r, "/haulage: skipped 1 samples")
    _warned(r, "/imu/chassis_left: skipped 5 samples")
    assert _meta(tmp_path / "est")["nan_samples"] == {
        "/strain": 3, "/haulage": 1, "/imu/chassis_left": 5}
    forces = pq.read_table(tmp_path / "est.parquet").to_pandas()
    assert np.isfinite(forces.drop(columns=["log_time_ns"]).to_numpy(float)).all()


def test_duplicated_samples_are_dropped_and_counted(shearer: Invoke, span: Span,
                                                    healthy_estimate: Path,
                                                    tmp_path: Path) -> None:
    def repeat(s: Span) -> None:
        n = len(s["/cutter"]["log_time_ns"])
        select(s["/cutter"], np.sort(np.r_[np.arange(n), np.arange(500, 512)]))

    log = write(tmp_path / "log.mcap", variant(span, repeat))
    r = estimate(shearer, log, tmp_path / "est", code=0)
    _warned(r, "/cutter: 12 samples with a duplicated log time dropped")
    assert _meta(tmp_path / "est")["duplicates"] == {"/cutter": 12}
    # exact repeats: nothing else changes
    a = _columns(tmp_path / "est", "F_xl", "T_cr")
    b = _columns(healthy_estimate, "F_xl", "T_cr")
    np.testing.assert_array_equal(a["F_xl"], b["F_xl"])
    np.testing.assert_array_equal(a["T_cr"], b["T_cr"])


def test_sensor_dropout_is_warned_flagged_and_predicted_through(shearer: Invoke, span: Span,
                                                                tmp_path: Path) -> None:
    def silence(s: Span) -> None:
        t = s["/strain"]["log_time_ns"]
        select(s["/strain"], (t < T0_NS + 8 * S) | (t >= T0_NS + 11 * S))

    log = write(tmp_path / "log.mcap", variant(span, silence))
    r = estimate(shearer, log, tmp_path / "est", code=0)
    line = _warned(r, "/strain: no data for 3.0 s from 8.0 s", "dropout")
    assert "prediction from the other channels" in line
    (d,) = _meta(tmp_path / "est")["dropouts"]
    assert d["channel"] == "/strain" and d["duration_s"] == pytest.approx(3.0, abs=0.01)
    cols = _columns(tmp_path / "est", "log_time_ns", "dropout", "gap", "F_nl")
    inside = (cols["log_time_ns"] > T0_NS + 8.1 * S) & (cols["log_time_ns"] < T0_NS + 10.9 * S)
    assert (cols["dropout"][inside] == 1 << BITS["/strain"]).all()
    assert (cols["dropout"][~inside & (cols["log_time_ns"] < T0_NS + 7.9 * S)] == 0).all()
    assert not cols["gap"].any()                     # the other channels still measure
    assert np.isfinite(cols["F_nl"]).all()


def test_forward_clock_jump_is_a_dropout_of_every_channel(shearer: Invoke, span: Span,
                                                          tmp_path: Path) -> None:
    def jump(s: Span) -> None:
        for cols in s.values():
            t = cols["log_time_ns"]
            cols["log_time_ns"] = np.where(t >= T0_NS + 12 * S, t + 4 * S, t)

    log = write(tmp_path / "log.mcap", variant(span, jump))
    r = estimate(shearer, log, tmp_path / "est", code=0)
    _warned(r, "all channels: no data for 4.0 s from 12.0 s", "clock jumped forward")
    cols = _columns(tmp_path / "est", "log_time_ns", "gap", "dropout")
    inside = (cols["log_time_ns"] > T0_NS + 12.1 * S) & (cols["log_time_ns"] < T0_NS + 15.9 * S)
    assert cols["gap"][inside].all() and (cols["dropout"][inside] == 2 ** len(BITS) - 1).all()


def test_clock_set_back_drops_the_overlap_and_exits_4(shearer: Invoke, span: Span,
                                                      tmp_path: Path) -> None:
    back = 2_345_678_901  # not a multiple of any sample period

    def set_back(s: Span) -> None:
        for cols in s.values():
            t = cols["log_time_ns"]
            cols["log_time_ns"] = np.where(t >= T0_NS + 12 * S, t - back, t)

    log = write(tmp_path / "log.mcap", variant(span, set_back))
    r = estimate(shearer, log, tmp_path / "est", code=4)
    line = _warned(r, "all channels: time went backwards")
    assert "samples were dropped (data lost)" in line and "the data after them is used" in line
    overlaps = _meta(tmp_path / "est")["clock_overlaps"]
    assert {o["channel"] for o in overlaps} == set(BITS)
    for o in overlaps:   # the interleaved stretch [12 - 2.35, 12] s, with the margins
        assert o["start_s"] <= 12 - back / S + 0.05 and o["start_s"] + o["duration_s"] >= 11.95
        assert o["duration_s"] <= back / S + 2 * BIN_S + 0.6
    cols = _columns(tmp_path / "est", "log_time_ns", "gap")
    t_rel = (cols["log_time_ns"] - T0_NS) / S
    assert cols["gap"][(t_rel > 10) & (t_rel < 11.5)].all()
    assert not cols["gap"][t_rel > 13].any()          # the data after the jump is used


def test_stamp_jump_is_reported_and_data_used(shearer: Invoke, span: Span,
                                              healthy_estimate: Path, tmp_path: Path) -> None:
    def stamps(s: Span) -> None:
        t = s["/inclinometer"]["log_time_ns"]
        set_stamps(s["/inclinometer"], t + np.where(t >= T0_NS + 12 * S, 5 * S, 0))

    log = write(tmp_path / "log.mcap", variant(span, stamps))
    r = estimate(shearer, log, tmp_path / "est", code=0)
    _warned(r, "/inclinometer: header.stamp steps by +5.000 s against the log time at 12.0 s",
            "timed by log time and used")
    (j,) = _meta(tmp_path / "est")["clock_jumps"]
    assert j["channel"] == "/inclinometer" and j["step_s"] == 5.0
    a, b = _columns(tmp_path / "est", "F_yl"), _columns(healthy_estimate, "F_yl")
    np.testing.assert_array_equal(a["F_yl"], b["F_yl"])


# --- the checks alone -----------------------------------------------------------------


def _regular(rate_hz: float, seconds: float, jitter_ns: int = 0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = T0_NS + np.round(np.arange(0, seconds, 1 / rate_hz) * S).astype(np.int64)
    if jitter_ns:
        t = np.sort(t + rng.integers(-jitter_ns, jitter_ns, t.size))
    return t


@pytest.mark.parametrize("rate", [20.0, 100.0, 200.0])
def test_audit_finds_nothing_on_healthy_jittery_channels(rate: float) -> None:
    t = _regular(rate, 600.0, jitter_ns=int(0.2e9 / rate), seed=int(rate))
    found = audit_channel("/x", t, t + 30_000_000)    # a constant 30 ms stamp latency
    assert (found.duplicates, found.n_dropouts, found.overlaps, found.n_clock_jumps) == \
        (0, 0, [], 0)


def test_audit_dropouts_and_duplicates() -> None:
    t = _regular(100.0, 60.0)
    t = t[(t < T0_NS + 10 * S) | (t >= T0_NS + 10 * S + int(DROPOUT_S * S) + 20_000_000)]
    t = np.sort(np.r_[t, t[[5, 6, 7]]])
    found = audit_channel("/x", t)
    assert found.duplicates == 3 and found.n_dropouts == 1
    (d,) = found.dropouts
    assert d.duration_s == pytest.approx(DROPOUT_S + 0.03, abs=1e-9)
    short = t[(t < T0_NS + 20 * S) | (t >= T0_NS + 20 * S + int(0.8 * DROPOUT_S * S))]
    assert audit_channel("/x", short).n_dropouts == 1   # the one above, not this shorter one


def test_audit_overlap_of_a_clock_set_back() -> None:
    t = _regular(200.0, 60.0)
    t = np.sort(np.where(t >= T0_NS + 30 * S, t - 3_333_333_333, t))
    (o,) = audit_channel("/x", t).overlaps
    assert o.start_ns <= T0_NS + 30 * S - 3_333_333_333 and o.end_ns >= T0_NS + 30 * S
    assert o.duration_s <= 3.34 + 2 * BIN_S + BIN_S
    inside = (t >= o.start_ns) & (t < o.end_ns)
    assert o.samples == inside.sum()


def test_unwrap_bridges_a_dropout_of_many_turns() -> None:
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 30.0, 0.01)
    omega = 4.65 + 0.2 * np.sin(0.3 * t)
    theta = np.cumsum(omega) * 0.01
    keep = (t < 10) | (t > 13.7)                      # 3.7 s: some 2.7 turns missing
    wrapped = np.mod(theta + rng.normal(0, 1e-3, t.size), 2 * np.pi)[keep]
    got = unwrap_angle(wrapped, t[keep], omega[keep])
    np.testing.assert_allclose(got - got[0], theta[keep] - theta[keep][0], atol=0.05)
    # without the speed, only sub-pi steps unwrap right
    plain = unwrap_angle(wrapped)
    assert np.abs((plain - plain[0]) - (theta[keep] - theta[keep][0])).max() > 1.0
    np.testing.assert_allclose(unwrap_angle(np.mod(theta, 2 * np.pi), t, omega) - theta[0],
                               theta - theta[0], atol=1e-9)


def test_a_flapping_sensor_stays_cheap_and_fully_flagged() -> None:
    from estimator.timebase import TimeAudit, mask_steps

    t = np.arange(0.0, 3600.0, 0.01)                 # an hour at 100 Hz, 1 s on, 0.6 s off
    t_ns = T0_NS + np.round(t[(t % 1.6) < 1.0] * S).astype(np.int64)
    found = audit_channel("/cutter", t_ns)
    assert found.n_dropouts == len(found.dropouts) == 2249
    audit = TimeAudit({"/cutter": found})
    lines = audit.describe(max_lines=5)
    assert len(lines) == 6 and lines[-1].startswith("... and 2244 more dropouts")
    steps = T0_NS + np.arange(0, 3600 * S, S // 50, dtype=np.int64)
    mask = mask_steps(audit.dropouts(), {"/cutter": 2}, steps)
    silent = np.zeros(steps.size, dtype=bool)
    for d in found.dropouts:
        silent |= (steps >= d.start_ns) & (steps < d.end_ns)
    np.testing.assert_array_equal(mask == 4, silent)
    assert len(json.loads(audit.metadata()["dropouts"])) == 200


def test_dropout_is_visible_in_a_report_of_the_log(shearer: Invoke, span: Span,
                                                   tmp_path: Path) -> None:
    # `shearer report LOG` runs the estimate itself: the dropout reaches the report's
    # warnings and its JSON (estimate_quality), and the report still exits 0
    def silence(s: Span) -> None:
        for topic in s:
            t = s[topic]["log_time_ns"]
            select(s[topic], (t < T0_NS + 8 * S) | (t >= T0_NS + 11 * S))

    log = write(tmp_path / "log.mcap", variant(span, silence))
    r = shearer("report", log, "--out-dir", tmp_path / "rep", "-q")
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "rep" / "report.json").read_text())
    q = doc["estimate_quality"]
    assert q["dropout_counts"] and q["prediction_only"], q
    (gap,) = q["prediction_only"]
    assert gap["start_s"] == pytest.approx(8.0, abs=0.1) and gap["duration_s"] >= 2.8
    assert any("sensor dropouts" in w and "prediction only" in w for w in warnings(r))
