"""MCAP records: opcodes, serialisation and bounds-checked parsing.

Only what :mod:`formats` needs is modelled (MCAP spec, "Records"). Every parse function
takes a buffer and the offset of the record's *content* (after opcode and length) and
the content length; it raises :class:`RecordError` (never ``IndexError`` or
``struct.error``) when the content does not hold what it should. Callers turn that into
a :class:`~formats.errors.FormatError` that names the file and the offset.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import IntEnum

__all__ = [
    "MAGIC",
    "AttachmentIndexRecord",
    "AttachmentRecord",
    "ChannelRecord",
    "ChunkHeader",
    "ChunkIndexRecord",
    "DataEndRecord",
    "FooterRecord",
    "HeaderRecord",
    "MessageIndexRecord",
    "MessageRecord",
    "MetadataIndexRecord",
    "MetadataRecord",
    "Op",
    "Record",
    "RecordError",
    "SchemaRecord",
    "StatisticsRecord",
    "SummaryOffsetRecord",
]

#: File magic: ``\\x89MCAP0\\r\\n`` (major version 0).
MAGIC = b"\x89MCAP0\r\n"
#: Opcode (1 byte) and content length (uint64) before every record's content.
RECORD_PREFIX = struct.Struct("<BQ")
#: Channel id, sequence, log time, publish time: the fixed part of a Message record.
MESSAGE_HEAD = struct.Struct("<HIQQ")
#: Size of a Message record before its data: prefix (9) + fixed part (22).
MESSAGE_OVERHEAD = RECORD_PREFIX.size + MESSAGE_HEAD.size
#: Content of a Footer record: summary start, summary offset start, summary CRC.
FOOTER = struct.Struct("<QQI")
#: A whole Footer record (prefix + content).
FOOTER_RECORD_SIZE = RECORD_PREFIX.size + FOOTER.size
#: Chunk fields before the compression string: start, end, uncompressed size, crc.
CHUNK_HEAD = struct.Struct("<QQQI")

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")


class Op(IntEnum):
    """Record opcodes."""

    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    ATTACHMENT = 0x09
    ATTACHMENT_INDEX = 0x0A
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F


class RecordError(Exception):
    """Content of a record does not parse (internal; converted to a FormatError)."""


# --- serialisation ----------------------------------------------------------------------


def _str(value: str) -> bytes:
    data = value.encode("utf-8")
    return _U32.pack(len(data)) + data


def _map_str(values: Mapping[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in values.items())
    return _U32.pack(len(body)) + body


def record(op: int, content: bytes) -> bytes:
    """A whole record: opcode, length, content."""
    return RECORD_PREFIX.pack(op, len(content)) + content


def header_record(profile: str, library: str) -> bytes:
    """A Header record."""
    return record(Op.HEADER, _str(profile) + _str(library))


def schema_record(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    """A Schema record."""
    content = _U16.pack(schema_id) + _str(name) + _str(encoding) + _U32.pack(len(data)) + data
    return record(Op.SCHEMA, content)


def channel_record(
    channel_id: int, schema_id: int, topic: str, encoding: str, metadata: Mapping[str, str]
) -> bytes:
    """A Channel record."""
    content = (
        _U16.pack(channel_id)
        + _U16.pack(schema_id)
        + _str(topic)
        + _str(encoding)
        + _map_str(metadata)
    )
    return record(Op.CHANNEL, content)


def metadata_record(name: str, metadata: Mapping[str, str]) -> bytes:
    """A Metadata record."""
    return record(Op.METADATA, _str(name) + _map_str(metadata))


def chunk_record_head(
    start_ns: int, end_ns: int, *, uncompressed_size: int, crc: int, compression: str, size: int
) -> bytes:
    """Everything of a Chunk record before its (compressed) records."""
    content_len = CHUNK_HEAD.size + 4 + len(compression.encode()) + 8 + size
    return (
        RECORD_PREFIX.pack(Op.CHUNK, content_len)
        + CHUNK_HEAD.pack(start_ns, end_ns, uncompressed_size, crc)
        + _str(compression)
        + _U64.pack(size)
    )


def message_index_head(channel_id: int, n_entries: int) -> bytes:
    """Everything of a Message Index record before its ``(log_time, offset)`` pairs."""
    return RECORD_PREFIX.pack(Op.MESSAGE_INDEX, 2 + 4 + 16 * n_entries) + struct.pack(
        "<HI", channel_id, 16 * n_entries
    )


def chunk_index_record(entry: ChunkIndexRecord) -> bytes:
    """A Chunk Index record."""
    offsets = b"".join(
        struct.pack("<HQ", ch, off) for ch, off in sorted(entry.message_index_offsets.items())
    )
    content = (
        struct.pack(
            "<QQQQ",
            entry.start_ns,
            entry.end_ns,
            entry.chunk_offset,
            entry.chunk_length,
        )
        + _U32.pack(len(offsets))
        + offsets
        + _U64.pack(entry.message_index_length)
        + _str(entry.compression)
        + struct.pack("<QQ", entry.compressed_size, entry.uncompressed_size)
    )
    return record(Op.CHUNK_INDEX, content)


def statistics_record(stats: StatisticsRecord) -> bytes:
    """A Statistics record."""
    counts = b"".join(
        struct.pack("<HQ", ch, n) for ch, n in sorted(stats.channel_message_counts.items())
    )
    content = (
        struct.pack(
            "<QHIIIIQQ",
            stats.message_count,
            stats.schema_count,
            stats.channel_count,
            stats.attachment_count,
            stats.metadata_count,
            stats.chunk_count,
            stats.start_ns,
            stats.end_ns,
        )
        + _U32.pack(len(counts))
        + counts
    )
    return record(Op.STATISTICS, content)


def metadata_index_record(offset: int, length: int, name: str) -> bytes:
    """A Metadata Index record."""
    return record(Op.METADATA_INDEX, struct.pack("<QQ", offset, length) + _str(name))


def summary_offset_record(group_op: int, start: int, length: int) -> bytes:
    """A Summary Offset record."""
    return record(Op.SUMMARY_OFFSET, struct.pack("<BQQ", group_op, start, length))


def data_end_record(crc: int = 0) -> bytes:
    """A Data End record (``crc`` 0: data section CRC not computed)."""
    return record(Op.DATA_END, _U32.pack(crc))


# --- parsing ----------------------------------------------------------------------------


class Cursor:
    """Reads little-endian fields from ``buf[pos:end]``, bounds-checked.

    Parameters
    ----------
    buf : bytes-like
        The buffer.
    pos : int
        Start of the content.
    end : int
        End of the content (exclusive).
    """

    __slots__ = ("buf", "end", "pos")

    def __init__(self, buf: bytes | bytearray | memoryview, pos: int, end: int) -> None:
        if end > len(buf) or pos < 0 or pos > end:
            raise RecordError(f"record content {pos}..{end} exceeds the {len(buf)}-byte buffer")
        self.buf = buf
        self.pos = pos
        self.end = end

    def _take(self, n: int) -> int:
        start = self.pos
        if n < 0 or start + n > self.end:
            raise RecordError(f"field of {n} bytes at {start} runs past the record end {self.end}")
        self.pos = start + n
        return start

    def u8(self) -> int:
        return self.buf[self._take(1)]

    def u16(self) -> int:
        value: int = _U16.unpack_from(self.buf, self._take(2))[0]
        return value

    def u32(self) -> int:
        value: int = _U32.unpack_from(self.buf, self._take(4))[0]
        return value

    def u64(self) -> int:
        value: int = _U64.unpack_from(self.buf, self._take(8))[0]
        return value

    def raw(self, n: int) -> bytes:
        start = self._take(n)
        return bytes(self.buf[start : start + n])

    def string(self) -> str:
        data = self.raw(self.u32())
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError as err:
            raise RecordError(f"string at {self.pos - len(data)} is not UTF-8") from err

    def bytes_u32(self) -> bytes:
        return self.raw(self.u32())

    def map_str(self) -> dict[str, str]:
        length = self.u32()
        sub = Cursor(self.buf, self._take(length), self.pos)
        out: dict[str, str] = {}
        while sub.pos < sub.end:
            key = sub.string()
            out[key] = sub.string()
        return out

    def map_u16_u64(self) -> dict[int, int]:
        length = self.u32()
        if length % 10:
            raise RecordError(f"map of uint16 -> uint64 has length {length}, not a multiple of 10")
        sub = Cursor(self.buf, self._take(length), self.pos)
        out: dict[int, int] = {}
        while sub.pos < sub.end:
            key = sub.u16()
            out[key] = sub.u64()
        return out


@dataclass(frozen=True, slots=True)
class SchemaRecord:
    """A Schema record."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True, slots=True)
