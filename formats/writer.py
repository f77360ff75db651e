"""``LogWriter``: write ROS 2 MCAP logs, atomically.

The writer writes to a hidden temporary file in the target's directory and moves it to
the target name only when it is closed cleanly: a crash, or an exception inside the
``with`` block, never leaves a half-written log under the final name (data.md,
"Outputs").
"""

from __future__ import annotations

import contextlib
import operator
import os
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formats.atomic import AtomicOutput
from formats.cdr import Codec, codec_for
from formats.columnar import (
    BODY_OFFSET,
    FixedLayout,
    Leaf,
    check_column,
    encode_records,
    layout_for_strings,
    leaves,
)
from formats.container import Compression, McapSink
from formats.errors import (
    MessageEncodeError,
    UnwritableOutputError,
    WriterUsageError,
)
from formats.msgdefs import MsgRegistry, default_registry

__all__ = ["OFFERED_QOS_PROFILES", "LogWriter"]

#: The ``offered_qos_profiles`` channel metadata, in the YAML form that rosbag2 writes:
#: one publisher offering the rclcpp default (reliable, volatile, keep last 10,
#: infinite durations).
OFFERED_QOS_PROFILES = """\
- history: keep_last
  depth: 10
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""

#: Header record library string.
LIBRARY = "shearer-formats/0.1"
#: Rows encoded at once by ``write_columns`` (bounds its temporary memory).
BLOCK_ROWS = 1 << 16
_NS_PER_S = 1_000_000_000
#: Last log time whose ``header.stamp.sec`` fits ROS 2's int32 (2038-01-19).
MAX_STAMPED_TIME_NS = (2**31) * _NS_PER_S - 1
_MAX_TIME_NS = 2**63 - 1


@dataclass
class _Channel:
    id: int
    topic: str
    msgtype: str
    frame_id: str
    codec: Codec
    leaves: tuple[Leaf, ...]
    has_header: bool
    sequence: int = 0
    layouts: dict[tuple[tuple[str, bytes], ...], FixedLayout | None] | None = None


class LogWriter:
    """Write a ROS 2 MCAP log (profile ``ros2``, ``ros2msg`` schemas, CDR messages).

    Parameters
    ----------
    path : str or os.PathLike
        The log to create.
    chunk_size : int, default 1 MiB
        Uncompressed size of a chunk (each channel fills its own chunks).
    compression : {"zstd", "none"}, default "zstd"
        Chunk compression.
    overwrite : bool, default False
        Replace an existing file (only when the new one is complete).

    Raises
    ------
    OutputExistsError
        If ``path`` exists and ``overwrite`` is False (nothing is written).
    UnwritableOutputError
        If ``path`` is a directory or its directory is missing or not writable.
    WriterUsageError
        If ``chunk_size`` or ``compression`` is invalid.

    Notes
    -----
    Use it as a context manager. On a clean exit the log is finished (summary, footer),
    flushed to disk and renamed into place; if the block raises, the temporary file is
    deleted and nothing appears under ``path`` (an existing file is left untouched).
    Without ``with``, call :meth:`close` (or :meth:`abort`).

    Examples
    --------
    >>> with LogWriter("shift.mcap") as w:  # doctest: +SKIP
    ...     ch = w.add_channel("/cutter", "shearer_msgs/msg/Cutter", frame_id="cutter")
    ...     w.write_columns(ch, times_ns, {"angle_left_rad": theta_l})
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = 1 << 20,
        compression: Compression = "zstd",
        overwrite: bool = False,
    ) -> None:
        self._path = Path(os.fspath(path))
        self._closed = True
        if not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
            raise WriterUsageError(
                f"{self._path}: chunk_size must be a positive int, got {chunk_size!r}"
            )
        if compression not in ("zstd", "none"):
            raise WriterUsageError(
                f"{self._path}: compression must be 'zstd' or 'none', got {compression!r}"
            )
        self._out = AtomicOutput(self._path, overwrite=overwrite)
        self._registry: MsgRegistry = default_registry()
        self._channels: dict[int, _Channel] = {}
        self._topics: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        try:
            self._sink = McapSink(
                self._out.file,
                chunk_size=chunk_size,
                compression=compression,
                profile="ros2",
                library=LIBRARY,
            )
        except BaseException:
            self._out.discard()
            raise
        self._closed = False

    # --- lifecycle ----------------------------------------------------------------------

    @property
    def path(self) -> Path:
        """The final path of the log."""
        return self._path

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __del__(self) -> None:
        if not getattr(self, "_closed", True):
            self.abort()
            warnings.warn(
                f"LogWriter for {self._path} was never closed; the log was discarded",
                ResourceWarning,
                stacklevel=1,
            )

    def abort(self) -> None:
        """Stop writing and delete the temporary file; ``path`` is not touched."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(Exception):
            self._sink.abort()
        self._out.discard()

    def close(self) -> None:
        """Finish the log (summary, footer), flush it to disk and move it into place.

        Raises
        ------
        UnwritableOutputError
            If writing fails (for example a full disk); nothing is left behind.
        OutputExistsError
            If ``path`` appeared meanwhile and ``overwrite`` is False.
        """
        if self._closed:
            return
        self.finish().commit()

    def finish(self) -> AtomicOutput:
        """Finish the log (summary, footer) and flush it, still under its temporary name.

        For outputs that replace their targets together
        (:func:`formats.atomic.commit_together`): the caller commits or discards the
        returned output; the writer is closed.

        Raises
        ------
        UnwritableOutputError
            If writing fails (for example a full disk); nothing is left behind.
        """
        self._check_open()
        try:
            self._sink.finish()
        except OSError as err:
            self.abort()
            raise UnwritableOutputError(f"{self._path}: writing the log failed: {err}") from err
        except BaseException:
            self.abort()
            raise
        self._closed = True
        self._out.finish()
        return self._out

    def _check_open(self) -> None:
        if self._closed:
            raise WriterUsageError(f"{self._path}: the writer is closed")

    @contextlib.contextmanager
    def _io(self) -> Iterator[None]:
        """Turn an I/O error of the writing thread (disk full, ...) into a FormatError."""
        try:
            yield
        except OSError as err:
            self.abort()
            raise UnwritableOutputError(f"{self._path}: writing the log failed: {err}") from err

    # --- channels and metadata ----------------------------------------------------------

    def add_channel(self, topic: str, msgtype: str, *, frame_id: str = "") -> int:
        """Add a channel (one topic, one message type).

        Parameters
        ----------
        topic : str
            E.g. ``"/imu/arm_left"``.
        msgtype : str
            A registered type, e.g. ``"sensor_msgs/msg/Imu"`` (``pkg/Type`` accepted).
        frame_id : str, default ""
            ``header.frame_id`` of the messages, when the writer fills the header.
            Also stored in the channel metadata (key ``frame_id``).

        Returns
        -------
        int
            The channel id to pass to :meth:`write` and :meth:`write_columns`.

        Raises
        ------
        UnknownMessageTypeError
            If ``msgtype`` is not registered (the message lists the known types).
        WriterUsageError
            If the topic is empty or already added, or the writer is closed.
        """
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise WriterUsageError(f"{self._path}: topic must be a non-empty str, got {topic!r}")
        if topic in self._topics:
            raise WriterUsageError(f"{self._path}: channel {topic!r} was already added")
        if not isinstance(frame_id, str) or "\x00" in frame_id:
            raise WriterUsageError(f"{self._path}: frame_id must be a str without NUL")
        msgdef = self._registry.check(msgtype)
        name = msgdef.name
        schema_id = self._schemas.get(name)
        if schema_id is None:
            schema_id = self._schemas[name] = len(self._schemas) + 1
            data = self._registry.schema_text(name).encode("utf-8")
            with self._io():
                self._sink.add_schema(schema_id, name, "ros2msg", data)
        channel_id = len(self._channels) + 1
        metadata = {"offered_qos_profiles": OFFERED_QOS_PROFILES, "frame_id": frame_id}
        with self._io():
            self._sink.add_channel(channel_id, schema_id, topic, "cdr", metadata)
        header = next((f for f in msgdef.fields if f.name == "header"), None)
        has_header = header is not None and header.type.name == "std_msgs/msg/Header"
        self._channels[channel_id] = _Channel(
            channel_id,
            topic,
            name,
            frame_id,
            codec_for(name),
            leaves(self._registry, name),
            has_header,
        )
        self._topics[topic] = channel_id
        return channel_id

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a Metadata record (``str -> str``), e.g. the machine parameters.

        Raises
        ------
        WriterUsageError
            If a key or value is not a str.
        """
        self._check_open()
        if not isinstance(name, str):
            raise WriterUsageError(f"{self._path}: metadata name must be a str, got {name!r}")
        bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise WriterUsageError(
                f"{self._path}: metadata {name!r} must map str to str; bad keys: {bad[:5]!r}"
            )
        with self._io():
            self._sink.add_metadata(name, dict(data))

    # --- messages -----------------------------------------------------------------------

    def _channel(self, channel: int) -> _Channel:
        self._check_open()
        found = self._channels.get(channel)
        if found is None:
            known = ", ".join(f"{c.id} ({c.topic})" for c in self._channels.values()) or "none"
            raise WriterUsageError(f"{self._path}: no channel id {channel!r}; channels: {known}")
        return found

    def _check_time(self, ch: _Channel, t_min: int, t_max: int) -> None:
        limit = MAX_STAMPED_TIME_NS if ch.has_header else _MAX_TIME_NS
        if t_min < 0 or t_max > limit:
            why = "; header.stamp.sec is int32" if ch.has_header else ""
            raise MessageEncodeError(
                f"{self._path}: {ch.topic}: log_time_ns must be in [0, {limit}]"
                f" (ns since the Unix epoch{why}), got values in [{t_min}, {t_max}]"
            )

    def write(self, channel: int, log_time_ns: int, message: Mapping[str, Any]) -> None:
        """Write one message.

        Parameters
        ----------
        channel : int
            From :meth:`add_channel`.
        log_time_ns : int
            Sample time [ns since the Unix epoch, UTC]; also the publish time.
        message : mapping
            Field name -> value, nested messages as mappings. Fields left out take
            their ``.msg`` default or zero. ``header`` (or its ``stamp`` or
            ``frame_id``) may be left out: the stamp is then ``log_time_ns`` and the
            frame id the channel's.

        Raises
        ------
        MessageEncodeError
            If a field is unknown or a value does not fit its type.
        WriterUsageError
            If the channel id is unknown or the writer is closed.
        """
        ch = self._channel(channel)
        try:
            t = operator.index(log_time_ns)
        except TypeError as err:
            raise MessageEncodeError(
                f"{self._path}: {ch.topic}: log_time_ns must be an int, got {log_time_ns!r}"
            ) from err
        self._check_time(ch, t, t)
        if ch.has_header:
            message = self._with_header(ch, t, message)
        try:
            payload = ch.codec.encode(message)
        except MessageEncodeError as err:
            raise MessageEncodeError(f"{self._path}: {ch.topic}: {err}") from err
        try:
            self._sink.add_message(ch.id, t, t, ch.sequence, payload)
        except OSError as err:  # not `with self._io()`: this is the per-message path
            self.abort()
            raise UnwritableOutputError(f"{self._path}: writing the log failed: {err}") from err
        ch.sequence = (ch.sequence + 1) & 0xFFFFFFFF

    @staticmethod
    def _with_header(ch: _Channel, t: int, message: Mapping[str, Any]) -> Mapping[str, Any]:
        header = message.get("header") if isinstance(message, Mapping) else None
        if header is not None and (
            not isinstance(header, Mapping) or ("stamp" in header and "frame_id" in header)
        ):
            return message
        filled: dict[str, Any] = dict(header) if header is not None else {}
        if "stamp" not in filled:
            sec, nanosec = divmod(t, _NS_PER_S)
            filled["stamp"] = {"sec": sec, "nanosec": nanosec}
        filled.setdefault("frame_id", ch.frame_id)
        return {**message, "header": filled}

    def write_columns(
        self, channel: int, log_time_ns: ArrayLike, columns: Mapping[str, ArrayLike | str]
    ) -> None:
        """Write many messages of a fixed-layout type at once (vectorised CDR encoding).

        Parameters
        ----------
        channel : int
            From :meth:`add_channel`.
        log_time_ns : array_like of int, shape (n,)
            Sample times [ns since the Unix epoch, UTC].
        columns : mapping
            Flattened field name (dotted for nested fields, e.g.
            ``"angular_velocity.z"``) -> array of shape ``(n,)``, ``(n, N)`` for a
            fixed array ``T[N]``, or a scalar for all rows. String fields take one
            ``str`` for all rows. Numeric fields left out are their ``.msg`` default
            or 0 (so ``orientation.w`` of an Imu is 1); ``header.stamp`` is filled
            from ``log_time_ns`` and ``header.frame_id`` from the channel, unless given.

        Raises
        ------
        MessageEncodeError
            If a column is unknown, of the wrong shape or dtype, out of range, or the
            type has fields of varying size (sequences; use :meth:`write`).
        WriterUsageError
            If the channel id is unknown or the writer is closed.
        """
        ch = self._channel(channel)
        where = f"{self._path}: {ch.topic} ({ch.msgtype})"
        times = np.asarray(log_time_ns)
        if times.ndim != 1 or (times.size and times.dtype.kind not in "iu"):
            raise MessageEncodeError(
                f"{where}: log_time_ns must be a 1-D integer array, got"
                f" dtype {times.dtype} shape {times.shape}"
            )
        n = times.shape[0]
        if n == 0:
            return
        self._check_time(ch, int(times.min()), int(times.max()))
        times64: NDArray[np.int64] = times.astype(np.int64)
        by_name = {leaf.name: leaf for leaf in ch.leaves}
        unknown = sorted(set(columns) - set(by_name))
        if unknown:
            names = ", ".join(leaf.name for leaf in ch.leaves if leaf.kind != "obj")
            raise MessageEncodeError(
                f"{where}: unknown column(s) {', '.join(unknown)}; columns: {names}"
            )
        varying = [leaf.name for leaf in ch.leaves if leaf.kind == "obj"]
        if varying:
            raise MessageEncodeError(
                f"{where}: fields of varying size ({', '.join(varying)}) cannot be written"
                " as columns; use write()"
            )
        strings: dict[str, bytes] = {}
        numeric: dict[str, NDArray[Any]] = {}
        for leaf in ch.leaves:
            value = columns.get(leaf.name)
            if leaf.kind == "str":
                if value is None:
                    text = (
                        ch.frame_id
                        if leaf.name == "header.frame_id" and ch.has_header
                        else str(leaf.fill)
                    )
                elif isinstance(value, str):
                    text = value
                else:
                    raise MessageEncodeError(
                        f"{where}: string column {leaf.name!r} must be one str for all rows"
                        " (messages with different strings: use write())"
                    )
                data = text.encode("utf-8")
                if b"\x00" in data:
                    raise MessageEncodeError(f"{where}: {leaf.name!r} must not contain NUL")
                strings[leaf.name] = data
            elif value is not None:
                numeric[leaf.name] = check_column(leaf, value, n, where)
        if ch.has_header:
            sec, nanosec = np.divmod(times64, _NS_PER_S)
            numeric.setdefault("header.stamp.sec", sec.astype(np.int32))
            numeric.setdefault("header.stamp.nanosec", nanosec.astype(np.uint32))
        key = tuple(sorted(strings.items()))
        if ch.layouts is None:
            ch.layouts = {}
        layout = ch.layouts.get(key)
        if layout is None:
            layout = ch.layouts[key] = layout_for_strings(self._registry, ch.msgtype, strings)
        if layout is None:  # pragma: no cover - excluded by the varying-field check
            raise MessageEncodeError(f"{where}: the type has no fixed layout")
        itemsize = BODY_OFFSET + layout.size
        for start in range(0, n, BLOCK_ROWS):
            stop = min(n, start + BLOCK_ROWS)
            block = {
                k: (v[start:stop] if v.ndim and v.shape[0] == n else v) for k, v in numeric.items()
            }
            recs = encode_records(
                layout,
                ch.id,
                first_sequence=ch.sequence,
                log_time_ns=times64[start:stop],
                columns=block,
                strings=strings,
            )
            with self._io():
                self._sink.add_records(ch.id, recs.view(np.uint8), times64[start:stop], itemsize)
            ch.sequence = (ch.sequence + stop - start) & 0xFFFFFFFF
