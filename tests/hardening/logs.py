"""Logs for the hardening tests: synthetic shearer logs, their damaged and odd variants.

The synthetic sensor data (:mod:`tests.estimator.synthetic`) comes from the estimator's
own plant model, so a healthy log estimates cleanly and every warning a variant draws
comes from the variant's defect. Variants edit the span (times, stamps, values) before
writing, or the written bytes after.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from formats import LogReader, LogWriter
from tests.estimator.logs import TYPES
from tests.estimator.synthetic import T0_NS

S = 1_000_000_000
Span = dict[str, dict[str, Any]]


def write(path: Path, span: Span, *, chunk_size: int = 64 * 1024,
          extra: bool = False, types: dict[str, str] | None = None,
          compression: str = "zstd") -> Path:
    """Write a span as a shearer log (small chunks: every channel spans many chunks).

    ``extra`` adds channels the estimator does not know (they must be ignored);
    ``types`` overrides the message type of topics.
    """
    types = {**TYPES, **(types or {})}
    with LogWriter(path, overwrite=True, chunk_size=chunk_size,
                   compression=compression) as w:  # type: ignore[arg-type]
        if extra:
            ch = w.add_channel("/diagnostics/ventilation", "shearer_msgs/msg/Event")
            for i in range(20):
                w.write(ch, T0_NS + i * S // 2, {"kind": "airflow", "detail": "{}"})
            imu = w.add_channel("/imu/spare", "sensor_msgs/msg/Imu", frame_id="spare")
            t = T0_NS + np.arange(0, 10 * S, S // 100, dtype=np.int64)
            w.write_columns(imu, t, {"angular_velocity.z": np.full(t.size, np.nan)})
        ids = {topic: w.add_channel(topic, types[topic],
                                    frame_id=topic.strip("/").replace("/", "_"))
               for topic in span}
        # Second by second, every channel in turn, as a recorder writes: a cut keeps
        # the beginning of every channel. (Rows in the order given, times as given.)
        n_blocks = {t: -(-len(c["log_time_ns"]) // _rows_per_s(c)) for t, c in span.items()}
        for b in range(max(n_blocks.values())):
            for topic, cols in span.items():
                k = _rows_per_s(cols)
                part = slice(b * k, (b + 1) * k)
                times = np.asarray(cols["log_time_ns"])[part]
                if times.size:
                    w.write_columns(ids[topic], times,
                                    {f: np.asarray(v)[part] for f, v in cols.items()
                                     if f != "log_time_ns"})
    return path


def _rows_per_s(cols: dict[str, Any]) -> int:
    t = np.asarray(cols["log_time_ns"])
    span_s = max((int(t.max()) - int(t.min())) / S, 1e-9) if t.size > 1 else 1.0
    return max(1, round(t.size / span_s))


def variant(span: Span, edit: Callable[[Span], None]) -> Span:
    """A deep copy of ``span`` changed by ``edit``."""
    out = copy.deepcopy(span)
    edit(out)
    return out


def select(cols: dict[str, Any], keep: np.ndarray) -> None:
    """Keep rows ``keep`` (a mask or an index array) of every column of a channel."""
    for k in list(cols):
        cols[k] = np.asarray(cols[k])[keep]


def set_stamps(cols: dict[str, Any], stamp_ns: np.ndarray) -> None:
    """Give a channel explicit ``header.stamp`` values (the writer defaults to log times)."""
    cols["header.stamp.sec"] = (stamp_ns // S).astype(np.int32)
    cols["header.stamp.nanosec"] = (stamp_ns % S).astype(np.uint32)


def chunks_of(path: Path, topic: str) -> list[tuple[int, int]]:
    """``(offset, length)`` of the chunks holding ``topic``, in file order."""
    r = LogReader(path)
    cid = next(c.id for c in r._index.channels.values() if c.topic == topic)
    return sorted((c.offset, c.length) for c in r._index.chunks
                  if cid in c.message_index_offsets or cid in (c.counts or {}))


def corrupt(path: Path, dst: Path, offset: int) -> Path:
    """A copy of ``path`` with the byte at ``offset`` inverted."""
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    dst.write_bytes(bytes(data))
    return dst


def truncate(path: Path, dst: Path, size: int) -> Path:
    """A copy of ``path`` cut after ``size`` bytes (a power loss while writing)."""
    dst.write_bytes(path.read_bytes()[:size])
    return dst


def rewrite(src: Path, dst: Path, *, summary: bool = True, indexes: bool = True,
            add: Callable[[Writer], None] | None = None, crcs: bool = True,
            compress: bool = True, chunk_size: int = 1024 * 1024) -> Path:
    """Copy a log with the ``mcap`` package's writer, optionally without summary or
    message indexes (as some recorders write them); ``add(writer)`` may add channels.
    ``crcs=False, compress=False`` make a seed for fuzzing: mutations then reach the
    records and messages instead of failing a checksum."""
    with src.open("rb") as f, dst.open("wb") as g:
        reader = make_reader(f)
        w = Writer(g, chunk_size=chunk_size,
                   compression=CompressionType.ZSTD if compress else CompressionType.NONE,
                   index_types=IndexType.ALL if indexes else IndexType.NONE,
                   repeat_channels=summary, repeat_schemas=summary,
                   use_statistics=summary, use_summary_offsets=summary, enable_crcs=crcs)
        w.start(profile="ros2", library="tests.hardening")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding,
                                                       schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding,
                    schemas[schema.id] if schema is not None else 0, channel.metadata)
            w.add_message(channels[channel.id], message.log_time, message.data,
                          message.publish_time, message.sequence)
        if add is not None:
            add(w)
        w.finish()
    return dst


def foreign_channel(topic: str, msgtype: str, text: str, t_ns: np.ndarray,
                    messages: list[dict[str, Any]]) -> Callable[[Writer], None]:
    """An ``add`` for :func:`rewrite`: a channel of our topic with someone else's schema."""
    from mcap_ros2._dynamic import serialize_dynamic

    def add(w: Writer) -> None:
        encode = serialize_dynamic(msgtype, text)[msgtype]
        sid = w.register_schema(msgtype, "ros2msg", text.encode())
        cid = w.register_channel(topic, "cdr", sid, {"offered_qos_profiles": ""})
        for t, m in zip(t_ns, messages, strict=True):
            w.add_message(cid, int(t), encode(m), int(t))

    return add
