"""ROS 2 MCAP logs for the shearer: writer, readers (generic and columnar), recovery.

Logs follow data.md: MCAP profile ``ros2``, ``ros2msg`` schemas (the ``.msg`` text
with its dependencies, as rosbag2 writes them), little-endian CDR messages, zstd
chunks with message indexes, statistics and summary. Times are integer nanoseconds
since the Unix epoch (UTC); ``header.stamp`` carries the same sample time.

>>> from formats import LogWriter, LogReader                      # doctest: +SKIP
>>> with LogWriter("shift.mcap") as w:                             # doctest: +SKIP
...     imu = w.add_channel("/imu/arm_left", "sensor_msgs/msg/Imu", frame_id="arm_left")
...     w.write_columns(imu, t_ns, {"angular_velocity.z": omega, "linear_acceleration.x": ax})
>>> cols = LogReader("shift.mcap").read_columns("/imu/arm_left")  # doctest: +SKIP
>>> cols["angular_velocity.z"], cols["orientation_covariance"].shape  # doctest: +SKIP

Logs of any encoding: :meth:`LogReader.raw_messages` (payloads as stored, by topic and
time) and :func:`read_records` (every record in file order, chunks expanded).

Registered message types: :func:`message_types`; their column names:
:func:`column_names`. Errors: :mod:`formats.errors` (its docstring maps them to the
CLI's exit codes 3 and 4).

Notes
-----
* Columns are the message's leaves, dotted: an Imu is ``header.stamp.sec`` (int32),
  ``header.stamp.nanosec`` (uint32), ``header.frame_id`` (object, str),
  ``orientation.{x,y,z,w}``, ``orientation_covariance`` (n, 9),
  ``angular_velocity.{x,y,z}``, ``angular_velocity_covariance`` (n, 9),
  ``linear_acceleration.{x,y,z}``, ``linear_acceleration_covariance`` (n, 9).
* Fields that a writer leaves out take their ``.msg`` default, else zero: so
  ``orientation.w`` of an Imu is 1 (identity quaternion), everything else 0.
* ``header.stamp`` is the log time unless given; ``header.frame_id`` the channel's.
  Log times must lie in [0, 2**31 s) for stamped types (``stamp.sec`` is int32).
* Time filters are half-open, ``start_ns <= t < end_ns``; rows and messages come in
  log-time order, equal times in file order.
* ``LogWriter`` writes atomically (temporary file, renamed on a clean close; deleted
  if the ``with`` block raises). Each channel fills its own chunks.
"""

from __future__ import annotations

from formats.columnar import leaves as _leaves
from formats.columns import Columns
from formats.damage import DamageReport
from formats.msgdefs import default_registry as _default_registry
from formats.reader import ChannelInfo, LogReader, RawMessage
from formats.recover import recover
from formats.stream import read_records
from formats.writer import LogWriter

__all__ = [
    "ChannelInfo",
    "Columns",
    "DamageReport",
    "LogReader",
    "LogWriter",
    "RawMessage",
    "column_names",
    "message_types",
    "read_records",
    "recover",
]


def message_types() -> list[str]:
    """The registered message types (``pkg/msg/Type``), sorted."""
    return _default_registry().names()


def column_names(msgtype: str) -> list[str]:
    """The flattened column names of a registered type, in definition order.

    Parameters
    ----------
    msgtype : str
        E.g. ``"sensor_msgs/msg/Imu"``.

    Returns
    -------
    list of str
        E.g. ``["header.stamp.sec", ..., "orientation.x", ...,
        "orientation_covariance", ...]``.

    Raises
    ------
    formats.errors.UnknownMessageTypeError
        If the type is not registered.
    """
    registry = _default_registry()
    return [leaf.name for leaf in _leaves(registry, msgtype)]
