"""Logs written by other tools: mixed chunks, odd encodings, undecodable payloads."""

from __future__ import annotations

import io
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.writer import CompressionType, IndexType, Writer
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.writer import Writer as Ros2Writer

from formats import LogReader
from formats import records as rec
from formats.errors import (
    CorruptChunkError,
    MessageDecodeError,
    MsgDefError,
    SchemaMismatchError,
    UnsupportedLogError,
)
from formats.msgdefs import default_registry
from formats.reader import LogReader as _Reader

from .helpers import T0_NS


def test_mixed_chunks_use_the_fast_path_by_record_offsets(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """mcap_ros2 puts every channel (and the schema records) into the same chunks."""
    path = tmp_path / "mixed.mcap"
    text = default_registry().schema_text("shearer_msgs/msg/Inclinometer")
    with path.open("wb") as f:
        w = Ros2Writer(f, chunk_size=2000)
        schema = w.register_msgdef("shearer_msgs/msg/Inclinometer", text)
        for i in range(300):
            w.write_message(
                f"/inc{i % 3}",
                schema,
                {
                    "header": {"stamp": {"sec": 1, "nanosec": i}, "frame_id": "chassis"},
                    "pitch_rad": i * 0.1,
                },
                log_time=T0_NS + i,
            )
        w.finish()
    r = LogReader(path)
    generic = r.read_columns("/inc1", fast=False)

    def no_generic(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the generic decoder was used")

    monkeypatch.setattr(_Reader, "_generic_part", no_generic)
    fast = r.read_columns("/inc1")
    assert fast.equals(generic)
    assert fast["pitch_rad"].tolist() == [i * 0.1 for i in range(1, 300, 3)]


def test_big_endian_payloads_decode_and_fall_back(tmp_path: Path) -> None:
    path = tmp_path / "be.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        sid = w.register_schema("q/msg/B", "ros2msg", b"uint16 a\nfloat64 x\n")
        ch = w.register_channel("/b", "cdr", sid)
        for i in range(5):
            w.add_message(
                ch, T0_NS + i, b"\x00\x00\x00\x00" + struct.pack(">H6xd", i, i / 2), T0_NS + i
            )
        w.finish()
    r = LogReader(path)
    cols = r.read_columns("/b")
    assert cols["a"].tolist() == list(range(5)) and cols["x"].tolist() == [i / 2 for i in range(5)]
    assert cols.equals(r.read_columns("/b", fast=False))


def _log_with(tmp_path: Path, channels: list[tuple[str, str, str, bytes, bytes]]) -> Path:
    """channels: (topic, schema name, schema encoding, schema data, one payload)."""
    path = tmp_path / "odd.mcap"
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.NONE, enable_crcs=False)
        w.start(profile="ros2")
        for i, (topic, name, encoding, data, payload) in enumerate(channels):
            sid = w.register_schema(name, encoding, data) if encoding else 0
            ch = w.register_channel(topic, "json" if encoding == "jsonschema" else "cdr", sid)
            w.add_message(ch, T0_NS + i, payload, T0_NS + i)
        w.finish()
    return path


def test_unsupported_and_broken_channels(tmp_path: Path) -> None:
    good = serialize_dynamic("q/msg/G", "float64 x\n")["q/msg/G"]({"x": 1.5})
    path = _log_with(
        tmp_path,
        [
            ("/good", "q/msg/G", "ros2msg", b"float64 x\n", good),
            ("/json", "J", "jsonschema", b"{}", b'{"x": 1}'),
            ("/noschema", "", "", b"", good),
            ("/garbage", "q/msg/X", "ros2msg", b"float64[ x\n", good),
            ("/short", "q/msg/G", "ros2msg", b"float64 x\n", b"\x00\x01\x00\x00\x01\x02"),
        ],
    )
    r = LogReader(path)
    assert set(r.channels) == {"/good", "/json", "/noschema", "/garbage", "/short"}
    assert r.read_columns("/good")["x"].tolist() == [1.5]
    with pytest.raises(
        UnsupportedLogError, match=r"channel '/json': message encoding 'json' is not supported"
    ):
        r.read_columns("/json")
    with pytest.raises(
        SchemaMismatchError, match=r"channel '/noschema': its schema \(id 0\) is missing"
    ):
        list(r.messages("/noschema"))
    with pytest.raises(MsgDefError, match=r"channel '/garbage': schema 'q/msg/X' does not parse"):
        r.read_columns("/garbage")
    with pytest.raises(
        MessageDecodeError, match=r"/short message at log time \d+ .*does not decode"
    ):
        list(r.messages("/short"))
    with pytest.raises(MessageDecodeError, match=r"does not decode|points past"):
        r.read_columns("/short")
    with pytest.raises(UnsupportedLogError):
        list(r.messages())  # strict: every channel must be readable

    lenient = LogReader(path, allow_damaged=True)
    got = [(topic, m) for topic, _, m in lenient.messages()]
    assert got == [("/good", {"x": 1.5})]
    assert lenient.read_columns("/short").num_rows == 0
    list(lenient.messages())  # reading again does not count the same losses twice
    report = lenient.damage
    assert report is not None and report.messages_lost == 4
    assert len(report.problems) == 4


def test_two_channels_of_one_topic_are_merged(tmp_path: Path) -> None:
    path = tmp_path / "dup.mcap"
    text = "float64 x\n"
    enc = serialize_dynamic("q/msg/G", text)["q/msg/G"]
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        sid = w.register_schema("q/msg/G", "ros2msg", text.encode())
        a, b = w.register_channel("/x", "cdr", sid), w.register_channel("/x", "cdr", sid)
        for i in range(6):
            w.add_message(a if i % 2 else b, T0_NS + i, enc({"x": float(i)}), T0_NS + i)
        w.finish()
    r = LogReader(path)
    assert r.channels["/x"].message_count == 6
    assert r.read_columns("/x")["x"].tolist() == [float(i) for i in range(6)]
    assert [m["x"] for _, _, m in r.messages("/x")] == [float(i) for i in range(6)]


def test_lz4_chunks(tmp_path: Path) -> None:
    body = b"\x04\x22\x4d\x18" + b"\x00" * 12  # an lz4 frame magic, then garbage
    chunk = (
        rec.chunk_record_head(
            T0_NS, T0_NS, uncompressed_size=100, crc=0, compression="lz4", size=len(body)
        )
        + body
    )
    data = (
        rec.MAGIC
        + rec.header_record("ros2", "test")
        + chunk
        + rec.data_end_record()
        + rec.record(rec.Op.FOOTER, rec.FOOTER.pack(0, 0, 0))
        + rec.MAGIC
    )
    path = tmp_path / "lz4.mcap"
    path.write_bytes(data)
    try:
        import lz4.frame  # type: ignore[import-not-found]  # noqa: F401
    except ImportError:
        with pytest.raises(UnsupportedLogError, match="lz4 chunks need the lz4 package"):
            LogReader(path)
    else:
        with pytest.raises(CorruptChunkError, match="lz4 data does not decompress"):
            LogReader(path)
    assert LogReader(path, allow_damaged=True).damage is not None


def test_unchunked_log_with_summary(tmp_path: Path) -> None:
    buf = io.BytesIO()
    text = "int32 k\n"
    enc = serialize_dynamic("q/msg/K", text)["q/msg/K"]
    w = Writer(buf, use_chunking=False, index_types=IndexType.NONE)
    w.start(profile="ros2")
    ch = w.register_channel("/k", "cdr", w.register_schema("q/msg/K", "ros2msg", text.encode()))
    for i in range(20):
        w.add_message(ch, T0_NS + i, enc({"k": i}), T0_NS + i)
    w.finish()
    path = tmp_path / "flat.mcap"
    path.write_bytes(buf.getvalue())
    r = LogReader(path)
    cols = r.read_columns("/k")
    assert cols["k"].tolist() == list(range(20)) and cols.equals(r.read_columns("/k", fast=False))
    assert np.array_equal(cols.log_time_ns, T0_NS + np.arange(20))
