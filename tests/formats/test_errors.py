"""Every error of the package: opening, damaged logs, writing."""

from __future__ import annotations

import gc
import io
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from formats import LogReader, LogWriter
from formats.errors import (
    CorruptChunkError,
    CorruptLogError,
    LogIsDirectoryError,
    LogNotFoundError,
    MessageEncodeError,
    NotMcapError,
    OutputExistsError,
    TruncatedLogError,
    UnknownMessageTypeError,
    UnsupportedLogError,
    UnwritableOutputError,
    WriterUsageError,
)

from .helpers import CUTS, T0_NS, intact_messages, log_structure, same_value

# --- opening ----------------------------------------------------------------------------


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(LogNotFoundError, match=r"nope\.mcap: no such file") as info:
        LogReader(tmp_path / "nope.mcap")
    assert isinstance(info.value, FileNotFoundError)


def test_directory_instead_of_a_file(tmp_path: Path, make_log: Any) -> None:
    make_log("inside.mcap")
    with pytest.raises(
        LogIsDirectoryError,
        match=r"is a directory, expected an MCAP file \(it holds inside\.mcap\)",
    ):
        LogReader(tmp_path)


def test_empty_file(tmp_path: Path) -> None:
    (tmp_path / "e.mcap").write_bytes(b"")
    with pytest.raises(NotMcapError, match=r"e\.mcap: is empty \(0 bytes\)"):
        LogReader(tmp_path / "e.mcap")


@pytest.mark.parametrize("content", [b"PAR1 not mcap at all", b"\x00" * 100, b"x"])
def test_not_mcap(tmp_path: Path, content: bytes) -> None:
    (tmp_path / "n.mcap").write_bytes(content)
    with pytest.raises(
        NotMcapError, match=r"not an MCAP file \(starts with .*expected 89 4d 43 41 50 30 0d 0a\)"
    ):
        LogReader(tmp_path / "n.mcap")


def test_other_mcap_version(tmp_path: Path) -> None:
    (tmp_path / "v.mcap").write_bytes(b"\x89MCAP1\r\n" + b"\x00" * 40)
    with pytest.raises(UnsupportedLogError, match="major version"):
        LogReader(tmp_path / "v.mcap")


# --- truncation -------------------------------------------------------------------------


@pytest.mark.parametrize("where", CUTS)
def test_truncated_log(make_log: Any, tmp_path: Path, where: str) -> None:
    original = make_log("orig.mcap")
    cut = log_structure(original)[where]
    damaged = tmp_path / "cut.mcap"
    damaged.write_bytes(original.read_bytes()[:cut])

    with pytest.raises(TruncatedLogError, match=r"cut\.mcap: truncated.*allow_damaged=True"):
        LogReader(damaged)

    r = LogReader(damaged, allow_damaged=True)
    report = r.damage
    assert report is not None and report.truncated and report.damaged
    assert report.file_size == cut and 0 <= report.bytes_lost <= cut
    expected = intact_messages(original, cut)
    got = list(r.messages())
    assert [(a, b) for a, b, _ in got] == [(a, b) for a, b, _ in expected]
    assert all(same_value(x[2], y[2]) for x, y in zip(got, expected, strict=True))
    if where in ("inside a chunk", "inside a chunk header"):
        assert report.bytes_lost == cut - log_structure(original)["chunk start"]
        assert not report.messages_lost_exact
    if where == "inside a chunk":
        assert report.messages_lost > 0  # estimated from the cut chunk's declared size
    if where in ("at the summary", "inside the summary", "inside the footer", "one byte short"):
        assert len(got) == 429 and report.messages_lost == 0  # only the summary was lost
    if where not in ("inside magic", "inside header"):
        assert set(r.channels) == {"/imu", "/cutter", "/events"}  # defined before any chunk
        assert r.metadata == {"shearer.params": {"file_version": "3", "drum_radius_m": "0.9"}}
        # The fast path still works on what is left.
        assert r.read_columns("/imu").equals(r.read_columns("/imu", fast=False))
    assert "truncated" in str(report)


# --- corruption -------------------------------------------------------------------------


