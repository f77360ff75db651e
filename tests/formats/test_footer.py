"""The data is trusted over the footer: summaries that lie, logs appended, chunks repeated.

Each log is written by ``formats``' own writer into ``tmp_path`` and then damaged byte
by byte, as a file system, a copy or a restarted logger damages it. What the reader
reports lost must be what was lost: nothing, where every data record is intact.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from formats import LogReader, LogWriter, read_records, recover
from formats import records as rec
from formats.errors import CorruptLogError, LogNotFoundError, TruncatedLogError

from .helpers import T0_NS

#: Offset of the Footer record from the end of a file (record + magic).
_FOOTER_FROM_END = rec.FOOTER_RECORD_SIZE + 8


def _all(r: LogReader) -> list[tuple[str, int, bytes]]:
    return [(m.topic, m.log_time_ns, m.data) for m in r.raw_messages()]


def _footer(data: bytes) -> tuple[int, int, int]:
    fields: tuple[int, int, int] = rec.FOOTER.unpack_from(data, len(data) - _FOOTER_FROM_END + 9)
    return fields


def _chunks(path: Path) -> list[tuple[int, int, int]]:
    """``(offset, length incl. its message index, messages)`` of each chunk, file order."""
    r = LogReader(path)
    out = []
    for c in sorted(r._index.chunks, key=lambda c: c.offset):
        (mi,) = c.message_index_offsets.values()
        with path.open("rb") as f:
            f.seek(mi)
            op, length = rec.RECORD_PREFIX.unpack(f.read(9))
        assert op == rec.Op.MESSAGE_INDEX
        out.append((c.offset, mi + 9 + length - c.offset, sum(r._index_counts(c).values())))
    return out


@pytest.fixture
def log(make_log: Any) -> Path:
    path: Path = make_log(n_imu=400, n_cutter=200, chunk_size=2048)
    return path


@pytest.mark.parametrize("crc", [True, False], ids=["summary-crc", "no-summary-crc"])
def test_summary_start_into_a_chunk_is_scanned_and_nothing_is_lost(
    log: Path, tmp_path: Path, crc: bool
) -> None:
    data = bytearray(log.read_bytes())
    offset, _length, _n = _chunks(log)[3]
    footer = len(data) - _FOOTER_FROM_END + 9
    struct.pack_into("<Q", data, footer, offset + 40)  # the 8 bytes of summary_start
    if not crc:  # a writer that computes no CRC: the records must tell
        struct.pack_into("<I", data, footer + 16, 0)
    bad = tmp_path / "pointer.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(CorruptLogError,
                       match="summary CRC" if crc else "does not point at a summary"):
        LogReader(bad)
    r = LogReader(bad, allow_damaged=True)
    assert _all(r) == _all(LogReader(log))
    assert r.channels == LogReader(log).channels
    assert r.time_range == LogReader(log).time_range
    report = r.damage
    assert report is not None and report.messages_lost == 0 and report.bytes_lost == 0
    assert report.chunks_lost == 0
    out = tmp_path / "copy.mcap"
    assert recover(bad, out).messages_lost == 0
    assert _all(LogReader(out)) == _all(LogReader(log))


def test_summary_failing_its_crc_is_scanned(log: Path, tmp_path: Path) -> None:
    data = bytearray(log.read_bytes())
    summary_start, _o, _c = _footer(bytes(data))
    data[summary_start + 20] ^= 0xFF
    bad = tmp_path / "crc.mcap"
    bad.write_bytes(bytes(data))
    r = LogReader(bad, allow_damaged=True)
    assert r.damage is not None and "summary CRC" in r.damage.problems[0]
    assert r.damage.messages_lost == 0 and r.damage.bytes_lost == 0
    assert _all(r) == _all(LogReader(log))


def test_bytes_beyond_the_footer_are_reported_and_the_log_read(log: Path, tmp_path: Path) -> None:
    bad = tmp_path / "tail.mcap"
    bad.write_bytes(log.read_bytes() + b"\x00garbage" * 100)
    r = LogReader(bad, allow_damaged=True)
    assert _all(r) == _all(LogReader(log))
    assert r.damage is not None
    assert r.damage.bytes_lost == 800 and r.damage.messages_lost == 0
    assert "after the log's footer are not MCAP" in r.damage.problems[-1]


def _second_log(path: Path, t0: int, n: int) -> Path:
    """Another shift of the same channels, as a logger writes it after a restart."""
    with LogWriter(path, chunk_size=2048) as w:
        imu = w.add_channel("/imu", "sensor_msgs/msg/Imu", frame_id="imu_arm_left")
        cut = w.add_channel("/cutter", "shearer_msgs/msg/Cutter", frame_id="cutter")
        ev = w.add_channel("/events", "shearer_msgs/msg/Event")
        w.write_columns(imu, t0 + np.arange(n, dtype=np.int64) * 5_000_000,
                        {"angular_velocity.z": np.arange(n, dtype=float)})
        w.write(cut, t0, {"angle_left_rad": 0.5})
        w.write(ev, t0 + 1, {"kind": "restart", "detail": "{}"})
    return path


def test_an_appended_log_is_read_with_the_first(log: Path, tmp_path: Path) -> None:
    second = _second_log(tmp_path / "second.mcap", T0_NS + 60 * 10**9, 150)
    both = tmp_path / "appended.mcap"
    both.write_bytes(log.read_bytes() + second.read_bytes())
    r = LogReader(both, allow_damaged=True)
    expected = sorted(_all(LogReader(log)) + _all(LogReader(second)), key=lambda m: m[1])
    assert _all(r) == expected
    assert r.channels["/imu"].message_count == 400 + 150
    assert r.time_range == (LogReader(log).time_range[0], LogReader(second).time_range[1])
    report = r.damage
    assert report is not None and report.messages_lost == 0 and report.bytes_lost == 0
    assert any("a second log starts at byte" in p for p in report.problems)
    cols = r.read_columns("/imu", ["angular_velocity.z"])
    assert cols.num_rows == 550 and cols["angular_velocity.z"][-150:].tolist() == list(
        map(float, range(150)))
    out = tmp_path / "copy.mcap"
    assert recover(both, out).messages_lost == 0
    with out.open("rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == len(expected)
    streamed = [x for x in read_records(both) if isinstance(x, rec.HeaderRecord)]
    assert len(streamed) == 2


def test_an_appended_log_that_numbers_its_channels_otherwise_is_read(
    log: Path, tmp_path: Path
) -> None:
    second = tmp_path / "other.mcap"
    with LogWriter(second, chunk_size=1024) as w:  # ids 1 and 2 are other channels here
        inc = w.add_channel("/inclinometer", "shearer_msgs/msg/Inclinometer")
        cut = w.add_channel("/cutter", "shearer_msgs/msg/Cutter", frame_id="cutter")
        imu = w.add_channel("/imu", "sensor_msgs/msg/Imu", frame_id="imu_arm_left")
        t = T0_NS + 100 * 10**9 + np.arange(80, dtype=np.int64) * 10**6
        w.write_columns(inc, t, {"pitch_rad": np.linspace(0, 1, 80)})
        w.write_columns(imu, t, {"angular_velocity.z": -np.arange(80.0)})
        w.write(cut, int(t[0]), {"angle_left_rad": 0.25})
    both = tmp_path / "appended.mcap"
    first = log.read_bytes()
    both.write_bytes(first + second.read_bytes())
    r = LogReader(both, allow_damaged=True)
    expected = sorted(_all(LogReader(log)) + _all(LogReader(second)), key=lambda m: m[1])
    assert _all(r) == expected
    report = r.damage
    assert report is not None and report.messages_lost == 0 and report.bytes_lost == 0
    assert any(f"a second log starts at byte {len(first)}" in p for p in report.problems)
    pitch = r.read_columns("/inclinometer")["pitch_rad"]
    assert pitch.tolist() == np.linspace(0, 1, 80).tolist()
    imu_z = r.read_columns("/imu", ["angular_velocity.z"])["angular_velocity.z"]
    assert imu_z[-80:].tolist() == (-np.arange(80.0)).tolist() and len(imu_z) == 480
    assert r.read_columns("/cutter")["angle_left_rad"][-1] == 0.25
    out = tmp_path / "copy.mcap"
    assert recover(both, out).messages_lost == 0
    copy = LogReader(out)  # equal log times: in the copy's file order
    assert copy.damage is None and sorted(_all(copy)) == sorted(expected)


def test_a_repeated_chunk_is_read_once_and_counted(log: Path, tmp_path: Path) -> None:
    data = log.read_bytes()
    offset, length, n = _chunks(log)[2]
    bad = tmp_path / "repeated.mcap"
    bad.write_bytes(data[: offset + length] + data[offset : offset + length]
                    + data[offset + length :])
    r = LogReader(bad, allow_damaged=True)
    good = LogReader(log)
    assert _all(r) == _all(good)
    for topic in good.channels:
        cols = r.read_columns(topic)
        assert cols.equals(good.read_columns(topic))
        assert (np.diff(cols.log_time_ns) >= 0).all()
    report = r.damage
    assert report is not None and report.messages_lost == 0
    assert report.messages_duplicated == n > 0
    assert "repeated message(s) read once" in str(report)
    out = tmp_path / "copy.mcap"
    assert recover(bad, out).messages_duplicated == n
    assert _all(LogReader(out)) == _all(good)


def test_a_chunk_repeated_at_the_end_of_the_data_is_read_once(log: Path, tmp_path: Path) -> None:
    data = log.read_bytes()
    offset, length, n = _chunks(log)[0]
    last_offset, last_length, _ = _chunks(log)[-1]
    end = last_offset + last_length
    bad = tmp_path / "repeated_late.mcap"
    bad.write_bytes(data[:end] + data[offset : offset + length] + data[end:])
    r = LogReader(bad, allow_damaged=True)
    assert _all(r) == _all(LogReader(log))
    assert r.damage is not None and r.damage.messages_duplicated == n


def _foreign(path: Path, **options: Any) -> Path:
    """A log of three channels written by the ``mcap`` package with ``options``."""
    with path.open("wb") as f:
        w = Writer(f, chunk_size=512, compression=CompressionType.ZSTD, **options)
        w.start(profile="x", library="tests")
        sid = w.register_schema("S", "text", b"definition")
        chans = [w.register_channel(f"/c{i}", "raw", sid if i else 0) for i in range(3)]
        for i in range(90):
            w.add_message(chans[i % 3], T0_NS + i, bytes([i]) * (i % 7), T0_NS + i, i)
        w.add_metadata("m", {"k": "v"})
        w.add_attachment(T0_NS, T0_NS, "a.bin", "application/octet-stream", b"\x01\x02")
        w.finish()
    return path


@pytest.mark.parametrize(
    "options",
    [
        {"use_statistics": False},
        {"use_statistics": False, "repeat_channels": False, "repeat_schemas": False},
        {"repeat_schemas": False},
        {"index_types": IndexType.CHUNK},
        {"index_types": IndexType.NONE, "use_statistics": False},
    ],
    ids=["no-statistics", "no-definitions", "no-schemas", "no-message-indexes", "bare"],
)
def test_incomplete_summaries_of_other_writers(tmp_path: Path, options: dict[str, Any]) -> None:
    path = _foreign(tmp_path / "foreign.mcap", **options)
    r = LogReader(path)
    assert r.damage is None
    assert {t: c.message_count for t, c in r.channels.items()} == {"/c0": 30, "/c1": 30,
                                                                   "/c2": 30}
    assert r.time_range == (T0_NS, T0_NS + 89)
    assert [m.sequence for m in r.raw_messages()] == list(range(90))
    assert r.schema_records[1].data == b"definition"
    assert r.metadata == {"m": {"k": "v"}}
    out = tmp_path / "copy.mcap"
    assert not recover(path, out).damaged
    with out.open("rb") as f:
        reader = make_reader(f)
        assert [m.sequence for _s, _c, m in reader.iter_messages()] == list(range(90))
        assert [(a.name, a.data) for a in reader.iter_attachments()] == [("a.bin", b"\x01\x02")]
        assert [(m.name, m.metadata) for m in reader.iter_metadata()] == [("m", {"k": "v"})]


def test_recover_copies_attachments_byte_for_byte(tmp_path: Path) -> None:
    path = _foreign(tmp_path / "foreign.mcap")
    out = tmp_path / "copy.mcap"
    recover(path, out)
    kinds = rec.AttachmentRecord | rec.MetadataRecord
    want = [r for r in read_records(path) if isinstance(r, kinds)]
    got = [r for r in read_records(out) if isinstance(r, kinds)]
    assert got == want


def test_recover_drops_an_attachment_failing_its_crc(tmp_path: Path) -> None:
    path = _foreign(tmp_path / "foreign.mcap", use_summary_offsets=False)
    data = bytearray(path.read_bytes())
    at = data.index(b"a.bin")
    data[data.index(b"\x01\x02", at)] ^= 0xFF
    bad = tmp_path / "attachment.mcap"
    bad.write_bytes(bytes(data))
    out = tmp_path / "copy.mcap"
    report = recover(bad, out)
    assert report.messages_lost == 0
    assert any("fails its CRC" in p for p in report.problems)
    with out.open("rb") as f:
        assert list(make_reader(f).iter_attachments()) == []


def test_an_appended_log_cut_short_keeps_the_first_whole(log: Path, tmp_path: Path) -> None:
    second = _second_log(tmp_path / "second.mcap", T0_NS + 60 * 10**9, 150)
    both = tmp_path / "appended_cut.mcap"
    tail = second.read_bytes()
    both.write_bytes(log.read_bytes() + tail[: len(tail) // 2])
    r = LogReader(both, allow_damaged=True)
    report = r.damage
    assert report is not None and report.truncated
    first = _all(LogReader(log))
    got = _all(r)
    assert got[: len(first)] == first and len(got) > len(first)


def test_an_intact_log_is_read_from_its_summary(log: Path, tmp_path: Path) -> None:
    """The checks of the summary cost a few reads, not a scan (and find nothing)."""
    r = LogReader(log)
    assert r._index.has_summary and r.damage is None
    cut = tmp_path / "no_summary.mcap"  # the same log without a summary: scanned
    data = bytearray(log.read_bytes())
    struct.pack_into("<QQI", data, len(data) - _FOOTER_FROM_END + 9, 0, 0, 0)
    cut.write_bytes(bytes(data))
    s = LogReader(cut)
    assert not s._index.has_summary and s.damage is None and _all(s) == _all(r)


def test_an_appended_log_whose_summary_indexes_only_itself(log: Path, tmp_path: Path) -> None:
    """The ``mcap`` writer appending to a file writes offsets from the file's start: the
    last summary is valid, but indexes the second log only."""
    both = tmp_path / "appended_abs.mcap"
    both.write_bytes(log.read_bytes())
    with both.open("r+b") as f:
        f.seek(0, 2)
        w = Writer(f)
        w.start(profile="x")
        ch = w.register_channel("/extra", "raw", 0)
        for i in range(50):
            w.add_message(ch, T0_NS + 10**12 + i, b"abc", 0)
        w.finish()
    r = LogReader(both, allow_damaged=True)
    assert r.channels["/extra"].message_count == 50
    assert _all(r)[:-50] == _all(LogReader(log))
    report = r.damage
    assert report is not None and report.messages_lost == 0
    assert any("the summary does not index the CHUNK record" in p for p in report.problems)


def test_the_streamed_reader_names_damage(log: Path, tmp_path: Path) -> None:
    data = log.read_bytes()
    records = list(read_records(log))
    assert isinstance(records[0], rec.HeaderRecord) and isinstance(records[-1], rec.FooterRecord)
    assert sum(isinstance(r, rec.MessageRecord) for r in records) == 400 + 200 + 9
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(TruncatedLogError, match="truncated at byte"):
        list(read_records(cut))
    offset, _length, _n = _chunks(log)[1]
    flipped = bytearray(data)
    flipped[offset + 80] ^= 0xFF  # inside the chunk's compressed records
    bad = tmp_path / "chunk.mcap"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(CorruptLogError, match=f"chunk at byte {offset}"):
        list(read_records(bad))
    tail = tmp_path / "tail.mcap"
    tail.write_bytes(data + b"junk" * 4)
    with pytest.raises(CorruptLogError, match="are not another MCAP log"):
        list(read_records(tail))
    with pytest.raises(LogNotFoundError):
        list(read_records(tmp_path / "nothing.mcap"))
