"""The MCAP container writer: chunks, message indexes, statistics and summary.

:class:`McapSink` writes the records that the MCAP spec's "indexed" layout needs::

    Magic Header Schema* Channel* [Chunk MessageIndex]* Metadata* DataEnd
    [Schema* Channel* Statistics ChunkIndex* MetadataIndex* SummaryOffset*] Footer Magic

Schemas, channels and metadata are written outside chunks, as they are added, so a
reader that scans a damaged file finds them without decompressing anything; they are
repeated in the summary. Each channel has its own open chunk: a chunk holds messages of
one channel only, which lets a reader skip chunks by channel from the chunk index and
decode a chunk with one structured dtype. Memory stays bounded by
``channels x chunk_size``: chunks are compressed (on two threads, overlapping the
encoding) and written (on one more, in the order they were closed) as soon as they
fill up.
"""

from __future__ import annotations

import struct
import threading
import zlib
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import BinaryIO, Literal

import numpy as np
import zstandard
from numpy.typing import NDArray

from formats import records as rec
from formats.records import ChunkIndexRecord, Op, StatisticsRecord

__all__ = ["Compression", "McapSink"]

Compression = Literal["zstd", "none"]

#: zstd level: 1 compresses our records nearly as well as 3 at twice the speed.
ZSTD_LEVEL = 1
#: Chunks compressed or being written at once (bounds memory when the disk is slow).
#: Compression runs on two threads, writing on one, in the order chunks were closed.
MAX_PENDING = 4
#: Log time one chunk may span [ns]. Each channel fills its own chunks; without a limit
#: a 10 Hz channel's 1 MiB chunk would span 10-20 minutes, all of it lost when the file
#: is cut before the chunk is written. 30 s costs ~1 % in size on a simulated shift.
CHUNK_SPAN_NS = 30 * 1_000_000_000
_U64_MAX = (1 << 64) - 1
#: One zstd compression context per compressor thread.
_local = threading.local()
#: Record prefix and the fixed part of a Message record, packed at once.
_MESSAGE_START = struct.Struct("<BQHIQQ")


@dataclass
class _OpenChunk:
    """A channel's chunk being filled."""

    buf: bytearray = field(default_factory=bytearray)
    times: list[NDArray[np.uint64]] = field(default_factory=list)
    offsets: list[NDArray[np.uint64]] = field(default_factory=list)
    single_times: list[int] = field(default_factory=list)
    single_offsets: list[int] = field(default_factory=list)
    start_ns: int = _U64_MAX
    end_ns: int = 0
    count: int = 0

    def take_singles(self) -> None:
        if self.single_times:
            self.times.append(np.array(self.single_times, dtype=np.uint64))
            self.offsets.append(np.array(self.single_offsets, dtype=np.uint64))
            self.single_times = []
            self.single_offsets = []