def _flip(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("prefetch", [False, True])
def test_corrupt_chunk_crc(make_log: Any, prefetch: bool) -> None:
    path = make_log()
    r = LogReader(path)
    chunk = next(c for c in r._index.chunks if 2 in c.message_index_offsets)  # a /cutter chunk
    _flip(path, chunk.offset + chunk.length - 10)  # inside the compressed records

    strict = LogReader(path, prefetch=prefetch)  # the summary is intact: opening works
    assert strict.read_columns("/imu").num_rows == 300  # other channels' chunks are fine
    with pytest.raises(
        CorruptChunkError, match=r"chunk at byte \d+: (CRC mismatch|zstd data does not decompress)"
    ):
        strict.read_columns("/cutter")
    with pytest.raises(CorruptChunkError):
        list(strict.messages())

    lenient = LogReader(path, allow_damaged=True, prefetch=prefetch)
    cols = lenient.read_columns("/cutter")
    report = lenient.damage
    assert report is not None and report.chunks_lost == 1 and not report.truncated
    assert report.messages_lost == 120 - cols.num_rows > 0 and report.messages_lost_exact
    assert len(list(lenient.messages())) == 429 - report.messages_lost
    assert lenient.damage == report  # the same chunk is counted once


@pytest.mark.parametrize("prefetch", [False, True])
def test_verify_reads_every_chunk(make_log: Any, prefetch: bool) -> None:
    path = make_log()
    assert LogReader(path, prefetch=prefetch).verify() is None
    chunk = LogReader(path)._index.chunks[-1]
    _flip(path, chunk.offset + chunk.length - 3)
    with pytest.raises(CorruptChunkError):
        LogReader(path, prefetch=prefetch).verify()
    report = LogReader(path, allow_damaged=True, prefetch=prefetch).verify()
    assert report is not None and report.chunks_lost == 1


def test_corrupt_chunk_header(make_log: Any) -> None:
    path = make_log()
    chunk = LogReader(path)._index.chunks[2]
    _flip(path, chunk.offset)  # the opcode
    with pytest.raises(CorruptChunkError, match="expected a Chunk record"):
        list(LogReader(path).messages())
    assert LogReader(path, allow_damaged=True).damage is None
    r = LogReader(path, allow_damaged=True)
    assert len(list(r.messages())) < 429 and r.damage is not None


def test_corrupt_summary(make_log: Any) -> None:
    path = make_log()
    size = path.stat().st_size
    _flip(path, size - 8 - 29 - 40)  # inside the summary
    with pytest.raises(CorruptLogError, match="summary CRC"):
        LogReader(path)
    r = LogReader(path, allow_damaged=True)
    assert len(list(r.messages())) == 429  # rebuilt by scanning
    assert r.damage is not None and r.damage.messages_lost == 0


def test_garbage_after_the_magic(tmp_path: Path) -> None:
    path = tmp_path / "g.mcap"
    path.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    with pytest.raises(CorruptLogError, match="expected the Header record"):
        LogReader(path)
    r = LogReader(path, allow_damaged=True)
    assert r.channels == {} and r.damage is not None and list(r.messages()) == []


# --- logs without summary or indexes (not an error) -------------------------------------


def _foreign(path: Path, *, chunked: bool, indexed: bool) -> None:
    from mcap_ros2.writer import Writer as Ros2Writer

    text = "float64 value\nstring label\n"
    with path.open("wb") as f:
        if indexed:
            w = Ros2Writer(f, chunk_size=200)
            schema = w.register_msgdef("p/msg/V", text)
            for i in range(50):
                w.write_message(
                    f"/v{i % 2}",
                    schema,
                    {"value": float(i), "label": "ab"[: i % 3]},
                    log_time=T0_NS + i,
                )
            w.finish()
            return
        raw = Writer(
            f,
            chunk_size=200,
            use_chunking=chunked,
            index_types=IndexType.NONE,
            repeat_channels=False,
            repeat_schemas=False,
            use_statistics=False,
            use_summary_offsets=False,
            compression=CompressionType.ZSTD,
        )
        raw.start(profile="ros2")
        sid = raw.register_schema("p/msg/V", "ros2msg", text.encode())
        chans = [raw.register_channel(f"/v{k}", "cdr", sid) for k in range(2)]
        from mcap_ros2._dynamic import serialize_dynamic

        enc = serialize_dynamic("p/msg/V", text)["p/msg/V"]
        for i in range(50):
            raw.add_message(
                chans[i % 2], T0_NS + i, enc({"value": float(i), "label": "ab"[: i % 3]}), T0_NS + i
            )
        raw.finish()


@pytest.mark.parametrize(("chunked", "indexed"), [(True, True), (True, False), (False, False)])
def test_foreign_logs_with_and_without_summary(
    tmp_path: Path, chunked: bool, indexed: bool
) -> None:
    path = tmp_path / "f.mcap"
    _foreign(path, chunked=chunked, indexed=indexed)
    r = LogReader(path)  # no summary / no indexes / no chunks: scanned, not an error
    assert r.damage is None
    assert {k: v.message_count for k, v in r.channels.items()} == {"/v0": 25, "/v1": 25}
    assert r.time_range == (T0_NS, T0_NS + 49)
    got = [(topic, m["value"]) for topic, _, m in r.messages()]
    assert got == [(f"/v{i % 2}", float(i)) for i in range(50)]
    cols = r.read_columns("/v1")
    assert cols["value"].tolist() == [float(i) for i in range(1, 50, 2)]
    assert cols.equals(r.read_columns("/v1", fast=False))


# --- writing ----------------------------------------------------------------------------


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".partial"))