class ChannelRecord:
    """A Channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True, slots=True)
class ChunkHeader:
    """The fields of a Chunk record, with the position of its compressed records.

    ``records_offset`` and ``records_size`` locate the compressed bytes relative to the
    buffer that was parsed.
    """

    start_ns: int
    end_ns: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records_offset: int
    records_size: int


@dataclass(slots=True)
class ChunkIndexRecord:
    """A Chunk Index record (also built by the writer and by scanning)."""

    start_ns: int
    end_ns: int
    chunk_offset: int
    chunk_length: int
    message_index_offsets: dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


@dataclass(slots=True)
class StatisticsRecord:
    """A Statistics record."""

    message_count: int = 0
    schema_count: int = 0
    channel_count: int = 0
    attachment_count: int = 0
    metadata_count: int = 0
    chunk_count: int = 0
    start_ns: int = 0
    end_ns: int = 0
    channel_message_counts: dict[int, int] = field(default_factory=dict)


def parse_schema(buf: bytes | memoryview, pos: int, end: int) -> SchemaRecord:
    """Parse a Schema record's content."""
    c = Cursor(buf, pos, end)
    return SchemaRecord(c.u16(), c.string(), c.string(), c.bytes_u32())


def parse_channel(buf: bytes | memoryview, pos: int, end: int) -> ChannelRecord:
    """Parse a Channel record's content."""
    c = Cursor(buf, pos, end)
    return ChannelRecord(c.u16(), c.u16(), c.string(), c.string(), c.map_str())


