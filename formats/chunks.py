"""Reading one chunk: decompress, CRC-check, and iterate the records inside.

:func:`load_chunk` checks that the record is where the index says, decompresses it
(zstd, lz4 if installed, or none) with the declared size as an upper bound, and
compares the CRC; :func:`walk_records` iterates back-to-back records, bounds-checked.
"""

from __future__ import annotations

import threading
import zlib
from collections.abc import Iterator
from typing import TYPE_CHECKING, BinaryIO

import zstandard

from formats import records as rec
from formats.errors import CorruptChunkError, UnsupportedLogError
from formats.records import RECORD_PREFIX, Op, RecordError

if TYPE_CHECKING:
    from formats.index import ChunkRef, LogIndex

__all__ = ["MAX_CHUNK_BYTES", "decompress_chunk", "load_chunk", "walk_records"]

#: Largest uncompressed chunk accepted (a guard against garbage sizes).
MAX_CHUNK_BYTES = 1 << 30

#: One zstd decompression context per thread (creating one costs more than a chunk).
_local = threading.local()


def _zstd() -> zstandard.ZstdDecompressor:
    dctx: zstandard.ZstdDecompressor | None = getattr(_local, "zstd", None)
    if dctx is None:
        dctx = _local.zstd = zstandard.ZstdDecompressor()
    return dctx


def load_chunk(f: BinaryIO, chunk: ChunkRef, index: LogIndex) -> bytes:
    """Read a chunk's records: decompressed and CRC-checked (or inline records as is).

    Raises
    ------
    CorruptChunkError
        If the record is not where the index says, does not decompress, or fails its
        CRC.
    UnsupportedLogError
        If the compression is lz4 and the ``lz4`` package is missing.
    """
    where = f"{index.path}: chunk at byte {chunk.offset}"
    f.seek(chunk.offset)
    raw = f.read(chunk.length)
    if len(raw) != chunk.length:
        raise CorruptChunkError(f"{where}: only {len(raw)} of its {chunk.length} bytes exist")
    if chunk.inline:
        return raw
    try:
        if len(raw) < RECORD_PREFIX.size:
            raise RecordError(f"{len(raw)} bytes cannot hold a Chunk record")
        op, length = RECORD_PREFIX.unpack_from(raw, 0)
        if op != Op.CHUNK or 9 + length != chunk.length:
            raise RecordError(
                f"expected a Chunk record of {chunk.length} bytes, found opcode"
                f" {op:#04x} of {9 + length}"
            )
        hdr = rec.parse_chunk_header(raw, 9, chunk.length)
    except RecordError as err:
        raise CorruptChunkError(f"{where}: {err}") from err
    return decompress_chunk(raw, hdr, where)


def decompress_chunk(raw: bytes | memoryview, hdr: rec.ChunkHeader, where: str) -> bytes:
    """The records of a Chunk record: decompressed and CRC-checked.

    ``hdr`` is the chunk's header parsed from ``raw`` (its offsets index ``raw``).

    Raises
    ------
    CorruptChunkError, UnsupportedLogError
        As :func:`load_chunk`.
    """
    compressed = memoryview(raw)[hdr.records_offset : hdr.records_offset + hdr.records_size]
    usize = hdr.uncompressed_size
    if usize > MAX_CHUNK_BYTES:
        raise CorruptChunkError(
            f"{where}: declares {usize} uncompressed bytes (limit {MAX_CHUNK_BYTES})"
        )
    data: bytes
    if hdr.compression == "":
        data = bytes(compressed)
    elif hdr.compression == "zstd":
        try:
            declared = zstandard.frame_content_size(compressed)
            if declared not in (-1, usize):
                raise CorruptChunkError(
                    f"{where}: zstd frame holds {declared} bytes, the chunk declares {usize}"
                )
            data = _zstd().decompress(compressed, max_output_size=usize)
        except zstandard.ZstdError as err:
            raise CorruptChunkError(f"{where}: zstd data does not decompress: {err}") from err
    elif hdr.compression == "lz4":
        try:
            import lz4.frame  # type: ignore[import-not-found]
        except ImportError as err:
            raise UnsupportedLogError(f"{where}: lz4 chunks need the lz4 package") from err
        try:
            data = lz4.frame.decompress(bytes(compressed))
        except (RuntimeError, ValueError) as err:  # what lz4 raises on bad data
            raise CorruptChunkError(f"{where}: lz4 data does not decompress: {err}") from err
    else:
        raise CorruptChunkError(f"{where}: unknown compression {hdr.compression!r}")
    if len(data) != usize:
        raise CorruptChunkError(f"{where}: decompressed to {len(data)} bytes, expected {usize}")
    if hdr.uncompressed_crc:
        actual = zlib.crc32(data)
        if actual != hdr.uncompressed_crc:
            raise CorruptChunkError(
                f"{where}: CRC mismatch (computed {actual:#010x}, stored"
                f" {hdr.uncompressed_crc:#010x})"
            )
    return data


def walk_records(data: bytes | memoryview, where: str) -> Iterator[tuple[int, int, int]]:
    """Iterate ``(opcode, content start, content end)`` over back-to-back records.

    Raises
    ------
    CorruptChunkError
        If a record runs past the end of ``data``.
    """
    n = len(data)
    pos = 0
    unpack = RECORD_PREFIX.unpack_from
    while pos < n:
        if pos + 9 > n:
            raise CorruptChunkError(f"{where}: a record header is cut at byte {pos} of {n}")
        op, length = unpack(data, pos)
        start = pos + 9
        end = start + length
        if end > n:
            raise CorruptChunkError(
                f"{where}: record at byte {pos} runs {end - n} bytes past the end"
            )
        yield op, start, end
        pos = end
