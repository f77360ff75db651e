"""``recover``: write a repaired copy of what is intact in a damaged log.

In the spirit of ``mcap recover``: the source is read with ``allow_damaged=True``
(scanning it when its summary is missing or unusable); every intact chunk's messages,
every schema, channel, metadata and attachment record is written to a new, complete
MCAP file with chunk, message, metadata and attachment indexes, statistics and summary.
Payloads are copied byte for byte (nothing is decoded), metadata and attachment records
whole, so the copy holds exactly the intact messages and records. A channel whose
schema the log does not hold is left out (its messages counted as lost): a copy never
refers to a missing schema. The source is never modified.
"""

from __future__ import annotations

import os
import struct

import numpy as np

from formats.atomic import AtomicOutput
from formats.chunks import walk_records
from formats.columnar import BODY_OFFSET
from formats.container import McapSink
from formats.damage import DamageReport
from formats.errors import CorruptChunkError, UnwritableOutputError, WriterUsageError
from formats.reader import LogReader
from formats.records import (
    MESSAGE_HEAD,
    RECORD_PREFIX,
    Op,
    RecordError,
    attachment_crc_ok,
    parse_attachment,
)
from formats.writer import LIBRARY

__all__ = ["recover"]


def _uniform(data: bytes, channel_id: int) -> tuple[int, np.ndarray] | None:
    """``(record size, log times)`` if ``data`` is equal Message records of one channel."""
    u8 = np.frombuffer(data, np.uint8)
    if len(u8) < BODY_OFFSET or u8[0] != Op.MESSAGE:
        return None
    itemsize = 9 + int(u8[1:9].view("<u8")[0])
    if itemsize < BODY_OFFSET or len(u8) % itemsize:
        return None
    recs = u8.reshape(-1, itemsize)
    if not (recs[:, 0] == Op.MESSAGE).all():
        return None
    lengths = recs[:, 1:9].copy().view("<u8")[:, 0]
    channels = recs[:, 9:11].copy().view("<u2")[:, 0]
    if not ((lengths == itemsize - 9).all() and (channels == channel_id).all()):
        return None
    times = recs[:, 15:23].copy().view("<u8")[:, 0].astype(np.int64)
    return itemsize, times


def recover(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], *, overwrite: bool = False
) -> DamageReport:
    """Write the readable part of the log ``src`` to ``dst`` as a valid MCAP file.

    Parameters
    ----------
    src : str or os.PathLike
        The (possibly damaged) log. Not modified.
    dst : str or os.PathLike
        The repaired copy, written atomically.
    overwrite : bool, default False
        Replace an existing ``dst``.

    Returns
    -------
    DamageReport
        What was lost (``report.damaged`` is False for an intact source).

    Raises
    ------
    LogNotFoundError, NotMcapError, ...
        If ``src`` cannot be opened as MCAP at all.
    OutputExistsError, UnwritableOutputError
        If ``dst`` exists (and not ``overwrite``) or cannot be written.
    WriterUsageError
        If ``dst`` is ``src``.
    """
    reader = LogReader(src, allow_damaged=True, prefetch=True)  # a copy: I/O bound
    if os.path.exists(dst) and os.path.samefile(src, dst):
        raise WriterUsageError(f"{dst}: recover() cannot write over its source")
    index = reader._index  # the package's own reader: internal access is intended
    out = AtomicOutput(dst, overwrite=overwrite)
    try:
        sink = McapSink(
            out.file,
            chunk_size=1 << 20,
            compression="zstd",
            profile=index.profile,
            library=LIBRARY + " (recover)",
        )
        try:
            _copy(reader, sink)
        except BaseException:
            sink.abort()
            raise
        sink.finish()
    except OSError as err:
        out.discard()
        raise UnwritableOutputError(f"{dst}: writing the recovered log failed: {err}") from err
    except BaseException:
        out.discard()
        raise
    out.commit()
    return reader._damage.snapshot()


def _copy(reader: LogReader, sink: McapSink) -> None:
    index = reader._index
    damage = reader._damage
    channels = {}
    for channel in sorted(index.channels.values(), key=lambda c: c.id):
        if channel.schema_id and channel.schema_id not in index.schemas:
            n = index.counts.get(channel.id, 0)
            damage.add(
                f"{index.path}: channel {channel.id} ({channel.topic!r}) refers to schema"
                f" {channel.schema_id}, which the log does not hold; its {n} message(s) are"
                " not copied",
                messages_lost=n,
            )
            continue
        channels[channel.id] = channel
    for schema in sorted(index.schemas.values(), key=lambda s: s.id):
        sink.add_schema(schema.id, schema.name, schema.encoding, schema.data)
    for channel in channels.values():
        sink.add_channel(
            channel.id, channel.schema_id, channel.topic, channel.message_encoding, channel.metadata
        )
    with index.path.open("rb") as f:
        for offset, length, name in index.metadata_records:
            f.seek(offset)
            sink.add_metadata_record(f.read(length), name)
        for offset, length in index.attachments:
            f.seek(offset)
            _copy_attachment(reader, sink, f.read(length), offset)
    known = set(channels)
    chunks = sorted(index.chunks, key=lambda c: c.offset)
    for chunk, data in reader._loaded(chunks):
        if data is None:
            continue
        counts = chunk.counts or {}
        single = next(iter(counts)) if len(counts) == 1 else None
        if single is not None and single in known and not chunk.inline:
            uniform = _uniform(data, chunk.local_id(single))
            if uniform is not None:
                itemsize, times = uniform
                raw = np.frombuffer(data, np.uint8)
                if chunk.id_map is not None:  # renumbered: the records carry the new id
                    raw = raw.copy()
                    raw.reshape(-1, itemsize)[:, 9:11] = np.frombuffer(
                        single.to_bytes(2, "little"), np.uint8
                    )
                sink.add_records(single, raw, times, itemsize)
                continue
        where = f"{index.path}: chunk at byte {chunk.offset}"
        try:
            records = list(walk_records(data, where))
        except CorruptChunkError as err:
            reader._lost(chunk, err)
            continue
        for op, start, end in records:
            if op != Op.MESSAGE or end - start < MESSAGE_HEAD.size:
                continue
            channel_id, seq, log_time, publish_time = MESSAGE_HEAD.unpack_from(data, start)
            if chunk.id_map is not None:
                channel_id = chunk.id_map.get(channel_id, -1)
            if channel_id not in known:
                reader._damage.add(
                    f"{where}: message on undefined channel {channel_id} dropped", messages_lost=1
                )
                continue
            sink.add_message(
                channel_id, log_time, publish_time, seq, data[start + MESSAGE_HEAD.size : end]
            )


def _copy_attachment(reader: LogReader, sink: McapSink, raw: bytes, offset: int) -> None:
    """Copy an Attachment record byte for byte if it is whole and passes its CRC."""
    try:
        op, length = RECORD_PREFIX.unpack_from(raw, 0)
        if op != Op.ATTACHMENT or 9 + length != len(raw):
            raise RecordError(f"no Attachment record of {len(raw)} bytes there")
        entry = parse_attachment(raw, 9, len(raw))
        if not attachment_crc_ok(raw, 9, len(raw)):
            raise RecordError(f"attachment {entry.name!r} fails its CRC")
    except (RecordError, struct.error) as err:
        reader._damage.add(
            f"{reader.path}: corrupt at byte {offset}: {err}; the attachment is not copied",
            bytes_lost=len(raw),
        )
        return
    sink.add_attachment_record(raw, entry)