def parse_metadata(buf: bytes | memoryview, pos: int, end: int) -> tuple[str, dict[str, str]]:
    """Parse a Metadata record's content."""
    c = Cursor(buf, pos, end)
    return c.string(), c.map_str()


def parse_chunk_header(buf: bytes | memoryview, pos: int, end: int) -> ChunkHeader:
    """Parse a Chunk record's content up to (not including) its compressed records.

    ``buf`` may hold only the beginning of the content: the compressed records need not
    be present, only their declared size must fit in ``end``.
    """
    c = Cursor(buf, pos, min(end, len(buf)))
    start_ns, end_ns, usize, crc = c.u64(), c.u64(), c.u64(), c.u32()
    compression = c.string()
    size = c.u64()
    if c.pos + size > end:  # bytes after the records are padding (MCAP spec)
        raise RecordError(
            f"chunk declares {size} bytes of records but its record holds {end - c.pos}"
        )
    return ChunkHeader(start_ns, end_ns, usize, crc, compression, c.pos, size)


def parse_chunk_index(buf: bytes | memoryview, pos: int, end: int) -> ChunkIndexRecord:
    """Parse a Chunk Index record's content."""
    c = Cursor(buf, pos, end)
    start_ns, end_ns, offset, length = c.u64(), c.u64(), c.u64(), c.u64()
    offsets = c.map_u16_u64()
    mi_length = c.u64()
    compression = c.string()
    return ChunkIndexRecord(
        start_ns, end_ns, offset, length, offsets, mi_length, compression, c.u64(), c.u64()
    )


def parse_statistics(buf: bytes | memoryview, pos: int, end: int) -> StatisticsRecord:
    """Parse a Statistics record's content."""
    c = Cursor(buf, pos, end)
    return StatisticsRecord(
        message_count=c.u64(),
        schema_count=c.u16(),
        channel_count=c.u32(),
        attachment_count=c.u32(),
        metadata_count=c.u32(),
        chunk_count=c.u32(),
        start_ns=c.u64(),
        end_ns=c.u64(),
        channel_message_counts=c.map_u16_u64(),
    )


def parse_metadata_index(buf: bytes | memoryview, pos: int, end: int) -> tuple[int, int, str]:
    """Parse a Metadata Index record's content: ``(offset, length, name)``."""
    c = Cursor(buf, pos, end)
    return c.u64(), c.u64(), c.string()


def parse_message_index_head(buf: bytes | memoryview, pos: int, end: int) -> tuple[int, int]:
    """Parse the start of a Message Index record's content: ``(channel id, entries)``."""
    c = Cursor(buf, pos, min(end, len(buf)))
    channel_id = c.u16()
    length = c.u32()
    if length % 16 or c.pos + length > end:  # bytes after the entries are padding
        raise RecordError(f"message index of {length} bytes does not fit its record")
    return channel_id, length // 16


# --- the other records (the streamed reader of :mod:`formats.stream`) -------------------


@dataclass(frozen=True, slots=True)
class HeaderRecord:
    """A Header record."""

    profile: str
    library: str


@dataclass(frozen=True, slots=True)
class FooterRecord:
    """A Footer record."""

    summary_start: int
    summary_offset_start: int
    summary_crc: int


