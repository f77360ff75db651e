"""``LogReader``: read ROS 2 MCAP logs, generically or as NumPy columns.

Two decoding paths give identical results:

* the generic path decodes each message with the channel's own schema
  (:mod:`formats.cdr`), for any ``ros2msg`` type -- about a microsecond or two per message;
* the fast path (:mod:`formats.columnar`) decodes a whole chunk of one channel at once
  with a structured NumPy dtype when its messages share one byte layout, and falls back
  to the generic path, chunk by chunk, when they do not (strings of varying length,
  sequences).

Messages come in log-time order; messages with equal log times in file order.
Time filters are half-open: ``start_ns <= log_time_ns < end_ns``.
"""

from __future__ import annotations

import heapq
import os
import threading
from collections.abc import Generator, Iterable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO, NamedTuple

import numpy as np
from numpy.typing import NDArray

from formats.cdr import Codec, codec_for
from formats.chunks import load_chunk, walk_records
from formats.columnar import Leaf, columns_from_messages, decode_records, leaves
from formats.columns import Columns
from formats.damage import DamageReport, DamageTracker
from formats.errors import (
    ChannelNotFoundError,
    CorruptChunkError,
    DamagedLogError,
    FieldMissingError,
    MessageDecodeError,
    MsgDefError,
    SchemaMismatchError,
    UnknownMessageTypeError,
    UnsupportedLogError,
)
from formats.index import ChunkRef, LogIndex, build_index, open_log
from formats.msgdefs import default_registry
from formats.records import MESSAGE_HEAD, ChannelRecord, Op, SchemaRecord
from formats.rows import I64_MAX, RowBlock, batches, fill, ordered

__all__ = ["DEFAULT_BATCH_NS", "ChannelInfo", "LogReader", "RawMessage"]

#: Default time span of the batches of :meth:`LogReader.iter_columns` (60 s).
DEFAULT_BATCH_NS = 60_000_000_000
#: Chunks decompressed ahead of the one being decoded (on worker threads).
_PREFETCH = 3
_unpack_head = MESSAGE_HEAD.unpack_from


