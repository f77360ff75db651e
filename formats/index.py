"""Index of an MCAP file: from its summary, or by scanning its data section.

:func:`build_index` opens a log, checks the magic bytes, and reads the summary (schemas,
channels, statistics, chunk and metadata indexes). A file without a summary is scanned
record by record -- chunk *headers* and message indexes only, decompressing a chunk only
when nothing else tells which channels it holds. A damaged file (truncated, corrupt
summary) raises, unless ``allow_damaged`` is set: then it is scanned too, up to the
first damaged record, and the losses are recorded in a :class:`DamageTracker`.

Every offset and length read from the file is checked before use, so garbage ends in a
:class:`~formats.errors.FormatError`.
"""

from __future__ import annotations

import os
import stat
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import BinaryIO, TypeVar

from formats import records as rec
from formats.chunks import MAX_CHUNK_BYTES, load_chunk, walk_records
from formats.damage import DamageTracker
from formats.errors import (
    CorruptChunkError,
    CorruptLogError,
    DamagedLogError,
    LogIsDirectoryError,
    LogNotFoundError,
    LogUnreadableError,
    NotMcapError,
    TruncatedLogError,
    UnsupportedLogError,
)
from formats.records import (
    MAGIC,
    RECORD_PREFIX,
    ChannelRecord,
    Op,
    RecordError,
    SchemaRecord,
    StatisticsRecord,
)

__all__ = ["ChunkRef", "LogIndex", "build_index", "open_log"]

_R = TypeVar("_R", SchemaRecord, ChannelRecord)

#: Bytes read to parse a chunk header (fixed fields + a short compression name).
_CHUNK_HEAD_READ = rec.CHUNK_HEAD.size + 4 + 64 + 8
#: Records that never belong in a summary section: a summary holding one is not one
#: (the footer's ``summary_start`` points elsewhere, e.g. into a chunk).
_NOT_IN_SUMMARY = frozenset(
    {0, Op.HEADER, Op.FOOTER, Op.MESSAGE, Op.CHUNK, Op.MESSAGE_INDEX, Op.ATTACHMENT,
     Op.METADATA, Op.DATA_END}
)
#: Records checked between the Header and the first record a summary indexes (our
#: writer puts a few dozen definitions and metadata there; others none).
_START_RECORDS = 256
#: Bytes read to check them (a few definitions; larger records end the check).
_START_BYTES = 1 << 16


#: What a reader does with a summary it cannot use (said when it reads on).
_SCANNED = "; the index was rebuilt by scanning the data"


class _RedefinedError(Exception):
    """A schema or channel id defined twice, differently (internal)."""


@dataclass
class _Log:
    """One log of a file, and how its ids map to the index's (internal).

    Logs appended to each other may number the same channel differently, or give one id
    to two channels: each log's ids are mapped to the index's, equal where they can be.
    """

    start: int
    channels: dict[int, int] = field(default_factory=dict)
    schemas: dict[int, int] = field(default_factory=dict)


@dataclass(slots=True)
class ChunkRef:
    """Where a chunk (or a run of messages outside chunks) lies, and what it holds.

    Attributes
    ----------
    offset : int
        File offset of the Chunk record (of the first Message record if ``inline``).
    length : int
        Length of the whole record (of the run of records if ``inline``).
    start_ns, end_ns : int
        Log time range of its messages.
    compression : str
        ``""``, ``"zstd"`` or ``"lz4"``.
    uncompressed_size : int
        Bytes of records once decompressed.
    message_index_offsets : dict of int to int
        Channel id -> file offset of its Message Index record (may be empty).
    counts : dict of int to int or None
        Channel id -> number of messages, where known.
    inline : bool
        True for Message records outside chunks (unchunked files).
    log : int
        Which log of the file holds it (0; more in a file of logs appended to each other).
    id_map : dict of int to int or None
        Channel id in the chunk's records -> channel id of the index, where they differ
        (a log appended to another that numbers its channels otherwise); None if equal.
        ``counts`` and ``message_index_offsets`` are keyed by the index's ids.
    """

    offset: int
    length: int
    start_ns: int
    end_ns: int
    compression: str
    uncompressed_size: int
    message_index_offsets: dict[int, int] = field(default_factory=dict)
    counts: dict[int, int] | None = None
    inline: bool = False
    log: int = 0
    id_map: dict[int, int] | None = None

    def local_id(self, channel_id: int) -> int:
        """The id that the chunk's records use for the index's channel ``channel_id``."""
        if self.id_map is None:
            return channel_id
        return next((k for k, v in self.id_map.items() if v == channel_id), -1)

    def may_hold(self, channel_ids: set[int] | None) -> bool:
        """False only if this chunk is known to hold none of ``channel_ids``."""
        if channel_ids is None:
            return True
        if self.counts is not None:
            return any(self.counts.get(c, 0) for c in channel_ids)
        if self.message_index_offsets:
            return any(c in self.message_index_offsets for c in channel_ids)
        return True

    def overlaps(self, start_ns: int | None, end_ns: int | None) -> bool:
        """True if the chunk may hold messages with ``start_ns <= t < end_ns``."""
        if start_ns is not None and self.end_ns < start_ns:
            return False
        return not (end_ns is not None and self.start_ns >= end_ns)


