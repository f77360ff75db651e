"""recover(): a valid MCAP with exactly the intact messages."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from formats import LogReader, recover
from formats.errors import NotMcapError, OutputExistsError, WriterUsageError

from .helpers import CUTS, intact_messages, log_structure, same_value


def _same_messages(
    a: list[tuple[str, int, dict[str, Any]]], b: list[tuple[str, int, dict[str, Any]]]
) -> bool:
    return [(x, y) for x, y, _ in a] == [(x, y) for x, y, _ in b] and all(
        same_value(p[2], q[2]) for p, q in zip(a, b, strict=True)
    )


@pytest.mark.parametrize("where", [w for w in CUTS if w not in ("inside magic",)])
def test_recover_truncated_log(make_log: Any, tmp_path: Path, where: str) -> None:
    original = make_log("orig.mcap")
    cut = log_structure(original)[where]
    damaged = tmp_path / "cut.mcap"
    damaged.write_bytes(original.read_bytes()[:cut])
    before = damaged.read_bytes()

    report = recover(damaged, tmp_path / "fixed.mcap")

    assert damaged.read_bytes() == before  # the input is never modified
    assert report.damaged and report.truncated
    fixed = LogReader(tmp_path / "fixed.mcap")  # strict: a complete, valid log
    assert fixed.damage is None and fixed.verify() is None
    assert _same_messages(list(fixed.messages()), intact_messages(original, cut))
    if where != "inside header":
        assert fixed.metadata == LogReader(original).metadata
        assert {k: v[:3] for k, v in fixed.channels.items()} == {
            k: v[:3] for k, v in LogReader(original).channels.items()
        }
    with (tmp_path / "fixed.mcap").open("rb") as f:  # and a standard reader agrees
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == len(intact_messages(original, cut))


def test_recover_intact_log_is_lossless(make_log: Any, tmp_path: Path) -> None:
    original = make_log()
    report = recover(original, tmp_path / "copy.mcap")
    assert not report.damaged and str(report).endswith("no damage found")
    a, b = LogReader(original), LogReader(tmp_path / "copy.mcap")
    assert _same_messages(list(a.messages()), list(b.messages()))
    assert a.read_columns("/imu").equals(b.read_columns("/imu"))
    assert a.channels == b.channels and a.metadata == b.metadata


def test_recover_skips_corrupt_chunk(make_log: Any, tmp_path: Path) -> None:
    path = make_log()
    chunk = LogReader(path)._index.chunks[4]
    data = bytearray(path.read_bytes())
    data[chunk.offset + chunk.length - 5] ^= 0x55
    path.write_bytes(bytes(data))
    report = recover(path, tmp_path / "fixed.mcap")
    assert report.chunks_lost == 1 and not report.truncated
    fixed = LogReader(tmp_path / "fixed.mcap")
    assert len(list(fixed.messages())) == 429 - report.messages_lost


def test_recover_errors(make_log: Any, tmp_path: Path) -> None:
    path = make_log("a.mcap")
    (tmp_path / "b.mcap").write_bytes(b"keep")
    with pytest.raises(OutputExistsError, match="already exists"):
        recover(path, tmp_path / "b.mcap")
    assert (tmp_path / "b.mcap").read_bytes() == b"keep"
    with pytest.raises(WriterUsageError, match="cannot write over its source"):
        recover(path, path, overwrite=True)
    (tmp_path / "c.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(NotMcapError):
        recover(tmp_path / "c.mcap", tmp_path / "d.mcap")
    assert not (tmp_path / "d.mcap").exists()


def test_a_cut_log_loses_at_most_a_chunk_span_of_a_slow_channel(tmp_path: Path) -> None:
    # Channels fill their own chunks. A 1 Hz channel's chunk would take hours to fill
    # 1 MiB; the writer closes it after CHUNK_SPAN_NS of log time, so a log cut short
    # (power loss) keeps every channel up to about the same time.
    import numpy as np

    from formats import LogWriter
    from formats.container import CHUNK_SPAN_NS

    t0, minutes = 1_700_000_000 * 10**9, 10
    path = tmp_path / "long.mcap"
    with LogWriter(path) as w:
        imu = w.add_channel("/imu", "sensor_msgs/msg/Imu", frame_id="imu")
        cut = w.add_channel("/cutter", "shearer_msgs/msg/Cutter", frame_id="cutter")
        for block in range(minutes * 6):               # 10 s blocks, as the simulator writes
            a = t0 + block * 10 * 10**9
            t_fast = a + np.arange(2000, dtype=np.int64) * 5_000_000     # 200 Hz
            w.write_columns(imu, t_fast, {"angular_velocity.z": np.ones(2000)})
            t_slow = a + np.arange(10, dtype=np.int64) * 10**9            # 1 Hz
            w.write_columns(cut, t_slow, {"angle_left_rad": np.ones(10)})
    data = path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: int(0.6 * len(data))])
    recover(tmp_path / "cut.mcap", tmp_path / "fixed.mcap")
    fixed = LogReader(tmp_path / "fixed.mcap")
    last = {topic: max(t for tp, t, _ in fixed.messages() if tp == topic)
            for topic in ("/imu", "/cutter")}
    assert last["/imu"] - t0 > 0.5 * minutes * 60e9          # most of the fast channel kept
    assert last["/imu"] - last["/cutter"] <= CHUNK_SPAN_NS + 10 * 10**9
