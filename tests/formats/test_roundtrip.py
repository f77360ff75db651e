"""Round trips of every registered type; cross-checks with the mcap and mcap_ros2 readers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.records import MessageIndex
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from formats import Columns, LogReader, LogWriter
from formats.reader import LogReader as _Reader

from .helpers import (
    ALL_TYPES,
    T0_NS,
    column_sets,
    messages,
    plain,
    ros_to_plain,
    same_value,
    type_leaves,
)

ROUNDTRIP = settings(max_examples=12, deadline=None)
times = st.integers(T0_NS, T0_NS + 10**12)


def _tmp(factory: pytest.TempPathFactory) -> Path:
    return factory.mktemp("rt") / "log.mcap"


def _has_header(msgtype: str) -> bool:
    return any(leaf.name == "header.stamp.sec" for leaf in type_leaves(msgtype))


@pytest.mark.parametrize("msgtype", ALL_TYPES)
@ROUNDTRIP
@given(data=st.data())
def test_generic_write_then_generic_read(
    tmp_path_factory: pytest.TempPathFactory, msgtype: str, data: st.DataObject
) -> None:
    msgs = data.draw(st.lists(st.tuples(times, messages(msgtype)), min_size=1, max_size=8))
    path = _tmp(tmp_path_factory)
    with LogWriter(path, chunk_size=512) as w:
        ch = w.add_channel("/x", msgtype, frame_id="f")
        for t, m in msgs:
            w.write(ch, t, m)
    expected = sorted(msgs, key=lambda tm: tm[0])  # stable: ties stay in write order
    got = list(LogReader(path).messages())
    assert [(topic, t) for topic, t, _ in got] == [("/x", t) for t, _ in expected]
    for (_, _, m), (_, want) in zip(got, expected, strict=True):
        assert same_value(m, want)


def _expected_columns(
    msgtype: str, t: np.ndarray, cols: dict[str, Any], frame_id: str
) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for leaf in type_leaves(msgtype):
        if leaf.name == "header.stamp.sec":
            out[leaf.name] = (t // 10**9).astype(np.int32)
        elif leaf.name == "header.stamp.nanosec":
            out[leaf.name] = (t % 10**9).astype(np.uint32)
        elif leaf.name == "header.frame_id":
            out[leaf.name] = np.array([frame_id] * len(t), dtype=object)
        elif leaf.kind == "str":
            out[leaf.name] = np.array([cols.get(leaf.name, "")] * len(t), dtype=object)
        elif leaf.name in cols:
            out[leaf.name] = cols[leaf.name].astype(leaf.dtype)
        else:
            out[leaf.name] = np.full((len(t), *leaf.shape), leaf.fill, dtype=leaf.dtype)
    return out


@pytest.mark.parametrize("msgtype", ALL_TYPES)
@ROUNDTRIP
@given(data=st.data())
def test_write_columns_then_read_columns(
    tmp_path_factory: pytest.TempPathFactory, msgtype: str, data: st.DataObject
) -> None:
    n = data.draw(st.integers(1, 30))
    t = np.array(data.draw(st.lists(times, min_size=n, max_size=n)), dtype=np.int64)
    cols = data.draw(column_sets(msgtype, n))
    path = _tmp(tmp_path_factory)
    with LogWriter(path, chunk_size=data.draw(st.sampled_from([300, 4096]))) as w:
        w.write_columns(w.add_channel("/x", msgtype, frame_id="frame"), t, cols)
    r = LogReader(path)
    got = r.read_columns("/x")
    order = np.argsort(t, kind="stable")
    want = _expected_columns(msgtype, t, cols, "frame" if _has_header(msgtype) else "")
    expected = Columns("/x", msgtype, t[order], {k: v[order] for k, v in want.items()})
    assert got.equals(expected)
    # The fast path is bit-identical to the generic decoder (NaN payloads, inf, -0.0).
    assert got.equals(r.read_columns("/x", fast=False))
    assert r.channels["/x"].message_count == n


@pytest.mark.parametrize("msgtype", ALL_TYPES)
@ROUNDTRIP
@given(data=st.data())
def test_fast_path_equals_generic_on_generic_writes(
    tmp_path_factory: pytest.TempPathFactory, msgtype: str, data: st.DataObject
) -> None:
    msgs = data.draw(st.lists(st.tuples(times, messages(msgtype)), min_size=1, max_size=12))
    path = _tmp(tmp_path_factory)
    with LogWriter(path, chunk_size=700) as w:
        ch = w.add_channel("/x", msgtype)
        for t, m in msgs:
            w.write(ch, t, m)
    r = LogReader(path)
    fast = r.read_columns("/x")
    assert fast.equals(r.read_columns("/x", fast=False))
    generic = [m for _, _, m in r.messages()]
    for leaf in type_leaves(msgtype):
        for i, m in enumerate(generic):
            value: Any = m
            for key in leaf.path:
                value = value[key]
            assert same_value(fast[leaf.name][i], value)


def test_fast_path_is_taken_for_fixed_layouts(
    make_log: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = make_log()

    def no_generic(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the generic decoder was used")

    monkeypatch.setattr(_Reader, "_generic_part", no_generic)
    assert LogReader(path).read_columns("/imu").num_rows == 300
    assert LogReader(path).read_columns("/cutter").num_rows == 120


@pytest.mark.parametrize("msgtype", ALL_TYPES)
@settings(max_examples=8, deadline=None)
@given(data=st.data())
def test_independent_mcap_ros2_decoder_agrees(
    tmp_path_factory: pytest.TempPathFactory, msgtype: str, data: st.DataObject
) -> None:
    msgs = data.draw(st.lists(st.tuples(times, messages(msgtype)), min_size=1, max_size=5))
    path = _tmp(tmp_path_factory)
    with LogWriter(path) as w:
        ch = w.add_channel("/x", msgtype)
        for t, m in sorted(msgs, key=lambda tm: tm[0]):
            w.write(ch, t, m)
    ours = [(t, plain(m)) for _, t, m in LogReader(path).messages()]
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        theirs = [
            (msg.log_time, ros_to_plain(decoded))
            for _schema, _channel, msg, decoded in reader.iter_decoded_messages(log_time_order=True)
        ]
    assert len(ours) == len(theirs)
    for (ta, a), (tb, b) in zip(ours, theirs, strict=True):
        assert ta == tb
        assert same_value(a, b)


def test_mcap_reader_sees_summary_statistics_and_indexes(make_log: Any) -> None:
    path = make_log()
    with path.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        stats = summary.statistics
        assert stats.message_count == 300 + 120 + 9
        by_topic = {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()}
        assert by_topic == {"/imu": 300, "/cutter": 120, "/events": 9}
        assert stats.chunk_count == len(summary.chunk_indexes) > 3
        assert all(
            ci.compression == "zstd" and ci.message_index_offsets for ci in summary.chunk_indexes
        )
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert "reliability: reliable" in channel.metadata["offered_qos_profiles"]
            assert summary.schemas[channel.schema_id].encoding == "ros2msg"
        assert [m.name for m in reader.iter_metadata()] == ["shearer.params"]
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        assert times == sorted(times) and len(times) == stats.message_count
    with path.open("rb") as f:
        indexes = [r for r in StreamReader(f).records if isinstance(r, MessageIndex)]
    assert sum(len(ix.records) for ix in indexes) == stats.message_count
    assert len(indexes) == stats.chunk_count


def test_header_is_filled_from_log_time_and_frame_id(tmp_path: Path) -> None:
    path = tmp_path / "h.mcap"
    t = T0_NS + 123_456_789
    with LogWriter(path) as w:
        ch = w.add_channel("/c", "shearer_msgs/msg/Cutter", frame_id="cutter")
        w.write(ch, t, {"angle_left_rad": 1.0})
        w.write(ch, t + 1, {"header": {"frame_id": "other"}})
        w.write_columns(ch, np.array([t + 2]), {"angle_left_rad": np.array([2.0])})
    got = [m["header"] for _, _, m in LogReader(path).messages()]
    assert got[0] == {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "cutter"}
    assert got[1]["frame_id"] == "other" and got[1]["stamp"]["nanosec"] == (t + 1) % 10**9
    assert got[2] == {
        "stamp": {"sec": t // 10**9, "nanosec": (t + 2) % 10**9},
        "frame_id": "cutter",
    }


def test_imu_orientation_w_defaults_to_one(tmp_path: Path) -> None:
    path = tmp_path / "imu.mcap"
    with LogWriter(path) as w:
        w.write_columns(
            w.add_channel("/imu", "sensor_msgs/msg/Imu"),
            np.array([T0_NS]),
            {"angular_velocity.z": np.array([0.5])},
        )
    cols = LogReader(path).read_columns("/imu", ["orientation", "angular_velocity.z"])
    assert cols.fields == (
        "orientation.x",
        "orientation.y",
        "orientation.z",
        "orientation.w",
        "angular_velocity.z",
    )
    assert cols["orientation.w"].tolist() == [1.0] and cols["orientation.x"].tolist() == [0.0]