@dataclass
class LogIndex:
    """What :func:`build_index` learnt about a log."""

    path: Path
    file_size: int
    profile: str = ""
    schemas: dict[int, SchemaRecord] = field(default_factory=dict)
    channels: dict[int, ChannelRecord] = field(default_factory=dict)
    chunks: list[ChunkRef] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[tuple[int, int]] = field(default_factory=list)
    metadata_records: list[tuple[int, int, str]] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    time_range: tuple[int, int] = (0, 0)
    has_summary: bool = False
    damage: DamageTracker | None = None

    def where(self, offset: int | None = None) -> str:
        """``path`` (and ``at byte offset``) for messages."""
        return f"{self.path}" if offset is None else f"{self.path}: at byte {offset}"


def open_log(path: str | os.PathLike[str]) -> tuple[Path, BinaryIO, int]:
    """Open a log for reading, with the errors of data.md's exit code 3.

    Returns
    -------
    tuple
        ``(path, binary file, size)``.

    Raises
    ------
    LogNotFoundError, LogIsDirectoryError, LogUnreadableError, NotMcapError
        If the file is missing, a directory, unreadable, or empty.
    """
    p = Path(os.fspath(path))
    try:
        st = p.stat()
    except (FileNotFoundError, NotADirectoryError) as err:
        raise LogNotFoundError(f"{p}: no such file") from err
    except OSError as err:
        raise LogUnreadableError(f"{p}: cannot be read: {err.strerror or err}") from err
    if stat.S_ISDIR(st.st_mode):
        inside = sorted(x.name for x in p.glob("*.mcap"))[:3]
        hint = f" (it holds {', '.join(inside)})" if inside else ""
        raise LogIsDirectoryError(f"{p}: is a directory, expected an MCAP file{hint}")
    if not stat.S_ISREG(st.st_mode):
        raise LogUnreadableError(f"{p}: is not a regular file")
    if st.st_size == 0:
        raise NotMcapError(f"{p}: is empty (0 bytes), expected an MCAP file")
    try:
        f = p.open("rb")
    except OSError as err:
        raise LogUnreadableError(f"{p}: cannot be opened: {err.strerror or err}") from err
    return p, f, st.st_size


def _op_name(op: int) -> str:
    try:
        return Op(op).name
    except ValueError:
        return f"opcode {op:#04x}"


def _read_at(f: BinaryIO, offset: int, n: int) -> bytes:
    f.seek(offset)
    return f.read(n)


