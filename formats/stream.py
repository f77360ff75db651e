"""Every record of an MCAP file in file order: :func:`read_records`.

The streamed view of a log, as the MCAP spec's conformance tests read it: records in
the order they were written, each Chunk replaced by the records inside it, every CRC
that the file carries checked (chunks, attachments, the data section, the summary).
Nothing is indexed, nothing is decoded beyond the record fields; records of unknown
opcodes are skipped, bytes after a record's known fields (padding) ignored. A file
holding several logs back to back (a logger that appended after a restart) yields each
log's records in turn, from its Header to its Footer.

This is the reader for inspecting a file record by record; reading messages by channel
or time is :class:`formats.LogReader`'s job.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Callable, Iterator
from typing import BinaryIO

from formats import records as rec
from formats.chunks import decompress_chunk, walk_records
from formats.errors import CorruptLogError, NotMcapError, TruncatedLogError
from formats.index import open_log
from formats.records import MAGIC, RECORD_PREFIX, Op, Record, RecordError

__all__ = ["read_records"]

_Parser = Callable[[bytes | memoryview, int, int], Record]

#: Parsers of the records that are not Chunks, by opcode.
_PARSERS: dict[int, _Parser] = {
    Op.HEADER: rec.parse_header,
    Op.FOOTER: rec.parse_footer,
    Op.SCHEMA: rec.parse_schema,
    Op.CHANNEL: rec.parse_channel,
    Op.MESSAGE: rec.parse_message,
    Op.MESSAGE_INDEX: rec.parse_message_index,
    Op.CHUNK_INDEX: rec.parse_chunk_index,
    Op.ATTACHMENT: rec.parse_attachment,
    Op.ATTACHMENT_INDEX: rec.parse_attachment_index,
    Op.STATISTICS: rec.parse_statistics,
    Op.METADATA: lambda b, p, e: rec.MetadataRecord(*rec.parse_metadata(b, p, e)),
    Op.METADATA_INDEX: lambda b, p, e: rec.MetadataIndexRecord(*rec.parse_metadata_index(b, p, e)),
    Op.SUMMARY_OFFSET: rec.parse_summary_offset,
    Op.DATA_END: rec.parse_data_end,
}

#: Records allowed inside a chunk (MCAP spec, "Chunk").
_IN_CHUNK = frozenset({Op.SCHEMA, Op.CHANNEL, Op.MESSAGE})


def read_records(
    path: str | os.PathLike[str], *, validate_crcs: bool = True
) -> Iterator[Record]:
    """Yield every record of the log at ``path`` in file order, chunks expanded.

    Parameters
    ----------
    path : str or os.PathLike
        The log.
    validate_crcs : bool, default True
        Check every non-zero CRC (chunk records, attachments, data section, summary).

    Yields
    ------
    Record
        One of the record classes of :mod:`formats.records` (``HeaderRecord``,
        ``SchemaRecord``, ``MessageRecord``, ..., ``FooterRecord``).

    Raises
    ------
    LogNotFoundError, LogIsDirectoryError, LogUnreadableError, NotMcapError
        If the file cannot be opened as MCAP.
    TruncatedLogError
        If the file ends inside a record or before its Footer and magic.
    CorruptLogError
        If a record is malformed or fails its CRC (the message names the byte offset).
    """
    p, f, size = open_log(path)
    with f:
        yield from _Stream(str(p), f, size, validate_crcs).records()


class _Stream:
    """One pass over a file (one use)."""

    def __init__(self, where: str, f: BinaryIO, size: int, validate_crcs: bool) -> None:
        self.where = where
        self.f = f
        self.size = size
        self.validate = validate_crcs
        self.pos = 0
        self.crc = 0  # running CRC of the data section or of the summary

    def read(self, n: int, what: str) -> bytes:
        data = self.f.read(min(n, self.size - self.pos))  # a length may be any uint64
        if len(data) != n:
            raise TruncatedLogError(
                f"{self.where}: truncated at byte {self.pos + len(data)} of {self.size}:"
                f" the file ends inside {what}"
            )
        self.pos += n
        if self.validate:
            self.crc = zlib.crc32(data, self.crc)
        return data

    def records(self) -> Iterator[Record]:
        while True:
            start = self.pos
            magic = self.f.read(8)
            if magic != MAGIC:
                if start == 0 or magic[:5] == MAGIC[:5]:
                    raise NotMcapError(
                        f"{self.where}: at byte {start}: not an MCAP file (starts with"
                        f" {magic.hex(' ')}, expected {MAGIC.hex(' ')})"
                    )
                raise CorruptLogError(
                    f"{self.where}: corrupt at byte {start}: {self.size - start} bytes after"
                    " the Footer's magic are not another MCAP log"
                )
            self.pos += 8
            self.crc = zlib.crc32(magic) if self.validate else 0
            yield from self.log()
            end = self.f.read(8)
            if len(end) < 8:
                raise TruncatedLogError(
                    f"{self.where}: truncated at byte {self.size} of {self.size}: the file"
                    " ends before the magic bytes after the Footer"
                )
            if end != MAGIC:
                raise CorruptLogError(
                    f"{self.where}: corrupt at byte {self.pos}: the Footer is not followed by"
                    " the magic bytes"
                )
            self.pos += 8
            if self.pos == self.size:
                return

    def log(self) -> Iterator[Record]:
        """The records of one log, Header to Footer (after its leading magic)."""
        after_data_end = False  # the summary CRC covers what follows the Data End record
        while True:
            offset = self.pos
            before = self.crc  # the data section's CRC stops before the Data End record
            op, length = RECORD_PREFIX.unpack(self.read(9, "a record header"))
            if op == Op.FOOTER:
                crc_before = self.crc  # the summary CRC covers the footer's first fields
                content = self.read(length, "the Footer record")
                footer = self.parse(op, content, offset)
                assert isinstance(footer, rec.FooterRecord)
                if self.validate and footer.summary_crc and after_data_end:
                    actual = zlib.crc32(content[:16], crc_before)
                    if actual != footer.summary_crc:
                        raise CorruptLogError(
                            f"{self.where}: corrupt at byte {offset}: summary CRC"
                            f" {actual:#010x} != {footer.summary_crc:#010x}"
                        )
                yield footer
                return
            if op == Op.DATA_END:
                data_crc = before
                content = self.read(length, "the Data End record")
                end = self.parse(op, content, offset)
                assert isinstance(end, rec.DataEndRecord)
                if self.validate and end.data_section_crc and data_crc != end.data_section_crc:
                    raise CorruptLogError(
                        f"{self.where}: corrupt at byte {offset}: data section CRC"
                        f" {data_crc:#010x} != {end.data_section_crc:#010x}"
                    )
                self.crc = 0
                after_data_end = True
                yield end
                continue
            content = self.read(length, f"a record of {length} bytes")
            if op == Op.CHUNK:
                yield from self.chunk(content, offset)
            elif op in _PARSERS:
                yield self.parse(op, content, offset)

    def parse(self, op: int, content: bytes | memoryview, offset: int) -> Record:
        try:
            record = _PARSERS[op](content, 0, len(content))
        except RecordError as err:
            raise CorruptLogError(
                f"{self.where}: corrupt at byte {offset}: malformed {Op(op).name} record: {err}"
            ) from err
        if (
            self.validate
            and isinstance(record, rec.AttachmentRecord)
            and not rec.attachment_crc_ok(content, 0, len(content))
        ):
            raise CorruptLogError(
                f"{self.where}: corrupt at byte {offset}: attachment {record.name!r}"
                " fails its CRC"
            )
        return record

    def chunk(self, content: bytes, offset: int) -> Iterator[Record]:
        where = f"{self.where}: chunk at byte {offset}"
        try:
            hdr = rec.parse_chunk_header(content, 0, len(content))
        except RecordError as err:
            raise CorruptLogError(f"{where}: malformed Chunk record: {err}") from err
        if not self.validate:
            hdr = rec.ChunkHeader(
                hdr.start_ns, hdr.end_ns, hdr.uncompressed_size, 0, hdr.compression,
                hdr.records_offset, hdr.records_size,
            )
        data = decompress_chunk(content, hdr, where)
        for op, start, end in walk_records(data, where):
            if op in _IN_CHUNK:
                yield self.parse(op, memoryview(data)[start:end], offset)