class _SharedPool:
    """The decompression workers, shared by every read of the process.

    Started on first use and kept: a pool per read cost thread starts and, per thread, a
    new zstd context (:mod:`formats.chunks`) -- several per cent of reading a minute of
    log. ``concurrent.futures`` joins the idle workers at exit.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pool: ThreadPoolExecutor | None = None
        # a forked child has the pool object but not its threads
        os.register_at_fork(after_in_child=self._forget)

    def get(self) -> ThreadPoolExecutor:
        with self._lock:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="mcap-reader")
            return self._pool

    def _forget(self) -> None:
        self._lock = threading.Lock()
        self._pool = None


_prefetch = _SharedPool()


class ChannelInfo(NamedTuple):
    """A topic of the log.

    Attributes
    ----------
    topic : str
        E.g. ``"/imu/arm_left"``.
    msgtype : str
        The schema name, e.g. ``"sensor_msgs/msg/Imu"``.
    schema_text : str
        The ``ros2msg`` schema (definition and dependencies).
    message_count : int
        Number of messages (from the statistics, or counted when scanning).
    frame_id : str or None
        The ``frame_id`` channel metadata written by :class:`~formats.LogWriter`, or
        None if the channel has none.
    """

    topic: str
    msgtype: str
    schema_text: str
    message_count: int
    frame_id: str | None


class RawMessage(NamedTuple):
    """A message as stored in the log (see :meth:`LogReader.raw_messages`).

    Attributes
    ----------
    topic : str
        Its channel's topic.
    channel_id : int
        Its channel's id (the key of :attr:`LogReader.channel_records`).
    sequence : int
        The publisher's sequence number (0 if it wrote none).
    log_time_ns, publish_time_ns : int
        Log and publish time [ns].
    data : bytes
        The payload, in the channel's message encoding.
    """

    topic: str
    channel_id: int
    sequence: int
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class _Topic:
    info: ChannelInfo
    ids: tuple[int, ...]
    channel: ChannelRecord


class LogReader:
    """Read a ROS 2 MCAP log.

    Parameters
    ----------
    path : str or os.PathLike
        The log.
    allow_damaged : bool, default False
        Read what is intact of a damaged log (truncated, corrupt chunks or summary)
        instead of raising; :attr:`damage` then says what was lost.
    prefetch : bool, default False
        Decompress up to three chunks ahead on two worker threads (shared by every
        reader of the process). Shortens a read in wall time when another core is idle;
        costs more CPU in all (the hand-offs: about 6 % of estimating a 2-minute log),
        so reading in the calling thread is the default.

    Raises
    ------
    LogNotFoundError, LogIsDirectoryError, LogUnreadableError
        If the file is missing, a directory or unreadable.
    NotMcapError
        If the file is empty or not MCAP.
    TruncatedLogError, CorruptLogError
        If the log is damaged and ``allow_damaged`` is False.

    Notes
    -----
    Opening reads the summary (or scans a log that has none). The file is opened again
    by each read, so a reader needs no closing; it is a context manager all the same.
    Corrupt chunks are found when they are read: with ``allow_damaged=True`` they are
    skipped and added to :attr:`damage`; :meth:`verify` reads every chunk up front.
    """

    def __init__(self, path: str | os.PathLike[str], *, allow_damaged: bool = False,
                 prefetch: bool = False) -> None:
        p, f, size = open_log(path)
        try:
            self._index: LogIndex = build_index(p, f, size, allow_damaged)
        finally:
            f.close()
        self._path = p
        self._allow_damaged = allow_damaged
        self._prefetch = prefetch
        tracker = self._index.damage
        self._damage: DamageTracker = (
            tracker if tracker is not None else DamageTracker(str(p), size)
        )
        self._codecs: dict[int, Codec] = {}
        self._topics = self._group_topics()

    # --- properties ----------------------------------------------------------------------

    @property
    def path(self) -> Path:
        """The log's path."""
        return self._path

    @property
    def channels(self) -> dict[str, ChannelInfo]:
        """Topic -> :class:`ChannelInfo`, sorted by topic."""
        return {topic: t.info for topic, t in sorted(self._topics.items())}

    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records: name -> ``{key: value}`` (the last record of a name wins)."""
        return {k: dict(v) for k, v in self._index.metadata.items()}

    @property
    def schema_records(self) -> dict[int, SchemaRecord]:
        """The Schema records by id, as the log defines them."""
        return dict(sorted(self._index.schemas.items()))

    @property
    def channel_records(self) -> dict[int, ChannelRecord]:
        """The Channel records by id, as the log defines them (several may share a topic)."""
        return dict(sorted(self._index.channels.items()))

    @property
    def message_counts(self) -> dict[int, int]:
        """Channel id -> number of messages (from the statistics, or counted)."""
        return {cid: self._index.counts.get(cid, 0) for cid in sorted(self._index.channels)}

    @property
    def time_range(self) -> tuple[int, int]:
        """``(first, last)`` log time [ns]; ``(0, 0)`` for a log without messages."""
        return self._index.time_range

    @property
    def profile(self) -> str:
        """The MCAP profile (``"ros2"`` for our logs)."""
        return self._index.profile

    @property
    def damage(self) -> DamageReport | None:
        """What was found lost so far (None if nothing); grows as chunks are read."""
        return self._damage.report()

    def __enter__(self) -> LogReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Nothing to release (each read opens the file); kept for symmetry."""

    def __repr__(self) -> str:
        return f"LogReader({str(self._path)!r}, topics={len(self._topics)})"

    # --- topics, schemas, fields ------------------------------------------------------------

    def _group_topics(self) -> dict[str, _Topic]:
        idx = self._index
        by_topic: dict[str, list[ChannelRecord]] = {}
        for channel in sorted(idx.channels.values(), key=lambda c: c.id):
            by_topic.setdefault(channel.topic, []).append(channel)
        out: dict[str, _Topic] = {}
        for topic, chans in by_topic.items():
            first = chans[0]
            schema = idx.schemas.get(first.schema_id)
            name = schema.name if schema is not None else ""
            text = schema.data.decode("utf-8", "replace") if schema is not None else ""
            count = sum(idx.counts.get(c.id, 0) for c in chans)
            info = ChannelInfo(topic, name, text, count, first.metadata.get("frame_id"))
            out[topic] = _Topic(info, tuple(c.id for c in chans), first)
        return out

    def _topic(self, topic: str) -> _Topic:
        found = self._topics.get(topic)
        if found is None:
            known = ", ".join(sorted(self._topics)) or "none"
            raise ChannelNotFoundError(f"{self._path}: no channel {topic!r}; channels: {known}")
        return found

    def _codec(self, channel: ChannelRecord) -> Codec:
        codec = self._codecs.get(channel.id)
        if codec is not None:
            return codec
        where = f"{self._path}: channel {channel.topic!r}"
        if channel.message_encoding != "cdr":
            raise UnsupportedLogError(
                f"{where}: message encoding {channel.message_encoding!r} is not supported"
                " (expected 'cdr')"
            )
        schema = self._index.schemas.get(channel.schema_id)
        if schema is None:
            raise SchemaMismatchError(f"{where}: its schema (id {channel.schema_id}) is missing")
        if schema.encoding != "ros2msg":
            raise UnsupportedLogError(
                f"{where}: schema encoding {schema.encoding!r} is not supported"
                " (expected 'ros2msg')"
            )
        try:
            codec = codec_for(schema.name, schema.data.decode("utf-8"))
        except UnicodeDecodeError as err:
            raise MsgDefError(f"{where}: schema {schema.name!r} is not UTF-8") from err
        except (MsgDefError, UnknownMessageTypeError) as err:
            raise MsgDefError(f"{where}: schema {schema.name!r} does not parse: {err}") from err
        self._codecs[channel.id] = codec
        return codec

    def _check_type(self, t: _Topic, codec: Codec, msgtype: str | None) -> None:
        if msgtype is None:
            return
        registry = default_registry()
        try:
            expected = registry.check(msgtype).name
        except (MsgDefError, UnknownMessageTypeError) as err:
            raise SchemaMismatchError(f"{self._path}: expected type {msgtype!r}: {err}") from err
        if codec.name != expected or not codec.registry.same_definition(
            codec.name, registry, expected
        ):
            what = "a different definition of it" if codec.name == expected else codec.name
            raise SchemaMismatchError(
                f"{self._path}: channel {t.info.topic!r} holds {what}, expected {expected}"
            )

    def _wanted(
        self, t: _Topic, all_leaves: tuple[Leaf, ...], fields: Sequence[str] | None
    ) -> list[Leaf]:
        if fields is None:
            return list(all_leaves)
        if isinstance(fields, str):
            fields = [fields]
        names: set[str] = set()
        for name in fields:
            if name == "log_time_ns":
                continue
            matched = [
                leaf.name
                for leaf in all_leaves
                if leaf.name == name or leaf.name.startswith(name + ".")
            ]
            if not matched:
                available = ", ".join(leaf.name for leaf in all_leaves)
                raise FieldMissingError(
                    f"{self._path}: field {name!r} does not exist in topic {t.info.topic!r}"
                    f" of type {t.info.msgtype}; fields: {available}"
                )
            names.update(matched)
        return [leaf for leaf in all_leaves if leaf.name in names]

    def _topic_ids(self, topics: str | Iterable[str] | None) -> dict[int, str]:
        if topics is None:
            return {cid: topic for topic, t in self._topics.items() for cid in t.ids}
        if isinstance(topics, str):
            topics = [topics]
        return {cid: topic for topic in topics for cid in self._topic(topic).ids}

    # --- chunks -------------------------------------------------------------------------

    def _chunks(
        self, ids: Iterable[int], start_ns: int | None, end_ns: int | None
    ) -> list[ChunkRef]:
        wanted = set(ids)
        chunks = [
            c for c in self._index.chunks if c.may_hold(wanted) and c.overlaps(start_ns, end_ns)
        ]
        chunks.sort(key=lambda c: (c.start_ns, c.offset))
        return chunks

    def _lost(self, chunk: ChunkRef, err: DamagedLogError) -> None:
        counts = chunk.counts
        if counts is None and chunk.message_index_offsets:
            counts = self._index_counts(chunk)
        exact = counts is not None
        lost = sum(counts.values()) if counts else 0
        self._damage.add(
            str(err),
            key=("chunk", chunk.offset),
            bytes_lost=chunk.length,
            chunks_lost=1,
            messages_lost=lost,
            exact=exact,
        )

    def _index_counts(self, chunk: ChunkRef, f: BinaryIO | None = None) -> dict[int, int] | None:
        """Messages per channel in a chunk, from its message index records (or None)."""
        if f is None:
            with self._path.open("rb") as g:
                return self._index_counts(chunk, g)
        counts: dict[int, int] = {}
        for cid, offset in chunk.message_index_offsets.items():
            f.seek(offset)
            head = f.read(15)
            if len(head) < 15 or head[0] != Op.MESSAGE_INDEX:
                return None
            if int.from_bytes(head[9:11], "little") != chunk.local_id(cid):
                return None
            counts[cid] = int.from_bytes(head[11:15], "little") // 16
        return counts

    def _loaded(
        self, chunks: Sequence[ChunkRef]
    ) -> Generator[tuple[ChunkRef, bytes | None], None, None]:
        """Yield each chunk's records (None if damaged and skipped), decompressing ahead
        on the worker threads if the reader prefetches."""
        if not chunks:
            return
        index = self._index
        with self._path.open("rb") as f:
            if len(chunks) == 1 or not self._prefetch:
                for chunk in chunks:
                    yield chunk, self._load_one(f, chunk)
                return
            pool = _prefetch.get()
            pending: list[Future[bytes]] = []
            try:
                # Each worker reads with its own file handle: seek + read are not atomic.
                def job(chunk: ChunkRef) -> bytes:
                    with self._path.open("rb") as g:
                        return load_chunk(g, chunk, index)

                nxt = 0
                for chunk in chunks:
                    while nxt < len(chunks) and len(pending) < _PREFETCH:
                        pending.append(pool.submit(job, chunks[nxt]))
                        nxt += 1
                    future = pending.pop(0)
                    try:
                        data: bytes | None = future.result()
                    except DamagedLogError as err:
                        if not self._allow_damaged:
                            raise
                        self._lost(chunk, err)
                        data = None
                    yield chunk, data
            finally:  # a read left early: its prefetches are not wanted
                for future in pending:
                    future.cancel()
                for future in pending:
                    if not future.cancelled():
                        future.exception()  # wait: no worker reads after we return

    def _load_one(self, f: BinaryIO, chunk: ChunkRef) -> bytes | None:
        try:
            return load_chunk(f, chunk, self._index)
        except DamagedLogError as err:
            if not self._allow_damaged:
                raise
            self._lost(chunk, err)
            return None

    def _chunk_messages(
        self,
        chunk: ChunkRef,
        data: bytes,
        ids: set[int] | dict[int, str],
        start_ns: int | None,
        end_ns: int | None,
    ) -> list[tuple[int, int, int, memoryview]] | None:
        """``(log_time, record offset, channel id, payload)`` of wanted messages, sorted."""
        where = f"{self._path}: chunk at byte {chunk.offset}"
        mv = memoryview(data)
        out: list[tuple[int, int, int, memoryview]] = []
        lo = start_ns if start_ns is not None else -1
        hi = end_ns if end_ns is not None else 1 << 64
        id_map = chunk.id_map
        try:
            for op, start, end in walk_records(data, where):
                if op != Op.MESSAGE:
                    continue
                if end - start < MESSAGE_HEAD.size:
                    raise CorruptChunkError(f"{where}: Message record at {start - 9} too short")
                channel_id, _seq, log_time, _pub = _unpack_head(data, start)
                if id_map is not None:  # a log appended to another, numbered otherwise
                    channel_id = id_map.get(channel_id, -1)
                if channel_id in ids and lo <= log_time < hi:
                    out.append(
                        (log_time, start - 9, channel_id, mv[start + MESSAGE_HEAD.size : end])
                    )
        except CorruptChunkError as err:
            if not self._allow_damaged:
                raise
            self._lost(chunk, err)
            return None
        out.sort(key=lambda m: (m[0], m[1]))
        return out

    # --- generic messages -------------------------------------------------------------------

    def messages(
        self,
        topics: str | Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, dict[str, Any]]]:
        """Decode messages of any schema, in log-time order.

        Parameters
        ----------
        topics : str or iterable of str, optional
            Topics to read (default: all).
        start_ns, end_ns : int, optional
            Keep ``start_ns <= log_time_ns < end_ns``.

        Yields
        ------
        tuple of (str, int, dict)
            ``(topic, log_time_ns, message)``; see :mod:`formats.cdr` for the values.

        Raises
        ------
        ChannelNotFoundError
            If a topic does not exist.
        CorruptChunkError, MessageDecodeError
            On damaged data (unless ``allow_damaged``: then skipped and counted).
        UnsupportedLogError, SchemaMismatchError, MsgDefError
            If a channel cannot be decoded.
        """
        ids = self._topic_ids(topics)
        codecs: dict[int, Codec] = {}
        for cid in ids:
            channel = self._index.channels[cid]
            try:
                codecs[cid] = self._codec(channel)
            except (UnsupportedLogError, SchemaMismatchError, MsgDefError) as err:
                if not (self._allow_damaged and topics is None):
                    raise
                self._damage.add(
                    f"{err}; its messages are skipped",
                    key=("channel", cid),
                    messages_lost=self._index.counts.get(cid, 0),
                )
        ids = {cid: topic for cid, topic in ids.items() if cid in codecs}
        chunks = self._chunks(ids, start_ns, end_ns)
        return self._merge(chunks, ids, codecs, start_ns, end_ns)

    def _merge(
        self,
        chunks: list[ChunkRef],
        ids: dict[int, str],
        codecs: dict[int, Codec],
        start_ns: int | None,
        end_ns: int | None,
    ) -> Iterator[tuple[str, int, dict[str, Any]]]:
        for log_time, cid, coff, rec_offset, payload in self._merged(chunks, ids, start_ns, end_ns):
            try:
                message = codecs[cid].decode(payload)
            except MessageDecodeError as err:
                detail = (
                    f"{self._path}: {ids[cid]} message at log time {log_time}"
                    f" (chunk at byte {coff}): {err}"
                )
                if not self._allow_damaged:
                    raise MessageDecodeError(detail) from err
                self._damage.add(detail, key=("message", coff, rec_offset), messages_lost=1)
                continue
            yield ids[cid], log_time, message

    def _merged(
        self,
        chunks: list[ChunkRef],
        ids: dict[int, str],
        start_ns: int | None,
        end_ns: int | None,
    ) -> Iterator[tuple[int, int, int, int, memoryview]]:
        """``(log_time, channel id, chunk offset, record offset, payload)`` of the wanted
        messages of ``chunks``, merged into log-time order (file order for equal times)."""
        heap: list[tuple[int, int, int, int]] = []
        lists: list[list[tuple[int, int, int, memoryview]]] = []
        positions: list[int] = []
        loaded = self._loaded(chunks)
        next_chunk = 0
        try:
            while True:
                while next_chunk < len(chunks) and (
                    not heap or chunks[next_chunk].start_ns <= heap[0][0]
                ):
                    chunk, data = next(loaded)
                    next_chunk += 1
                    if data is None:
                        continue
                    items = self._chunk_messages(chunk, data, ids, start_ns, end_ns)
                    if not items:
                        continue
                    k = len(lists)
                    lists.append(items)
                    positions.append(0)
                    heapq.heappush(heap, (items[0][0], chunk.offset, items[0][1], k))
                if not heap:
                    return
                _t, coff, _off, k = heap[0]
                items = lists[k]
                log_time, rec_offset, cid, payload = items[positions[k]]
                positions[k] += 1
                if positions[k] < len(items):
                    nxt = items[positions[k]]
                    heapq.heapreplace(heap, (nxt[0], coff, nxt[1], k))
                else:
                    heapq.heappop(heap)
                    lists[k] = []
                yield log_time, cid, coff, rec_offset, payload
        finally:
            loaded.close()

    def raw_messages(
        self,
        topics: str | Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[RawMessage]:
        """Messages as they are stored (not decoded), in log-time order.

        For logs of any message encoding (CDR or not, with or without a schema): the
        indexed view of the log, by topic and time.

        Parameters
        ----------
        topics : str or iterable of str, optional
            Topics to read (default: all).
        start_ns, end_ns : int, optional
            Keep ``start_ns <= log_time_ns < end_ns``.

        Yields
        ------
        RawMessage
            Channel, sequence, log and publish time and the payload bytes.

        Raises
        ------
        ChannelNotFoundError
            If a topic does not exist.
        CorruptChunkError
            On damaged data (unless ``allow_damaged``: then skipped and counted).
        """
        ids = self._topic_ids(topics)
        chunks = self._chunks(ids, start_ns, end_ns)
        return self._raw(chunks, ids, start_ns, end_ns)

    def _raw(
        self,
        chunks: list[ChunkRef],
        ids: dict[int, str],
        start_ns: int | None,
        end_ns: int | None,
    ) -> Iterator[RawMessage]:
        for log_time, cid, _coff, rec_offset, payload in self._merged(
            chunks, ids, start_ns, end_ns
        ):
            _cid, sequence, _log, publish_time = _unpack_head(payload.obj, rec_offset + 9)
            yield RawMessage(ids[cid], cid, sequence, log_time, publish_time, bytes(payload))

    # --- columns ----------------------------------------------------------------------------

    def _prepare(
        self, topic: str, fields: Sequence[str] | None, msgtype: str | None
    ) -> tuple[_Topic, Codec, tuple[Leaf, ...], list[Leaf]]:
        t = self._topic(topic)
        codec = self._codec(t.channel)
        for cid in t.ids[1:]:
            other = self._codec(self._index.channels[cid])
            if not codec.registry.same_definition(codec.name, other.registry, other.name):
                raise SchemaMismatchError(
                    f"{self._path}: topic {topic!r} has channels of different types"
                    f" ({codec.name}, {other.name})"
                )
        self._check_type(t, codec, msgtype)
        all_leaves = leaves(codec.registry, codec.name)
        return t, codec, all_leaves, self._wanted(t, all_leaves, fields)

    def _parts(
        self,
        t: _Topic,
        codec: Codec,
        all_leaves: tuple[Leaf, ...],
        wanted: list[Leaf],
        *,
        start_ns: int | None,
        end_ns: int | None,
        fast: bool,
    ) -> Iterator[tuple[ChunkRef, RowBlock | None]]:
        """Decode the topic chunk by chunk (chunks in start-time order)."""
        ids = set(t.ids)
        fast = fast and len(ids) == 1 and not any(leaf.kind == "obj" for leaf in all_leaves)
        (cid,) = t.ids[:1]
        chunks = self._chunks(ids, start_ns, end_ns)
        for chunk, data in self._loaded(chunks):
            if data is None:
                yield chunk, None
                continue
            part = (
                self._fast_part(chunk, data, codec, cid, wanted, start_ns=start_ns, end_ns=end_ns)
                if fast
                else None
            )
            if part is None:
                part = self._generic_part(
                    chunk, data, codec, ids, wanted, start_ns=start_ns, end_ns=end_ns
                )
            yield chunk, part

    def _fast_part(
        self,
        chunk: ChunkRef,
        data: bytes,
        codec: Codec,
        cid: int,
        wanted: list[Leaf],
        *,
        start_ns: int | None,
        end_ns: int | None,
    ) -> RowBlock | None:
        only_this = (chunk.counts is not None and set(chunk.counts) <= {cid}) or (
            set(chunk.message_index_offsets) == {cid}
        )
        result = None
        local = chunk.local_id(cid)  # the id in the chunk's records
        if only_this and not chunk.inline:
            result = decode_records(
                data, codec.registry, codec.name, local, offsets=None, wanted=wanted
            )
        if result is None:
            offsets = self._offsets(data, local, chunk)
            if offsets is None or len(offsets) == 0:
                return None
            result = decode_records(
                data, codec.registry, codec.name, local, offsets=offsets, wanted=wanted
            )
        if result is None:
            return None
        times, offs, cols = result
        if start_ns is not None or end_ns is not None:
            keep = np.ones(len(times), dtype=bool)
            if start_ns is not None:
                keep &= times >= start_ns
            if end_ns is not None:
                keep &= times < end_ns
            if not keep.all():
                times, offs = times[keep], offs[keep]
                cols = {k: v[keep] for k, v in cols.items()}
        return RowBlock.of_chunk(times, chunk.offset, offs, cols)

    def _offsets(self, data: bytes, cid: int, chunk: ChunkRef) -> NDArray[np.int64] | None:
        where = f"{self._path}: chunk at byte {chunk.offset}"
        out: list[int] = []
        try:
            for op, start, end in walk_records(data, where):
                if (
                    op == Op.MESSAGE
                    and end - start >= 2
                    and int.from_bytes(data[start : start + 2], "little") == cid
                ):
                    out.append(start - 9)
        except CorruptChunkError:
            return None
        return np.array(out, dtype=np.int64)

    def _generic_part(
        self,
        chunk: ChunkRef,
        data: bytes,
        codec: Codec,
        ids: set[int],
        wanted: list[Leaf],
        *,
        start_ns: int | None,
        end_ns: int | None,
    ) -> RowBlock | None:
        items = self._chunk_messages(chunk, data, ids, start_ns, end_ns)
        if items is None:
            return None
        messages: list[dict[str, Any]] = []
        times: list[int] = []
        offsets: list[int] = []
        for log_time, offset, _cid, payload in items:
            try:
                messages.append(codec.decode(payload))
            except MessageDecodeError as err:
                detail = (
                    f"{self._path}: message at log time {log_time} (chunk at byte"
                    f" {chunk.offset}): {err}"
                )
                if not self._allow_damaged:
                    raise MessageDecodeError(detail) from err
                self._damage.add(detail, key=("message", chunk.offset, offset), messages_lost=1)
                continue
            times.append(log_time)
            offsets.append(offset)
        return RowBlock.of_chunk(
            np.array(times, dtype=np.uint64).astype(np.int64),
            chunk.offset,
            np.array(offsets, dtype=np.int64),
            columns_from_messages(wanted, messages),
        )

    def read_columns(
        self,
        topic: str,
        fields: Sequence[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        msgtype: str | None = None,
        fast: bool = True,
    ) -> Columns:
        """Read one topic as columns (the fast path where the layout allows).

        Parameters
        ----------
        topic : str
            The topic.
        fields : sequence of str, optional
            Columns to return: flattened names (``"angular_velocity.z"``) or prefixes
            of them (``"angular_velocity"``, ``"header"``). Default: all.
        start_ns, end_ns : int, optional
            Keep ``start_ns <= log_time_ns < end_ns``.
        msgtype : str, optional
            The type the caller expects (e.g. ``"sensor_msgs/msg/Imu"``); checked
            against the channel's schema (name and structure).
        fast : bool, default True
            Use the columnar fast path where possible (False: generic decoder only,
            for cross-checks and benchmarks; the result is identical).

        Returns
        -------
        Columns
            Rows sorted by log time.

        Raises
        ------
        ChannelNotFoundError
            If the topic does not exist (the message lists the topics).
        FieldMissingError
            If a field does not exist (naming it, the topic and the type).
        SchemaMismatchError
            If ``msgtype`` is given and the channel holds another type or definition.
        CorruptChunkError, MessageDecodeError
            On damaged data, unless ``allow_damaged``.
        """
        t, codec, all_leaves, wanted = self._prepare(topic, fields, msgtype)
        capacity = self._capacity(t, start_ns, end_ns)
        if capacity is None:  # counts unknown: collect copies, then concatenate
            parts = [
                RowBlock(
                    p.times,
                    p.chunk_offsets,
                    p.offsets,
                    {k: np.ascontiguousarray(v) for k, v in p.cols.items()},
                )
                for _c, p in self._parts(
                    t, codec, all_leaves, wanted, start_ns=start_ns, end_ns=end_ns, fast=fast
                )
                if p is not None and len(p.times)
            ]
            rows = ordered(parts, wanted)
        else:  # one copy of each column, straight from the chunk buffers
            rows = fill(
                capacity,
                wanted,
                self._parts(
                    t, codec, all_leaves, wanted, start_ns=start_ns, end_ns=end_ns, fast=fast
                ),
            )
        return Columns(
            topic, codec.name, rows.times, {leaf.name: rows.cols[leaf.name] for leaf in wanted}
        )

    def _capacity(self, t: _Topic, start_ns: int | None, end_ns: int | None) -> int | None:
        """Upper bound of the topic's rows in range, from the message indexes; or None."""
        if len(t.ids) != 1:
            return None
        (cid,) = t.ids
        total = 0
        with self._path.open("rb") as f:
            for chunk in self._chunks(t.ids, start_ns, end_ns):
                if chunk.counts is not None:
                    total += chunk.counts.get(cid, 0)
                    continue
                if cid not in chunk.message_index_offsets:
                    return None
                counts = self._index_counts(chunk, f)
                if counts is None:
                    return None
                total += counts.get(cid, 0)
        return total

    def iter_columns(
        self,
        topic: str,
        fields: Sequence[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        batch_ns: int = DEFAULT_BATCH_NS,
        *,
        msgtype: str | None = None,
        fast: bool = True,
    ) -> Iterator[Columns]:
        """Read one topic as columns in time batches, with bounded memory.

        Batch ``k`` holds ``t0 + k * batch_ns <= log_time_ns < t0 + (k + 1) * batch_ns``,
        where ``t0`` is ``start_ns``, or else the start time of the topic's first chunk
        (its first log time in logs written by :class:`~formats.LogWriter`); batches
        without messages are skipped. Concatenated, the batches equal
        :meth:`read_columns`. Memory holds about one chunk and one batch.

        Parameters
        ----------
        topic, fields, start_ns, end_ns, msgtype, fast
            As for :meth:`read_columns`.
        batch_ns : int, default 60 s
            Time span of a batch [ns].

        Yields
        ------
        Columns
            One per non-empty batch, in time order.
        """
        if not isinstance(batch_ns, int) or not 0 < batch_ns <= I64_MAX:
            raise ValueError(f"batch_ns must be a positive int64, got {batch_ns!r}")
        prepared = self._prepare(topic, fields, msgtype)
        return self._batches(topic, prepared, start_ns, end_ns, batch_ns, fast=fast)

    def _batches(
        self,
        topic: str,
        prepared: tuple[_Topic, Codec, tuple[Leaf, ...], list[Leaf]],
        start_ns: int | None,
        end_ns: int | None,
        batch_ns: int,
        *,
        fast: bool,
    ) -> Iterator[Columns]:
        t, codec, all_leaves, wanted = prepared
        parts = self._parts(
            t, codec, all_leaves, wanted, start_ns=start_ns, end_ns=end_ns, fast=fast
        )
        yield from batches(topic, codec.name, wanted, parts, start_ns=start_ns, batch_ns=batch_ns)

    # --- checking ---------------------------------------------------------------------------

    def verify(self) -> DamageReport | None:
        """Read and CRC-check every chunk.

        Returns
        -------
        DamageReport or None
            What is damaged (with ``allow_damaged``), or None if nothing is.

        Raises
        ------
        CorruptChunkError
            At the first damaged chunk, unless ``allow_damaged``.
        """
        for chunk, data in self._loaded(sorted(self._index.chunks, key=lambda c: c.offset)):
            if data is not None:
                self._chunk_messages(chunk, data, set(), None, None)
        return self.damage