@dataclass(frozen=True, slots=True)
class MessageRecord:
    """A Message record."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True, slots=True)
class MessageIndexRecord:
    """A Message Index record: ``(log_time, offset)`` pairs of one channel in a chunk."""

    channel_id: int
    entries: tuple[tuple[int, int], ...]


@dataclass(frozen=True, slots=True)
class AttachmentRecord:
    """An Attachment record (``crc`` 0: not computed)."""

    log_time: int
    create_time: int
    name: str
    media_type: str
    data: bytes
    crc: int


@dataclass(frozen=True, slots=True)
class AttachmentIndexRecord:
    """An Attachment Index record."""

    offset: int
    length: int
    log_time: int
    create_time: int
    data_size: int
    name: str
    media_type: str


@dataclass(frozen=True, slots=True)
class MetadataRecord:
    """A Metadata record."""

    name: str
    metadata: dict[str, str]


@dataclass(frozen=True, slots=True)
class MetadataIndexRecord:
    """A Metadata Index record."""

    offset: int
    length: int
    name: str


@dataclass(frozen=True, slots=True)
class SummaryOffsetRecord:
    """A Summary Offset record."""

    group_opcode: int
    group_start: int
    group_length: int


@dataclass(frozen=True, slots=True)
class DataEndRecord:
    """A Data End record (``data_section_crc`` 0: not computed)."""

    data_section_crc: int


Record = (
    HeaderRecord
    | FooterRecord
    | SchemaRecord
    | ChannelRecord
    | MessageRecord
    | MessageIndexRecord
    | ChunkIndexRecord
    | AttachmentRecord
    | AttachmentIndexRecord
    | StatisticsRecord
    | MetadataRecord
    | MetadataIndexRecord
    | SummaryOffsetRecord
    | DataEndRecord
)


def parse_header(buf: bytes | memoryview, pos: int, end: int) -> HeaderRecord:
    """Parse a Header record's content."""
    c = Cursor(buf, pos, end)
    return HeaderRecord(c.string(), c.string())


def parse_footer(buf: bytes | memoryview, pos: int, end: int) -> FooterRecord:
    """Parse a Footer record's content."""
    c = Cursor(buf, pos, end)
    return FooterRecord(c.u64(), c.u64(), c.u32())


def parse_message(buf: bytes | memoryview, pos: int, end: int) -> MessageRecord:
    """Parse a Message record's content (the data runs to the record's end)."""
    c = Cursor(buf, pos, end)
    channel_id, sequence, log_time, publish_time = c.u16(), c.u32(), c.u64(), c.u64()
    return MessageRecord(channel_id, sequence, log_time, publish_time, c.raw(end - c.pos))


def parse_message_index(buf: bytes | memoryview, pos: int, end: int) -> MessageIndexRecord:
    """Parse a Message Index record's content."""
    c = Cursor(buf, pos, end)
    channel_id = c.u16()
    length = c.u32()
    if length % 16:
        raise RecordError(f"message index of {length} bytes is not a whole number of entries")
    sub = Cursor(buf, c._take(length), c.pos)
    entries = []
    while sub.pos < sub.end:
        t = sub.u64()
        entries.append((t, sub.u64()))
    return MessageIndexRecord(channel_id, tuple(entries))


def parse_attachment(buf: bytes | memoryview, pos: int, end: int) -> AttachmentRecord:
    """Parse an Attachment record's content (its CRC is checked by the caller)."""
    c = Cursor(buf, pos, end)
    log_time, create_time = c.u64(), c.u64()
    name, media_type = c.string(), c.string()
    data = c.raw(c.u64())
    return AttachmentRecord(log_time, create_time, name, media_type, data, c.u32())


def attachment_crc_ok(buf: bytes | memoryview, pos: int, end: int) -> bool:
    """True if an Attachment record's content passes its CRC (or carries none)."""
    c = Cursor(buf, pos, end)
    c.u64()
    c.u64()
    c.string()
    c.string()
    c.raw(c.u64())
    covered = c.pos
    crc = c.u32()
    return crc == 0 or zlib.crc32(memoryview(buf)[pos:covered]) == crc


def parse_attachment_index(
    buf: bytes | memoryview, pos: int, end: int
) -> AttachmentIndexRecord:
    """Parse an Attachment Index record's content."""
    c = Cursor(buf, pos, end)
    offset, length, log_time, create_time, data_size = c.u64(), c.u64(), c.u64(), c.u64(), c.u64()
    return AttachmentIndexRecord(
        offset, length, log_time, create_time, data_size, c.string(), c.string()
    )


def parse_summary_offset(buf: bytes | memoryview, pos: int, end: int) -> SummaryOffsetRecord:
    """Parse a Summary Offset record's content."""
    c = Cursor(buf, pos, end)
    return SummaryOffsetRecord(c.u8(), c.u64(), c.u64())


def parse_data_end(buf: bytes | memoryview, pos: int, end: int) -> DataEndRecord:
    """Parse a Data End record's content."""
    return DataEndRecord(Cursor(buf, pos, end).u32())


def attachment_index_record(entry: AttachmentIndexRecord) -> bytes:
    """An Attachment Index record."""
    content = struct.pack(
        "<QQQQQ",
        entry.offset,
        entry.length,
        entry.log_time,
        entry.create_time,
        entry.data_size,
    ) + _str(entry.name) + _str(entry.media_type)
    return record(Op.ATTACHMENT_INDEX, content)