def test_exception_inside_with_leaves_nothing(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    with pytest.raises(RuntimeError, match="boom"), LogWriter(path) as w:
        ch = w.add_channel("/c", "shearer_msgs/msg/Cutter")
        w.write_columns(ch, T0_NS + np.arange(1000), {"angle_left_rad": np.zeros(1000)})
        assert _leftovers(tmp_path)  # the temporary file exists meanwhile
        raise RuntimeError("boom")
    assert not path.exists() and _leftovers(tmp_path) == []


def test_existing_output_is_refused_before_writing(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(
        OutputExistsError, match=r"x\.mcap: already exists; pass overwrite=True"
    ) as info:
        LogWriter(path)
    assert isinstance(info.value, FileExistsError)
    assert path.read_bytes() == b"precious" and _leftovers(tmp_path) == []


def test_overwrite_replaces_only_on_success(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(ValueError, match="late"), LogWriter(path, overwrite=True) as w:
        w.add_channel("/c", "shearer_msgs/msg/Cutter")
        raise ValueError("late")
    assert path.read_bytes() == b"precious"
    with LogWriter(path, overwrite=True) as w:
        w.add_channel("/c", "shearer_msgs/msg/Cutter")
    assert LogReader(path).channels["/c"].message_count == 0
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@pytest.mark.parametrize(
    ("target", "match"),
    [
        ("missing/x.mcap", r"missing/x\.mcap: directory .*missing does not exist"),
        (".", r"is a directory, expected a file name"),
        ("afile/x.mcap", r"afile/x\.mcap: directory .*afile does not exist"),
    ],
)
def test_unwritable_output(tmp_path: Path, target: str, match: str) -> None:
    (tmp_path / "afile").write_bytes(b"")
    with pytest.raises(UnwritableOutputError, match=match):
        LogWriter(tmp_path / target)


def test_writer_usage_errors(tmp_path: Path) -> None:
    w = LogWriter(tmp_path / "u.mcap")
    ch = w.add_channel("/c", "shearer_msgs/msg/Cutter")
    with pytest.raises(WriterUsageError, match="already added"):
        w.add_channel("/c", "shearer_msgs/msg/Cutter")
    with pytest.raises(
        UnknownMessageTypeError, match=r"unknown message type 'shearer_msgs/Cuter'.*Cutter"
    ):
        w.add_channel("/d", "shearer_msgs/Cuter")
    with pytest.raises(WriterUsageError, match="no channel id 9; channels: 1 \\(/c\\)"):
        w.write(9, T0_NS, {})
    with pytest.raises(WriterUsageError, match="must map str to str"):
        w.add_metadata("m", {"k": 1})  # type: ignore[dict-item]
    with pytest.raises(WriterUsageError, match="chunk_size"):
        LogWriter(tmp_path / "v.mcap", chunk_size=0)
    with pytest.raises(WriterUsageError, match="compression"):
        LogWriter(tmp_path / "v.mcap", compression="lz4")  # type: ignore[arg-type]
    w.close()
    with pytest.raises(WriterUsageError, match="the writer is closed"):
        w.write(ch, T0_NS, {})


@pytest.mark.parametrize(
    ("t", "columns", "match"),
    [
        (
            [T0_NS],
            {"angle_left_rad": [1.0], "nope": [1.0]},
            r"unknown column\(s\) nope; columns: header\.stamp\.sec",
        ),
        (
            [T0_NS, T0_NS + 1],
            {"angle_left_rad": [1.0]},
            r"'angle_left_rad' has shape \(1,\), expected \(2,\)",
        ),
        ([T0_NS], {"angle_left_rad": ["a"]}, r"'angle_left_rad' has dtype <U1"),
        ([T0_NS], {"header.stamp.sec": [1.5]}, r"'header\.stamp\.sec' \(int32\) needs integers"),
        ([T0_NS], {"header.stamp.nanosec": [-1]}, r"outside the range of uint32"),
        ([-5], {}, r"log_time_ns must be in \[0, "),
        ([2**62], {}, r"header\.stamp\.sec is int32"),
        ([1.5], {}, r"log_time_ns must be a 1-D integer array"),
        ([T0_NS], {"header.frame_id": np.array(["a"])}, r"must be one str for all rows"),
    ],
)
def test_write_columns_errors(
    tmp_path: Path, t: list[Any], columns: dict[str, Any], match: str
) -> None:
    with LogWriter(tmp_path / "c.mcap") as w:
        ch = w.add_channel("/c", "shearer_msgs/msg/Cutter")
        with pytest.raises(MessageEncodeError, match=match):
            w.write_columns(ch, np.asarray(t), {k: np.asarray(v) for k, v in columns.items()})
    assert LogReader(tmp_path / "c.mcap").channels["/c"].message_count == 0  # nothing written


def test_write_errors_name_channel_and_field(tmp_path: Path) -> None:
    with LogWriter(tmp_path / "w.mcap") as w:
        ch = w.add_channel("/c", "shearer_msgs/msg/Cutter")
        with pytest.raises(
            MessageEncodeError,
            match=r"/c: shearer_msgs/msg/Cutter: <message>: unknown field\(s\) angle",
        ):
            w.write(ch, T0_NS, {"angle": 1.0})
        with pytest.raises(MessageEncodeError, match=r"header\.stamp\.sec \(int32\)"):
            w.write(ch, T0_NS, {"header": {"stamp": {"sec": "now", "nanosec": 0}, "frame_id": ""}})
        with pytest.raises(MessageEncodeError, match="log_time_ns must be an int"):
            w.write(ch, 1.5, {})  # type: ignore[arg-type]


def test_forgotten_close_discards_and_warns(tmp_path: Path) -> None:
    w = LogWriter(tmp_path / "f.mcap")
    w.add_channel("/c", "shearer_msgs/msg/Cutter")
    with pytest.warns(ResourceWarning, match="never closed; the log was discarded"):
        del w
        gc.collect()
    assert list(tmp_path.iterdir()) == []


def test_the_written_file_is_complete_before_it_appears(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    with LogWriter(path) as w:
        w.add_channel("/c", "shearer_msgs/msg/Cutter")
        assert not path.exists()
    assert LogReader(path).damage is None
    make_reader(io.BytesIO(path.read_bytes())).get_summary()


def test_disk_full_is_an_unwritable_output_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from formats.container import McapSink

    real_write = McapSink._write
    calls = {"n": 0}

    def failing_write(self: McapSink, data: bytes) -> None:
        calls["n"] += 1
        if calls["n"] > 6:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_write(self, data)

    monkeypatch.setattr(McapSink, "_write", failing_write)
    path = tmp_path / "full.mcap"
    full = r"full\.mcap: writing the log failed: .*No space left"
    with pytest.raises(UnwritableOutputError, match=full), LogWriter(path, chunk_size=1000) as w:
        ch = w.add_channel("/c", "shearer_msgs/msg/Cutter")
        for i in range(100):
            w.write_columns(ch, T0_NS + np.arange(i * 50, (i + 1) * 50), {})
    assert not path.exists() and _leftovers(tmp_path) == []


def test_chunk_times_beyond_int64_do_not_crash(tmp_path: Path) -> None:
    """Fuzz finding: a chunk header's start time (not covered by the CRC) of 2**64 - 1."""
    path = tmp_path / "t.mcap"
    with LogWriter(path, chunk_size=300) as w:
        ch = w.add_channel("/s", "shearer_msgs/msg/Strain")
        w.write_columns(ch, T0_NS + np.arange(40), {"chassis_microstrain": np.arange(40.0)})
    data = bytearray(path.read_bytes())
    for chunk in LogReader(path)._index.chunks:
        data[chunk.offset + 9 : chunk.offset + 17] = b"\xff" * 8  # message_start_time
    footer = len(data) - 8 - 29
    data[footer + 9 : footer + 29] = bytes(20)  # no summary: the reader scans chunk headers
    path.write_bytes(bytes(data))
    r = LogReader(path)
    assert r.read_columns("/s").num_rows == 40
    batches = list(r.iter_columns("/s", batch_ns=10))
    assert sum(b.num_rows for b in batches) == 40
