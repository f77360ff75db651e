"""The :class:`Columns` result of columnar reads."""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import pyarrow as pa

__all__ = ["Columns"]


@dataclass(frozen=True, slots=True, eq=False)
class Columns(Mapping[str, NDArray[Any]]):
    """Messages of one topic as columns, sorted by log time.

    A read-only mapping: ``"log_time_ns"`` and each flattened field name (dotted for
    nested fields, e.g. ``"header.stamp.sec"``, ``"linear_acceleration.x"``) map to one
    NumPy array with one row per message. Numbers and bools have their ROS types'
    dtypes; fixed arrays are 2-D (``(n, 9)`` for ``float64[9]``); strings and fields of
    varying shape are object arrays. ``len(columns)`` is the number of *columns*; use
    :attr:`num_rows` for the number of messages.

    Attributes
    ----------
    topic : str
        The channel's topic.
    msgtype : str
        The message type, e.g. ``"sensor_msgs/msg/Imu"``.
    log_time_ns : numpy.ndarray of int64, shape (n,)
        Log times [ns since the Unix epoch, UTC].
    data : mapping of str to numpy.ndarray
        The field columns, in definition order.
    """

    topic: str
    msgtype: str
    log_time_ns: NDArray[np.int64]
    data: Mapping[str, NDArray[Any]]

    @property
    def num_rows(self) -> int:
        """Number of messages."""
        return int(self.log_time_ns.shape[0])

    @property
    def fields(self) -> tuple[str, ...]:
        """The field column names (without ``log_time_ns``)."""
        return tuple(self.data)

    def __getitem__(self, key: str) -> NDArray[Any]:
        if key == "log_time_ns":
            return self.log_time_ns
        return self.data[key]

    def __iter__(self) -> Iterator[str]:
        yield "log_time_ns"
        yield from self.data

    def __len__(self) -> int:
        return 1 + len(self.data)

    def __contains__(self, key: object) -> bool:
        return key == "log_time_ns" or key in self.data

    def __eq__(self, other: object) -> bool:
        return self is other

    def __hash__(self) -> int:
        return id(self)

    def __repr__(self) -> str:
        names = ", ".join(self.data)
        return (
            f"Columns(topic={self.topic!r}, msgtype={self.msgtype!r}, rows={self.num_rows},"
            f" fields=[{names}])"
        )

    def equals(self, other: Columns) -> bool:
        """True if both hold the same columns with bit-identical values.

        Float columns are compared by their bytes, so NaN payloads, infinities and
        ``-0.0`` must match too.
        """
        if (self.topic, self.msgtype, tuple(self)) != (other.topic, other.msgtype, tuple(other)):
            return False
        for key in self:
            a, b = self[key], other[key]
            if a.dtype != b.dtype or a.shape != b.shape:
                return False
            if a.dtype == object:
                if not all(_same_object(x, y) for x, y in zip(a, b, strict=True)):
                    return False
            elif a.tobytes() != b.tobytes():
                return False
        return True

    def to_arrow(self) -> pa.Table:
        """This as a :class:`pyarrow.Table` (needs ``pyarrow``).

        ``log_time_ns`` stays int64; 2-D columns become fixed-size lists; object
        columns are converted by ``pyarrow.array``. The table's metadata holds the topic
        and message type.

        Raises
        ------
        ImportError
            If pyarrow is not installed.
        """
        try:
            import pyarrow as pa
        except ImportError as err:  # pragma: no cover - pyarrow is a project dependency
            raise ImportError("Columns.to_arrow() needs pyarrow (pip install pyarrow)") from err
        arrays: list[Any] = [pa.array(self.log_time_ns)]
        for col in self.data.values():
            if col.dtype == object:
                arrays.append(pa.array([_plain(v) for v in col]))
            elif col.ndim == 2:
                arrays.append(
                    pa.FixedSizeListArray.from_arrays(pa.array(col.reshape(-1)), col.shape[1])
                )
            else:
                arrays.append(pa.array(col))
        return pa.Table.from_arrays(
            arrays,
            names=list(self),
            metadata={"topic": self.topic, "msgtype": self.msgtype},
        )

    @classmethod
    def concat(cls, parts: Sequence[Columns]) -> Columns:
        """Concatenate parts of one topic (rows in the given order)."""
        first = parts[0]
        if len(parts) == 1:
            return first
        return cls(
            first.topic,
            first.msgtype,
            np.concatenate([p.log_time_ns for p in parts]),
            {k: np.concatenate([p.data[k] for p in parts]) for k in first.data},
        )


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _same_object(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a_arr, b_arr = np.asarray(a), np.asarray(b)
        return a_arr.dtype == b_arr.dtype and a_arr.tobytes() == b_arr.tobytes()
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_object(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_object(x, y) for x, y in zip(a, b, strict=True))
    return bool(type(a) is type(b) and a == b)