class McapSink:
    """Writes one MCAP file to a binary stream.

    Parameters
    ----------
    stream : binary file
        Open for writing, positioned at 0. Written by a background thread until
        :meth:`finish` or :meth:`abort` returns.
    chunk_size : int
        Uncompressed bytes after which a channel's chunk is closed.
    chunk_span_ns : int
        Log time a chunk may span: a slow channel's chunk is closed after it even when it
        is small, so a log cut short (power loss) loses at most this much of any channel.
    compression : {"zstd", "none"}
        Chunk compression.
    profile : str
        MCAP profile (``"ros2"``).
    library : str
        Writer identification for the Header record.
    """

    def __init__(
        self,
        stream: BinaryIO,
        *,
        chunk_size: int,
        compression: Compression,
        profile: str,
        library: str,
        chunk_span_ns: int = CHUNK_SPAN_NS,
    ) -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._chunk_span_ns = chunk_span_ns
        self._compression = compression
        self._stats = StatisticsRecord()
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._open: dict[int, _OpenChunk] = {}
        self._chunk_indexes: list[ChunkIndexRecord] = []
        self._metadata_indexes: list[tuple[int, int, str]] = []
        self._attachment_indexes: list[rec.AttachmentIndexRecord] = []
        # One thread writes (in submission order); two compress chunks in parallel.
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-writer")
        self._compressors = ThreadPoolExecutor(max_workers=2, thread_name_prefix="mcap-zstd")
        self._pending: deque[Future[None]] = deque()
        self._pos = 0  # file position, maintained by the worker
        self._submit(self._write, rec.MAGIC + rec.header_record(profile, library))

    # --- worker side -------------------------------------------------------------------

    def _write(self, data: bytes | bytearray | memoryview) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def _submit(self, fn: Callable[..., None], *args: object) -> None:
        while self._pending and (self._pending[0].done() or len(self._pending) >= MAX_PENDING):
            self._pending.popleft().result()
        self._pending.append(self._pool.submit(fn, *args))

    def _compress(self, data: bytearray) -> tuple[int, bytes | bytearray, str]:
        """CRC and compressed bytes of a chunk's records (on a compressor thread)."""
        crc = zlib.crc32(data)
        if self._compression == "zstd":
            cctx: zstandard.ZstdCompressor | None = getattr(_local, "cctx", None)
            if cctx is None:
                cctx = _local.cctx = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
            return crc, cctx.compress(data), "zstd"
        return crc, data, ""

    def _write_chunk(
        self,
        channel_id: int,
        data: bytearray,
        compressing: Future[tuple[int, bytes | bytearray, str]],
        index: tuple[NDArray[np.uint64], NDArray[np.uint64]],
        span: tuple[int, int],
    ) -> None:
        """Write a chunk and its message index (on the writer thread, in order)."""
        times, offsets = index
        start_ns, end_ns = span
        crc, compressed, name = compressing.result()
        chunk_offset = self._pos
        self._write(
            rec.chunk_record_head(
                start_ns,
                end_ns,
                uncompressed_size=len(data),
                crc=crc,
                compression=name,
                size=len(compressed),
            )
        )
        self._write(compressed)
        chunk_length = self._pos - chunk_offset
        if len(times) > 1 and bool((times[1:] < times[:-1]).any()):
            order = np.argsort(times, kind="stable")
            times, offsets = times[order], offsets[order]
        entries = np.empty((len(times), 2), dtype="<u8")
        entries[:, 0] = times
        entries[:, 1] = offsets
        index_offset = self._pos
        self._write(rec.message_index_head(channel_id, len(times)))
        self._write(entries.tobytes())
        self._chunk_indexes.append(
            ChunkIndexRecord(
                start_ns=start_ns,
                end_ns=end_ns,
                chunk_offset=chunk_offset,
                chunk_length=chunk_length,
                message_index_offsets={channel_id: index_offset},
                message_index_length=self._pos - index_offset,
                compression=name,
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )

    def _write_metadata(self, data: bytes, name: str) -> None:
        offset = self._pos
        self._write(data)
        self._metadata_indexes.append((offset, len(data), name))

    # --- caller side ---------------------------------------------------------------------

    def add_schema(self, schema_id: int, name: str, encoding: str, data: bytes) -> None:
        """Write a Schema record (ids are chosen by the caller, from 1)."""
        record = rec.schema_record(schema_id, name, encoding, data)
        self._schemas.append(record)
        self._stats.schema_count += 1
        self._submit(self._write, record)

    def add_channel(
        self,
        channel_id: int,
        schema_id: int,
        topic: str,
        encoding: str,
        metadata: Mapping[str, str],
    ) -> None:
        """Write a Channel record."""
        record = rec.channel_record(channel_id, schema_id, topic, encoding, metadata)
        self._channels.append(record)
        self._stats.channel_count += 1
        self._stats.channel_message_counts.setdefault(channel_id, 0)
        self._submit(self._write, record)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record."""
        self.add_metadata_record(rec.metadata_record(name, data), name)

    def add_metadata_record(self, record: bytes, name: str) -> None:
        """Write a whole Metadata record as given (a copy, byte for byte), indexed."""
        self._stats.metadata_count += 1
        self._submit(self._write_metadata, record, name)

    def add_attachment_record(self, record: bytes, entry: rec.AttachmentRecord) -> None:
        """Write a whole Attachment record as given (a copy, byte for byte), indexed.

        ``entry`` holds its parsed fields (for the Attachment Index record).
        """
        self._stats.attachment_count += 1
        self._submit(self._write_attachment, record, entry)

    def _write_attachment(self, data: bytes, entry: rec.AttachmentRecord) -> None:
        offset = self._pos
        self._write(data)
        self._attachment_indexes.append(
            rec.AttachmentIndexRecord(
                offset,
                len(data),
                entry.log_time,
                entry.create_time,
                len(entry.data),
                entry.name,
                entry.media_type,
            )
        )

    def _chunk(self, channel_id: int) -> _OpenChunk:
        chunk = self._open.get(channel_id)
        if chunk is None:
            chunk = self._open[channel_id] = _OpenChunk()
        return chunk

    def _count(self, channel_id: int, n: int, start_ns: int, end_ns: int) -> None:
        stats = self._stats
        if stats.message_count == 0:
            stats.start_ns, stats.end_ns = start_ns, end_ns
        else:
            stats.start_ns = min(stats.start_ns, start_ns)
            stats.end_ns = max(stats.end_ns, end_ns)
        stats.message_count += n
        stats.channel_message_counts[channel_id] = (
            stats.channel_message_counts.get(channel_id, 0) + n
        )

    def add_message(
        self, channel_id: int, log_time_ns: int, publish_time_ns: int, sequence: int, data: bytes
    ) -> None:
        """Add one Message record to the channel's chunk."""
        chunk = self._open.get(channel_id)
        if chunk is not None and chunk.count and (
                log_time_ns - chunk.start_ns >= self._chunk_span_ns):
            self._close_chunk(channel_id)
            chunk = None
        if chunk is None:
            chunk = self._open[channel_id] = _OpenChunk()
        buf = chunk.buf
        chunk.single_times.append(log_time_ns)
        chunk.single_offsets.append(len(buf))
        buf += _MESSAGE_START.pack(
            Op.MESSAGE,
            rec.MESSAGE_HEAD.size + len(data),
            channel_id,
            sequence,
            log_time_ns,
            publish_time_ns,
        )
        buf += data
        chunk.count += 1
        chunk.start_ns = min(chunk.start_ns, log_time_ns)
        chunk.end_ns = max(chunk.end_ns, log_time_ns)
        self._count(channel_id, 1, log_time_ns, log_time_ns)
        if len(buf) >= self._chunk_size:
            self._close_chunk(channel_id)

    def add_records(
        self,
        channel_id: int,
        records: NDArray[np.uint8],
        log_time_ns: NDArray[np.int64],
        itemsize: int,
    ) -> None:
        """Add ``n`` equally long Message records of one channel (already encoded).

        Parameters
        ----------
        channel_id : int
            Their channel.
        records : numpy.ndarray of uint8, shape (n * itemsize,)
            The records, back to back.
        log_time_ns : numpy.ndarray of int64, shape (n,)
            Their log times.
        itemsize : int
            Size of one record.
        """
        n = len(log_time_ns)
        times = log_time_ns.astype(np.uint64)
        i = 0
        while i < n:
            chunk = self._chunk(channel_id)
            room = (self._chunk_size - len(chunk.buf)) // itemsize
            j = min(n, i + max(room, 1))
            start = chunk.start_ns if chunk.count else int(times[i])
            late = np.flatnonzero(times[i:j] >= np.uint64(start + self._chunk_span_ns))
            if late.size:
                if late[0] == 0:          # the open chunk spans its time already
                    self._close_chunk(channel_id)
                    continue
                j = i + int(late[0])
            chunk.take_singles()
            base = len(chunk.buf)
            chunk.buf += records[i * itemsize : j * itemsize].data
            chunk.offsets.append(
                np.arange(j - i, dtype=np.uint64) * np.uint64(itemsize) + np.uint64(base)
            )
            block = times[i:j]
            chunk.times.append(block)
            lo, hi = int(block.min()), int(block.max())
            chunk.count += j - i
            chunk.start_ns = min(chunk.start_ns, lo)
            chunk.end_ns = max(chunk.end_ns, hi)
            self._count(channel_id, j - i, lo, hi)
            if len(chunk.buf) >= self._chunk_size:
                self._close_chunk(channel_id)
            i = j

    def _close_chunk(self, channel_id: int) -> None:
        chunk = self._open.pop(channel_id, None)
        if chunk is None or chunk.count == 0:
            return
        chunk.take_singles()
        times = np.concatenate(chunk.times)
        offsets = np.concatenate(chunk.offsets)
        self._stats.chunk_count += 1
        compressing = self._compressors.submit(self._compress, chunk.buf)
        self._submit(
            self._write_chunk,
            channel_id,
            chunk.buf,
            compressing,
            (times, offsets),
            (chunk.start_ns, chunk.end_ns),
        )

    def finish(self) -> None:
        """Close every chunk, write the summary and footer, and wait for the worker."""
        for channel_id in list(self._open):
            self._close_chunk(channel_id)
        self._submit(self._write_summary)
        while self._pending:
            self._pending.popleft().result()
        self._pool.shutdown(wait=True)
        self._compressors.shutdown(wait=True)

    def abort(self) -> None:
        """Stop writing (the caller discards the file)."""
        self._compressors.shutdown(wait=False, cancel_futures=True)
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._compressors.shutdown(wait=True)
        self._pending.clear()

    def _write_summary(self) -> None:
        self._write(rec.data_end_record(0))
        summary_start = self._pos
        parts: list[bytes] = []
        offsets: list[bytes] = []
        position = summary_start

        def group(op: Op, records: list[bytes]) -> None:
            nonlocal position
            if not records:
                return
            data = b"".join(records)
            parts.append(data)
            offsets.append(rec.summary_offset_record(op, position, len(data)))
            position += len(data)

        group(Op.SCHEMA, self._schemas)
        group(Op.CHANNEL, self._channels)
        group(Op.STATISTICS, [rec.statistics_record(self._stats)])
        group(Op.CHUNK_INDEX, [rec.chunk_index_record(c) for c in self._chunk_indexes])
        group(
            Op.ATTACHMENT_INDEX,
            [rec.attachment_index_record(a) for a in self._attachment_indexes],
        )
        group(
            Op.METADATA_INDEX,
            [rec.metadata_index_record(o, n, name) for o, n, name in self._metadata_indexes],
        )
        summary_offset_start = position
        summary = b"".join(parts) + b"".join(offsets)
        footer_head = struct.pack(
            "<BQQQ", Op.FOOTER, rec.FOOTER.size, summary_start, summary_offset_start
        )
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(summary)
        self._write(footer_head + struct.pack("<I", crc) + rec.MAGIC)
