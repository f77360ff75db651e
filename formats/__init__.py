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

Registered message types: :func:`message_types`; their column names:
:func:`column_names`. Errors: :mod:`formats.errors`.
"""

from __future__ import annotations

from formats.columnar import leaves as _leaves
from formats.columns import Columns
from formats.damage import DamageReport
from formats.msgdefs import default_registry as _default_registry
from formats.reader import ChannelInfo, LogReader
from formats.recover import recover
from formats.writer import LogWriter

__all__ = [
    "ChannelInfo",
    "Columns",
    "DamageReport",
    "LogReader",
    "LogWriter",
    "column_names",
    "message_types",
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