class _Builder:
    """Builds a :class:`LogIndex` (one use)."""

    def __init__(self, path: Path, f: BinaryIO, size: int, allow_damaged: bool) -> None:
        self.f = f
        self.size = size
        self.allow_damaged = allow_damaged
        self.index = LogIndex(path, size)
        self.damage = DamageTracker(str(path), size)
        self.index.damage = self.damage
        self.data_start = 8
        #: Each log of the file (more than one: logs appended to each other).
        self.logs = [_Log(0)]
        #: Offsets of the chunks decompressed by :meth:`inspect`.
        self.inspected: set[int] = set()

    # --- problems ----------------------------------------------------------------------

    def truncated(
        self,
        offset: int,
        what: str,
        *,
        bytes_lost: int = 0,
        messages_lost: int = 0,
        exact: bool = True,
    ) -> None:
        msg = f"{self.index.path}: truncated at byte {offset} of {self.size}: {what}"
        if not self.allow_damaged:
            raise TruncatedLogError(msg + "; open with allow_damaged=True to read the rest")
        self.damage.truncated = True
        self.damage.add(msg, bytes_lost=bytes_lost, messages_lost=messages_lost, exact=exact)

    def corrupt(
        self,
        offset: int,
        what: str,
        err: Exception | None = None,
        *,
        bytes_lost: int = 0,
        messages_lost: int = 0,
        exact: bool = True,
        then: str = "",
    ) -> None:
        """Record damage (``then``: what the reader does about it, when it reads on)."""
        msg = f"{self.index.path}: corrupt at byte {offset}: {what}"
        if not self.allow_damaged:
            raise CorruptLogError(msg + "; open with allow_damaged=True to read the rest") from err
        self.damage.add(msg + then, bytes_lost=bytes_lost, messages_lost=messages_lost, exact=exact)

    # --- entry point ---------------------------------------------------------------------

    def build(self) -> LogIndex:
        head = _read_at(self.f, 0, 8)
        if head != MAGIC:
            if len(head) < 8 and MAGIC.startswith(head):
                self.truncated(0, "the file ends inside the magic bytes", bytes_lost=len(head))
                return self.index
            if head[:5] == MAGIC[:5]:
                raise UnsupportedLogError(
                    f"{self.index.path}: MCAP major version {head[5:6]!r} is not supported"
                    " (expected '0')"
                )
            raise NotMcapError(
                f"{self.index.path}: not an MCAP file (starts with {head.hex(' ')},"
                f" expected {MAGIC.hex(' ')})"
            )
        if not self.read_header():
            return self.index
        footer = self.read_footer()
        if footer is not None:
            summary_start, summary_offset_start, crc = footer
            if summary_start == 0 or not self.read_summary(
                summary_start, summary_offset_start, crc
            ):
                self.scan(footer_ok=True)
        else:
            if not self.allow_damaged:
                raise TruncatedLogError(
                    f"{self.index.path}: truncated: the file ({self.size} bytes) does not end"
                    " with an MCAP footer and magic (cut short, never finished, or followed"
                    " by other bytes); open with allow_damaged=True to read the intact part"
                )
            self.scan(footer_ok=False)
        self.finish()
        return self.index

    def read_header(self, at: int = 8) -> bool:
        """Read the Header record at ``at`` (after a log's magic); sets ``data_start``."""
        prefix = _read_at(self.f, at, 9)
        if len(prefix) < 9:
            self.truncated(at, "the file ends inside the Header record", bytes_lost=self.size - at)
            return False
        op, length = RECORD_PREFIX.unpack(prefix)
        if op != Op.HEADER:
            self.corrupt(
                at,
                f"expected the Header record (opcode 0x01), found opcode {op:#04x}",
                bytes_lost=self.size - at,
            )
            return False
        if at + 9 + length > self.size:
            self.truncated(at, "the file ends inside the Header record", bytes_lost=self.size - at)
            return False
        content = _read_at(self.f, at + 9, length)
        try:
            c = rec.Cursor(content, 0, len(content))
            profile = c.string()
            c.string()
        except RecordError as err:
            self.corrupt(at, f"malformed Header record: {err}", err, bytes_lost=self.size - at)
            return False
        if at == 8:
            self.index.profile = profile
        self.data_start = at + 9 + length
        return True

    def read_footer(self) -> tuple[int, int, int] | None:
        """``(summary_start, summary_offset_start, crc)``, or None if the file is cut."""
        tail_len = rec.FOOTER_RECORD_SIZE + 8
        if self.size < self.data_start + tail_len:
            return None
        tail = _read_at(self.f, self.size - tail_len, tail_len)
        if tail[-8:] != MAGIC:
            return None
        op, length = RECORD_PREFIX.unpack_from(tail, 0)
        if op != Op.FOOTER or length != rec.FOOTER.size:
            return None
        summary_start, summary_offset_start, crc = rec.FOOTER.unpack_from(tail, 9)
        return summary_start, summary_offset_start, crc

    # --- summary -------------------------------------------------------------------------

    def read_summary(self, summary_start: int, summary_offset_start: int, crc: int) -> bool:
        """Read the summary; False if the data must be scanned instead.

        The summary is an index of the data: it is used only when it checks out (its
        CRC, records that belong in a summary, offsets inside the data section, the data
        section starting with what it indexes) and says everything a reader needs
        (channels, their schemas, statistics). Otherwise the data is scanned; a summary
        that fails a check is recorded as damage, one that is merely incomplete is not.
        """
        footer_offset = self.size - rec.FOOTER_RECORD_SIZE - 8
        if not self.data_start <= summary_start <= footer_offset:
            self.corrupt(
                footer_offset,
                f"the footer points to a summary at byte {summary_start}, outside the file",
                then=_SCANNED,
            )
            return False
        data = _read_at(self.f, summary_start, footer_offset - summary_start)
        if crc:
            footer_head = _read_at(self.f, footer_offset, 1 + 8 + 8 + 8)
            actual = zlib.crc32(footer_head, zlib.crc32(data))
            if actual != crc:
                self.corrupt(
                    summary_start,
                    f"summary CRC {actual:#010x} != {crc:#010x}",
                    then=_SCANNED,
                )
                return False
        offsets_at = summary_offset_start - summary_start if summary_offset_start else len(data)
        schemas: dict[int, SchemaRecord] = {}
        channels: dict[int, ChannelRecord] = {}
        stats: StatisticsRecord | None = None
        chunks: list[ChunkRef] = []
        meta_index: list[tuple[int, int, str]] = []
        attachments: list[tuple[int, int]] = []
        pos = 0
        try:
            if not 0 <= offsets_at <= len(data):
                raise RecordError(f"summary offsets start at byte {summary_offset_start}")
            while pos < len(data):
                if pos + 9 > len(data):
                    raise RecordError("summary ends inside a record")
                op, length = RECORD_PREFIX.unpack_from(data, pos)
                start, end = pos + 9, pos + 9 + length
                if end > len(data):
                    raise RecordError(f"summary record of {length} bytes overruns the summary")
                if op in _NOT_IN_SUMMARY or (pos >= offsets_at and op != Op.SUMMARY_OFFSET):
                    raise RecordError(f"{_op_name(op)} record at byte {summary_start + pos}")
                if op == Op.SCHEMA:
                    s = rec.parse_schema(data, start, end)
                    schemas[s.id] = s
                elif op == Op.CHANNEL:
                    c = rec.parse_channel(data, start, end)
                    channels[c.id] = c
                elif op == Op.STATISTICS:
                    stats = rec.parse_statistics(data, start, end)
                elif op == Op.CHUNK_INDEX:
                    ci = rec.parse_chunk_index(data, start, end)
                    chunks.append(
                        ChunkRef(
                            ci.chunk_offset,
                            ci.chunk_length,
                            ci.start_ns,
                            ci.end_ns,
                            ci.compression,
                            ci.uncompressed_size,
                            dict(ci.message_index_offsets),
                        )
                    )
                elif op == Op.METADATA_INDEX:
                    meta_index.append(rec.parse_metadata_index(data, start, end))
                elif op == Op.ATTACHMENT_INDEX:
                    ai = rec.parse_attachment_index(data, start, end)
                    attachments.append((ai.offset, ai.length))
                pos = end
        except RecordError as err:
            self.corrupt(
                summary_start + pos,
                f"the footer's summary_start (byte {summary_start}) does not point at a"
                f" summary section ({err})",
                err,
                then=_SCANNED,
            )
            return False
        for ch in chunks:
            bad = ch.offset < self.data_start or ch.offset + ch.length > summary_start
            bad = bad or any(
                not ch.offset + ch.length <= o < summary_start
                for o in ch.message_index_offsets.values()
            )
            if bad:
                self.corrupt(
                    summary_start,
                    f"chunk index points outside the data section"
                    f" (chunk at byte {ch.offset}, {ch.length} bytes)",
                    then=_SCANNED,
                )
                return False
        referenced = set(stats.channel_message_counts) if stats else set()
        for ch in chunks:
            referenced.update(ch.message_index_offsets)
        incomplete = (
            stats is None  # counts, time range, metadata and attachments unknown
            or bool(referenced - set(channels))
            or stats.channel_count > len(channels)
            or (bool(chunks) and not channels)
            or any(c.schema_id and c.schema_id not in schemas for c in channels.values())
            or stats.schema_count > len(schemas)
            or (stats.message_count > 0 and not chunks)  # messages outside chunks
            or stats.chunk_count > len(chunks)
            or stats.metadata_count > len(meta_index)
            or stats.attachment_count > len(attachments)
        )
        if incomplete:
            return False  # not damage: a summary need not hold everything; scan instead
        first = min(
            [ch.offset for ch in chunks]
            + [o for o, _n, _name in meta_index]
            + [o for o, _n in attachments],
            default=summary_start,
        )
        if not self.data_start_indexed(first, {ch.offset for ch in chunks}, summary_start):
            return False
        assert stats is not None
        idx = self.index
        idx.has_summary = True
        idx.schemas, idx.channels = schemas, channels
        idx.chunks = sorted(chunks, key=lambda c: c.offset)
        idx.attachments = sorted(attachments)
        idx.counts = {k: v for k, v in stats.channel_message_counts.items() if k in channels}
        if stats.message_count:
            idx.time_range = (stats.start_ns, stats.end_ns)
        for offset, length, name in sorted(meta_index):
            self.read_metadata_at(offset, length, name, summary_start)
        return True

    def data_start_indexed(self, first: int, chunk_offsets: set[int], summary_start: int) -> bool:
        """False if the data section holds messages before ``first``, the first record the
        summary indexes (recorded as damage unless they are Message records outside chunks,
        which a summary does not index).

        Such data is not covered by the summary: typically a log that another log was
        appended to, whose summary indexes only the second. Up to
        :data:`_START_RECORDS` records are checked (definitions and metadata before the
        first chunk), read at once.
        """
        pos = self.data_start
        block = _read_at(self.f, pos, min(first - pos + 9, _START_BYTES))
        for _ in range(_START_RECORDS):
            if pos >= first or pos - self.data_start + 9 > len(block):
                return True
            op, length = RECORD_PREFIX.unpack_from(block, pos - self.data_start)
            if op == Op.DATA_END and pos + 9 + length == summary_start:
                return True  # a log without chunks
            if op == Op.MESSAGE:
                return False  # messages outside chunks, which no index covers: not damage
            if (op == Op.CHUNK and pos not in chunk_offsets) or op in (Op.DATA_END, Op.FOOTER):
                self.corrupt(
                    pos,
                    f"the summary does not index the {_op_name(op)} record at byte {pos}"
                    f" (it indexes from byte {first})",
                    then=_SCANNED,
                )
                return False
            pos += 9 + length
        return True

    def read_metadata_at(self, offset: int, length: int, name: str, limit: int) -> None:
        if not self.data_start <= offset or offset + length > limit or length < 9:
            self.corrupt(offset, f"metadata index for {name!r} points outside the data section")
            return
        data = _read_at(self.f, offset, length)
        try:
            op, content = RECORD_PREFIX.unpack_from(data, 0)
            if op != Op.METADATA or 9 + content != length:
                raise RecordError(f"no Metadata record at byte {offset}")
            got_name, values = rec.parse_metadata(data, 9, length)
        except RecordError as err:
            self.corrupt(offset, f"malformed metadata {name!r}: {err}", err)
            return
        self.index.metadata[got_name] = values
        self.index.metadata_records.append((offset, length, got_name))

    # --- scanning ------------------------------------------------------------------------

    def scan(self, *, footer_ok: bool) -> None:
        """Walk the file record by record: the data section, the summary, the footer; and
        on through any log appended after the first one's footer."""
        idx = self.index
        idx.has_summary = False
        idx.schemas, idx.channels, idx.chunks, idx.metadata = {}, {}, [], {}
        idx.attachments, idx.metadata_records = [], []
        idx.counts, idx.time_range = {}, (0, 0)
        pos: int | None = self.data_start
        while pos is not None:
            pos = self.scan_log(pos, footer_ok=footer_ok)
            if pos is None or pos >= self.size:
                return
            log_start = pos
            if _read_at(self.f, pos, 8) != MAGIC:
                self.corrupt(
                    pos,
                    f"the {self.size - pos} bytes after the log's footer are not MCAP",
                    bytes_lost=self.size - pos,
                )
                return
            if not self.read_header(pos + 8):
                return
            self.logs.append(_Log(log_start))
            self.damage.add(
                f"{self.index.path}: a second log starts at byte {log_start}, after the"
                " first one's footer (appended, as by a logger restarted); both are read"
            )
            pos = self.data_start

    def scan_log(self, pos: int, *, footer_ok: bool) -> int | None:
        """Scan one log from ``pos`` (after its Header) to the end of its magic.

        Returns the offset after the log's closing magic, or None if the scan stopped at
        damage (recorded).
        """
        size = self.size
        idx = self.index
        log_no = len(self.logs) - 1
        log = self.logs[log_no]
        last_chunk: ChunkRef | None = None
        inline: ChunkRef | None = None
        in_summary = False
        f = self.f

        def stop(offset: int, what: str, head: bytes = b"") -> None:
            if in_summary:  # the data is intact: only the index or the footer is lost
                if not footer_ok:
                    self.truncated(
                        offset,
                        "the summary or footer is cut; every data record is intact and the"
                        " index was rebuilt by scanning",
                    )
                return
            lost = size - offset
            est, exact = self.estimate_lost(head)
            if footer_ok:
                self.corrupt(offset, what, bytes_lost=lost, messages_lost=est)
            else:
                self.truncated(offset, what, bytes_lost=lost, messages_lost=est, exact=exact)

        while True:
            if pos >= size:
                if not in_summary:
                    # Cut exactly between records: nothing of the data is damaged, but
                    # the summary and footer are missing.
                    self.truncated(pos, "the file ends before its Data End record")
                else:
                    stop(pos, "")
                return None
            prefix = _read_at(f, pos, 9)
            if len(prefix) < 9:
                stop(pos, "the file ends inside a record header")
                return None
            op, length = RECORD_PREFIX.unpack(prefix)
            start, end = pos + 9, pos + 9 + int(length)
            if op == Op.FOOTER and end + 8 <= size:
                if _read_at(f, end, 8) == MAGIC:
                    return end + 8
                stop(pos, "the Footer record is not followed by the magic bytes")
                return None
            if end > size:
                head = _read_at(f, start, min(length, _CHUNK_HEAD_READ)) if op == Op.CHUNK else b""
                stop(pos, f"{_op_name(op)} record of {length} bytes runs past the end", head)
                return None
            if in_summary:
                pos = end
                continue
            if op != Op.MESSAGE:
                inline = None
            try:
                if op == Op.CHUNK:
                    head = _read_at(f, start, min(length, _CHUNK_HEAD_READ))
                    hdr = rec.parse_chunk_header(head, 0, length)
                    last_chunk = ChunkRef(
                        pos,
                        end - pos,
                        hdr.start_ns,
                        hdr.end_ns,
                        hdr.compression,
                        hdr.uncompressed_size,
                        log=log_no,
                    )
                    idx.chunks.append(last_chunk)
                elif op == Op.MESSAGE_INDEX:
                    head = _read_at(f, start, 6)
                    channel_id, n = rec.parse_message_index_head(head, 0, length)
                    if last_chunk is not None:
                        last_chunk.message_index_offsets[channel_id] = pos
                        if last_chunk.counts is None:
                            last_chunk.counts = {}
                        last_chunk.counts[channel_id] = n
                elif op in (Op.SCHEMA, Op.CHANNEL, Op.METADATA):
                    content = _read_at(f, start, length)
                    if op == Op.SCHEMA:
                        self.define_schema(rec.parse_schema(content, 0, length), log)
                    elif op == Op.CHANNEL:
                        self.define_channel(rec.parse_channel(content, 0, length), log)
                    else:
                        name, values = rec.parse_metadata(content, 0, length)
                        idx.metadata[name] = values
                        idx.metadata_records.append((pos, end - pos, name))
                    last_chunk = None
                elif op == Op.ATTACHMENT:
                    idx.attachments.append((pos, end - pos))
                    last_chunk = None
                elif op == Op.MESSAGE:
                    head = _read_at(f, start, rec.MESSAGE_HEAD.size)
                    if length < rec.MESSAGE_HEAD.size:
                        raise RecordError(f"Message record of {length} bytes is too short")
                    channel_id, _seq, log_time, _pub = rec.MESSAGE_HEAD.unpack(head)
                    if inline is None:
                        inline = ChunkRef(
                            pos, 0, log_time, log_time, "", 0, counts={}, inline=True, log=log_no
                        )
                        idx.chunks.append(inline)
                    inline.length = end - inline.offset
                    inline.uncompressed_size = inline.length
                    inline.start_ns = min(inline.start_ns, log_time)
                    inline.end_ns = max(inline.end_ns, log_time)
                    assert inline.counts is not None
                    inline.counts[channel_id] = inline.counts.get(channel_id, 0) + 1
                    last_chunk = None
                elif op == Op.DATA_END:
                    in_summary = True
                elif op == Op.FOOTER:
                    raise RecordError("the Footer record is cut")
                elif op == Op.HEADER:
                    raise RecordError("a second Header record")
                else:
                    last_chunk = None
            except _RedefinedError as err:
                stop(pos, str(err))
                return None
            except RecordError as err:
                stop(pos, f"malformed {_op_name(op)} record: {err}")
                return None
            pos = end

    def define_schema(self, s: SchemaRecord, log: _Log) -> None:
        """Add a Schema record found in the data of ``log``.

        Its id is kept where the index has it free or holds the same schema under it;
        else the schema gets the id the index gives the same schema, or a new one. One
        log defining an id twice, differently, is an error.
        """
        schemas = self.index.schemas
        known = log.schemas.get(s.id)
        if known is not None:
            if schemas[known] != replace(s, id=known):
                raise _RedefinedError(self.redefined("schema", s.id, s.name, log))
            return
        gid = _choose(schemas, s, s.id)
        if gid is None:
            raise _RedefinedError(f"schema {s.id} ({s.name!r}): no schema id is left")
        log.schemas[s.id] = gid
        schemas.setdefault(gid, replace(s, id=gid))

    def define_channel(self, c: ChannelRecord, log: _Log) -> None:
        """Add a Channel record found in the data of ``log`` (as :meth:`define_schema`;
        its schema id is the index's)."""
        channels = self.index.channels
        c = replace(c, schema_id=log.schemas.get(c.schema_id, c.schema_id))
        known = log.channels.get(c.id)
        if known is not None:
            if channels[known] != replace(c, id=known):
                raise _RedefinedError(self.redefined("channel", c.id, c.topic, log))
            return
        gid = _choose(channels, c, c.id)
        if gid is None:
            raise _RedefinedError(f"channel {c.id} ({c.topic!r}): no channel id is left")
        log.channels[c.id] = gid
        channels.setdefault(gid, replace(c, id=gid))

    def redefined(self, what: str, id_: int, name: str, log: _Log) -> str:
        where = f" in the log appended at byte {log.start}" if log.start else ""
        return f"{what} {id_} ({name!r}) is defined again{where}, differently"

    def map_ids(self) -> None:
        """Key every chunk's counts by the index's channel ids (see :class:`_Log`)."""
        for chunk in self.index.chunks:
            ids = self.logs[chunk.log].channels
            if all(k == v for k, v in ids.items()) and (
                chunk.counts is None or set(chunk.counts) <= set(ids)
            ):
                continue
            # An id the log never defined maps to none of the index's (negative) ids.
            full = {k: ids.get(k, -1 - k) for k in (*ids, *(chunk.counts or ()))}
            chunk.id_map = full
            if chunk.counts is not None:
                chunk.counts = {full[k]: v for k, v in chunk.counts.items()}
            chunk.message_index_offsets = {
                full.get(k, -1 - k): v for k, v in chunk.message_index_offsets.items()
            }

    def estimate_lost(self, chunk_head: bytes) -> tuple[int, bool]:
        """Messages in a cut chunk (from its header), estimated from intact chunks."""
        if not chunk_head:
            return 0, True
        try:
            c = rec.Cursor(chunk_head, 0, len(chunk_head))
            c.u64()
            c.u64()
            usize = c.u64()
        except RecordError:
            return 0, False
        messages = sum(sum(ch.counts.values()) for ch in self.index.chunks if ch.counts)
        size = sum(ch.uncompressed_size for ch in self.index.chunks if ch.counts)
        per_message = size / messages if messages else 100.0
        return round(min(usize, MAX_CHUNK_BYTES) / per_message), False

    # --- after the summary or the scan -----------------------------------------------------

    def finish(self) -> None:
        idx = self.index
        if not idx.has_summary:
            for chunk in idx.chunks:
                defined = self.logs[chunk.log].channels
                known = chunk.counts is not None and set(chunk.counts) <= set(defined)
                if not known:
                    self.inspect(chunk)
            # Schemas that only chunks hold (channels defined outside them, or with message
            # indexes that spared the inspection above).
            for chunk in idx.chunks:
                if not any(
                    c.schema_id and c.schema_id not in idx.schemas for c in idx.channels.values()
                ):
                    break
                if not chunk.inline and chunk.offset not in self.inspected:
                    self.inspect(chunk)
            if len(self.logs) > 1:
                self.map_ids()
        self.drop_repeated_chunks()
        if not idx.has_summary:
            # Drop chunks known to hold nothing (or lost while inspecting them).
            idx.chunks = [c for c in idx.chunks if c.counts is None or any(c.counts.values())]
            counts: dict[int, int] = {}
            for chunk in idx.chunks:
                for k, v in (chunk.counts or {}).items():
                    counts[k] = counts.get(k, 0) + v
            idx.counts = {k: v for k, v in counts.items() if k in idx.channels}
            with_messages = [c for c in idx.chunks if c.counts and any(c.counts.values())]
            if with_messages:
                idx.time_range = (
                    min(c.start_ns for c in with_messages),
                    max(c.end_ns for c in with_messages),
                )
        for channel_id in idx.channels:
            idx.counts.setdefault(channel_id, 0)

    def drop_repeated_chunks(self) -> None:
        """Read a chunk that the file holds twice (the same bytes) once, and count it.

        A repeated chunk (a copy gone wrong, a block written twice) would give every one
        of its messages twice, which looks like a clock set back to whoever reads the
        channel. Candidates share time range, length and sizes; only byte-identical
        records are dropped.
        """
        idx = self.index
        groups: dict[tuple[int, int, int, int, str], list[ChunkRef]] = {}
        for chunk in idx.chunks:
            if not chunk.inline:
                key = (chunk.start_ns, chunk.end_ns, chunk.length, chunk.uncompressed_size,
                       chunk.compression)
                groups.setdefault(key, []).append(chunk)
        repeated: set[int] = set()
        for group in groups.values():
            if len(group) < 2:
                continue
            group.sort(key=lambda c: c.offset)
            kept: list[tuple[ChunkRef, bytes]] = []
            for chunk in group:
                raw = _read_at(self.f, chunk.offset, chunk.length)
                twin = next((k for k, data in kept if data == raw), None)
                if twin is None:
                    kept.append((chunk, raw))
                    continue
                repeated.add(chunk.offset)
                counts = twin.counts if twin.counts is not None else chunk.counts
                n = sum(counts.values()) if counts else 0
                self.damage.duplicated += n
                self.damage.add(
                    f"{idx.path}: chunk at byte {chunk.offset} repeats the chunk at byte"
                    f" {twin.offset} byte for byte; its {n} message(s) are read once"
                )
        if repeated:
            idx.chunks = [c for c in idx.chunks if c.offset not in repeated]

    def inspect(self, chunk: ChunkRef) -> None:
        """Decompress a chunk to learn its channels (and definitions inside it)."""
        self.inspected.add(chunk.offset)
        log = self.logs[chunk.log]
        try:
            data = load_chunk(self.f, chunk, self.index)
        except DamagedLogError as err:
            if not self.allow_damaged:
                raise
            self.damage.add(
                str(err),
                key=("chunk", chunk.offset),
                bytes_lost=chunk.length,
                chunks_lost=1,
                messages_lost=self.estimate_chunk(chunk),
                exact=False,
            )
            chunk.counts = {}
            return
        counts: dict[int, int] = {}
        where = f"{self.index.path}: chunk at byte {chunk.offset}"
        try:
            for op, start, end in walk_records(data, where):
                if op == Op.MESSAGE:
                    if end - start < rec.MESSAGE_HEAD.size:
                        raise CorruptChunkError(f"{where}: Message record too short")
                    channel_id = int.from_bytes(data[start : start + 2], "little")
                    counts[channel_id] = counts.get(channel_id, 0) + 1
                elif op == Op.SCHEMA:
                    self.define_schema(rec.parse_schema(data, start, end), log)
                elif op == Op.CHANNEL:
                    self.define_channel(rec.parse_channel(data, start, end), log)
        except (CorruptChunkError, RecordError, _RedefinedError) as err:
            if not self.allow_damaged:
                raise CorruptChunkError(f"{where}: {err}") from err
            self.damage.add(
                f"{where}: {err}",
                key=("chunk", chunk.offset),
                bytes_lost=chunk.length,
                chunks_lost=1,
                messages_lost=self.estimate_chunk(chunk),
                exact=False,
            )
            chunk.counts = {}
            return
        chunk.counts = counts

    def estimate_chunk(self, chunk: ChunkRef) -> int:
        messages = sum(sum(c.counts.values()) for c in self.index.chunks if c.counts)
        size = sum(c.uncompressed_size for c in self.index.chunks if c.counts)
        per_message = size / messages if messages else 100.0
        return round(min(chunk.uncompressed_size, MAX_CHUNK_BYTES) / per_message)


def _choose(table: dict[int, _R], record: _R, local_id: int) -> int | None:
    """The index id for ``record`` (a schema or channel with id ``local_id`` in its log):
    ``local_id`` if free or holding the same record, else an id holding the same record,
    else the first free one (None if all 65535 are taken)."""

    def same(gid: int) -> bool:
        return table[gid] == replace(record, id=gid)

    if local_id not in table or same(local_id):
        return local_id
    found = next((gid for gid in table if same(gid)), None)
    if found is not None:
        return found
    return next((i for i in range(1, 1 << 16) if i not in table), None)


def build_index(path: Path, f: BinaryIO, size: int, allow_damaged: bool) -> LogIndex:
    """Index an opened log (see the module docstring).

    Raises
    ------
    NotMcapError, UnsupportedLogError
        Bad magic bytes or MCAP version.
    TruncatedLogError, CorruptLogError, CorruptChunkError
        If damaged and not ``allow_damaged``.
    """
    return _Builder(path, f, size, allow_damaged).build()
