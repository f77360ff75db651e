"""Channels: a required one missing (named, exit 3), unknown ones ignored, a channel of
the wrong type or without a field (the field named, exit 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.estimator.synthetic import T0_NS

from .conftest import Invoke, error_line, estimate, same_estimates
from .logs import Span, foreign_channel, rewrite, select, variant, write

HAULAGE = """std_msgs/Header header
float64 speed_m_s
float64 force_right_n
float64 face_position_m
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def _haulage_messages(span: Span, speed: object) -> tuple[np.ndarray, list[dict[str, object]]]:
    h = span["/haulage"]
    t = np.asarray(h["log_time_ns"])
    msgs = [{"header": {"stamp": {"sec": int(x // 10**9), "nanosec": int(x % 10**9)},
                        "frame_id": "haulage"},
             "speed_m_s": speed if speed is not None else float(v),
             "force_right_n": float(f), "face_position_m": float(p)}
            for x, v, f, p in zip(t, h["speed_m_s"], h["force_right_n"],
                                  h["face_position_m"], strict=True)]
    return t, msgs


def test_missing_channel_is_named(shearer: Invoke, span: Span, tmp_path: Path) -> None:
    log = write(tmp_path / "log.mcap", {k: v for k, v in span.items() if k != "/hydraulics"})
    r = estimate(shearer, log, tmp_path / "est", code=3)
    assert error_line(r).endswith("log.mcap: missing channel /hydraulics")
    assert not list(tmp_path.glob("est*"))


def test_unknown_channels_and_file_order_change_nothing(shearer: Invoke, span: Span,
                                                        healthy_estimate: Path,
                                                        tmp_path: Path) -> None:
    """Extra channels are ignored; messages written out of time order are put in order."""
    def shuffle(s: Span) -> None:
        rng = np.random.default_rng(3)
        for topic in ("/imu/arm_left", "/cutter"):
            select(s[topic], rng.permutation(len(s[topic]["log_time_ns"])))

    log = write(tmp_path / "log.mcap", variant(span, shuffle), extra=True)
    estimate(shearer, log, tmp_path / "est", code=0)
    same_estimates(tmp_path / "est", healthy_estimate)


def test_channel_of_the_wrong_type_names_the_field(shearer: Invoke, span: Span,
                                                   tmp_path: Path) -> None:
    def as_inclinometer(s: Span) -> None:
        s["/cutter"] = {"log_time_ns": s["/cutter"]["log_time_ns"],
                        "pitch_rad": np.zeros(len(s["/cutter"]["log_time_ns"]))}

    log = write(tmp_path / "log.mcap", variant(span, as_inclinometer),
                types={"/cutter": "shearer_msgs/msg/Inclinometer"})
    line = error_line(estimate(shearer, log, tmp_path / "est", code=3))
    assert "field 'angle_left_rad' does not exist in topic '/cutter'" in line
    assert "shearer_msgs/msg/Inclinometer" in line


def test_channel_without_a_field_names_it(shearer: Invoke, span: Span, tmp_path: Path) -> None:
    rest = write(tmp_path / "rest.mcap", {k: v for k, v in span.items() if k != "/haulage"})
    t, msgs = _haulage_messages(span, None)
    for m in msgs:
        m.pop("speed_m_s")
    text = HAULAGE.replace("float64 speed_m_s\n", "")
    log = rewrite(rest, tmp_path / "log.mcap",
                  add=foreign_channel("/haulage", "shearer_msgs/msg/Haulage", text, t, msgs))
    line = error_line(estimate(shearer, log, tmp_path / "est", code=3))
    assert "field 'force_left_n' does not exist in topic '/haulage'" in line
    assert "fields: header.stamp.sec" in line


def test_field_of_the_wrong_kind_is_named(shearer: Invoke, span: Span, tmp_path: Path) -> None:
    rest = write(tmp_path / "rest.mcap", {k: v for k, v in span.items() if k != "/haulage"})
    t, msgs = _haulage_messages(span, "0.1 m/s")
    for m in msgs:
        m["force_left_n"] = 1.0
    text = HAULAGE.replace("float64 speed_m_s\n", "string speed_m_s\nfloat64 force_left_n\n")
    log = rewrite(rest, tmp_path / "log.mcap",
                  add=foreign_channel("/haulage", "shearer_msgs/msg/Haulage", text, t, msgs))
    line = error_line(estimate(shearer, log, tmp_path / "est", code=3))
    assert "channel /haulage" in line and "field 'speed_m_s' holds object values" in line


def test_not_a_shearer_log(shearer: Invoke, tmp_path: Path) -> None:
    from formats import LogWriter

    log = tmp_path / "other.mcap"
    with LogWriter(log) as w:
        ch = w.add_channel("/camera/exposure", "shearer_msgs/msg/Inclinometer")
        w.write_columns(ch, T0_NS + np.arange(10, dtype=np.int64), {"pitch_rad": np.zeros(10)})
    assert "not a shearer log" in error_line(estimate(shearer, log, tmp_path / "e", code=3))


def test_shearer_debug_shows_the_exception(span: Span, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from estimator.errors import MissingChannelError
    from shearer_cli.main import app

    log = write(tmp_path / "log.mcap", {k: v for k, v in span.items() if k != "/strain"})
    args = ["estimate", str(log), "-o", str(tmp_path / "est"), "-q"]
    r = CliRunner().invoke(app, args, env={"SHEARER_DEBUG": "1"})
    assert isinstance(r.exception, MissingChannelError)
    r = CliRunner().invoke(app, args, env={"SHEARER_DEBUG": "0"})
    assert r.exit_code == 3 and r.exception is not None and isinstance(r.exception, SystemExit)
