r"""The columnar fast path: whole chunks of messages as NumPy structured arrays.

A message type *flattens* into leaves, one column each (:func:`leaves`): a numeric or
bool field is a column named by its dotted path (``header.stamp.sec``,
``linear_acceleration.x``); a fixed numeric array is a 2-D column (``(n, 9)`` for
``float64[9]``); a string is an object column of ``str``; anything of varying shape
(sequences, arrays of strings or messages) is an object column of the values that the
generic decoder gives.

When every message of a channel in a chunk has the same byte layout -- no sequences,
and each string of the same length in every message (typically only
``header.frame_id``) -- the MCAP Message *records* are equally long, and the chunk is
viewed as one structured array (:func:`record_dtype`):

=========  ======================  =====================================
offset     field                   check
=========  ======================  =====================================
0          opcode (uint8)          == 0x05
1          record length (uint64)  == all equal
9          channel id (uint16)     == the channel
11         sequence (uint32)
15         log time (uint64)       the ``log_time_ns`` column
23         publish time (uint64)
31         encapsulation           == ``00 01`` (little-endian CDR)
35 + o     CDR field at offset o   string lengths == the first record's
=========  ======================  =====================================

so decoding is :func:`numpy.frombuffer` plus one strided copy per column. Writing is
the inverse (:func:`encode_records`). Any record that does not match makes the caller
fall back to the generic decoder for that chunk.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from formats.errors import MessageEncodeError
from formats.msgdefs import MsgDef, MsgRegistry, Primitive
from formats.records import MESSAGE_OVERHEAD, Op

__all__ = [
    "FixedLayout",
    "Leaf",
    "check_column",
    "columns_from_messages",
    "decode_records",
    "encode_records",
    "layout_for_strings",
    "layout_from_sample",
    "leaves",
    "record_dtype",
]

LeafKind = Literal["num", "str", "obj"]

#: Offset of the CDR body (after the encapsulation header) in a Message record.
BODY_OFFSET = MESSAGE_OVERHEAD + 4
#: ``00 01`` read as little-endian uint16.
_CDR_LE = 0x0100


@dataclass(frozen=True, slots=True)
class Leaf:
    """One column of a flattened message type.

    Attributes
    ----------
    name : str
        Dotted column name, e.g. ``"angular_velocity.z"``.
    path : tuple of str
        Keys into the nested message dict.
    kind : {"num", "str", "obj"}
        Numeric/bool NumPy column, string column, or object column.
    prim : Primitive or None
        The primitive type (None for ``obj`` leaves of message type).
    shape : tuple of int
        Per-row shape: ``()`` or ``(N,)`` for a fixed array.
    default : object
        The ``.msg`` default value, or None.
    """

    name: str
    path: tuple[str, ...]
    kind: LeafKind
    prim: Primitive | None
    shape: tuple[int, ...]
    default: object

    @property
    def dtype(self) -> np.dtype[Any]:
        """The column's dtype (``bool`` for bools, little-endian numbers, object)."""
        if self.kind != "num" or self.prim is None:
            return np.dtype(object)
        if self.prim.kind == "bool":
            return np.dtype(bool)
        return np.dtype("<" + self.prim.dtype)

    @property
    def fill(self) -> object:
        """Value of a column that a writer leaves out (default, else zero or ``""``)."""
        if self.default is not None:
            return self.default
        return "" if self.kind == "str" else 0


def _flatten(
    registry: MsgRegistry, msgdef: MsgDef, prefix: tuple[str, ...], out: list[Leaf], depth: int
) -> None:
    if depth > 64:
        return
    for fld in msgdef.fields:
        t = fld.type
        path = (*prefix, fld.name)
        name = ".".join(path)
        prim = t.primitive
        if prim is None and t.array == "scalar":
            _flatten(registry, registry.nested(t), path, out, depth + 1)
        elif prim is not None and prim.size and t.array == "scalar":
            out.append(Leaf(name, path, "num", prim, (), fld.default))
        elif prim is not None and prim.size and t.array == "fixed":
            out.append(Leaf(name, path, "num", prim, (t.length or 0,), fld.default))
        elif prim is not None and prim.kind == "string" and t.array == "scalar":
            out.append(Leaf(name, path, "str", prim, (), fld.default))
        else:
            out.append(Leaf(name, path, "obj", prim, (), fld.default))


def leaves(registry: MsgRegistry, name: str) -> tuple[Leaf, ...]:
    """The columns of a message type, in definition order.

    Parameters
    ----------
    registry : MsgRegistry
        Where the type is defined.
    name : str
        The type name.

    Returns
    -------
    tuple of Leaf
        One per column.
    """
    return _leaves_cached(registry, registry.check(name).name)


@cache
def _leaves_cached(registry: MsgRegistry, name: str) -> tuple[Leaf, ...]:
    out: list[Leaf] = []
    _flatten(registry, registry.get(name), (), out, 0)
    return tuple(out)


@dataclass(frozen=True, slots=True)
class FixedLayout:
    """Byte layout of a message body whose strings have known lengths.

    Attributes
    ----------
    size : int
        Body size in bytes (after the encapsulation header).
    nums : tuple of (Leaf, int)
        Numeric leaves and their body offsets.
    strings : tuple of (Leaf, int, int)
        String leaves, the body offset of their ``uint32`` length, and their length
        in bytes without the terminating NUL.
    """

    size: int
    nums: tuple[tuple[Leaf, int], ...]
    strings: tuple[tuple[Leaf, int, int], ...]


def _walk_layout(
    registry: MsgRegistry, msgdef: MsgDef, strlen: Callable[[str, int], int | None]
) -> FixedLayout | None:
    nums: list[tuple[Leaf, int]] = []
    strings: list[tuple[Leaf, int, int]] = []
    by_name = {leaf.name: leaf for leaf in _leaves_cached(registry, msgdef.name)}
    offset = 0

    def walk(d: MsgDef, prefix: tuple[str, ...], depth: int) -> bool:
        nonlocal offset
        if depth > 64:
            return False
        if not d.fields:
            offset += 1
            return True
        for fld in d.fields:
            t = fld.type
            path = (*prefix, fld.name)
            prim = t.primitive
            if prim is None and t.array == "scalar":
                if not walk(registry.nested(t), path, depth + 1):
                    return False
            elif prim is not None and prim.size and t.array in ("scalar", "fixed"):
                offset += (-offset) % prim.size
                nums.append((by_name[".".join(path)], offset))
                offset += prim.size * (t.length if t.array == "fixed" and t.length else 1)
            elif prim is not None and prim.kind == "string" and t.array == "scalar":
                offset += (-offset) % 4
                n = strlen(".".join(path), offset)
                if n is None:
                    return False
                strings.append((by_name[".".join(path)], offset, n))
                offset += 4 + n + 1
            else:
                return False
        return True

    if not walk(msgdef, (), 0):
        return None
    return FixedLayout(offset, tuple(nums), tuple(strings))


def layout_for_strings(
    registry: MsgRegistry, name: str, string_bytes: Mapping[str, bytes]
) -> FixedLayout | None:
    """The layout of ``name`` when its strings hold ``string_bytes`` (missing: empty).

    Returns
    -------
    FixedLayout or None
        None if the type has fields of varying shape (sequences, arrays of strings or
        messages).
    """
    msgdef = registry.check(name)
    return _walk_layout(registry, msgdef, lambda leaf, _off: len(string_bytes.get(leaf, b"")))


def layout_from_sample(
    registry: MsgRegistry, name: str, body: bytes | memoryview | NDArray[np.uint8]
) -> FixedLayout | None:
    """The layout of ``name`` with the string lengths found in one message body.

    Parameters
    ----------
    registry : MsgRegistry
        Where the type is defined.
    name : str
        The type name.
    body : bytes-like
        A CDR body (after the encapsulation header).

    Returns
    -------
    FixedLayout or None
        None if the type is not of fixed layout or the sample is too short.
    """
    msgdef = registry.check(name)
    raw = body.tobytes() if isinstance(body, np.ndarray) else body

    def strlen(_leaf: str, off: int) -> int | None:
        if off + 4 > len(body):
            return None
        n: int = struct.unpack_from("<I", raw, off)[0]
        if n < 1 or off + 4 + n > len(body):
            return None
        return n - 1

    layout = _walk_layout(registry, msgdef, strlen)
    if layout is None or layout.size > len(body):
        return None
    return layout


#: The last layout and record dtype found per message type and record size (see
#: :func:`_record_layout`).
_LAST_LAYOUT: dict[tuple[MsgRegistry, str, int], tuple[FixedLayout, np.dtype[np.void]]] = {}


def _record_layout(
    registry: MsgRegistry, name: str, body: NDArray[np.uint8], itemsize: int
) -> tuple[FixedLayout, np.dtype[np.void]] | None:
    """:func:`layout_from_sample` and :func:`record_dtype` of a chunk's first record.

    The chunks of a channel nearly always hold one layout: the one found last for the
    type and record size is kept, and reused when the sample's string lengths are the
    ones it records. That is the layout the walk would find: each string's offset
    follows from the fields before it, so equal lengths in order give equal offsets (the
    walk costs ~0.3 ms a chunk, a few percent of estimating a log).
    """
    key = (registry, name, itemsize)
    last = _LAST_LAYOUT.get(key)
    if last is not None and _strings_match(last[0], body):
        return last
    layout = layout_from_sample(registry, name, body)
    if layout is None:
        return None
    found = (layout, record_dtype(layout, itemsize))
    _LAST_LAYOUT[key] = found
    return found


def _strings_match(layout: FixedLayout, body: NDArray[np.uint8]) -> bool:
    """Whether ``body`` holds, at each string of ``layout``, a string of its length
    (the checks of :func:`layout_from_sample`'s walk)."""
    if layout.size > len(body):
        return False
    for _leaf, off, n in layout.strings:
        if off + 4 + n + 1 > len(body):
            return False
        if int(body[off : off + 4].view("<u4")[0]) != n + 1:
            return False
    return True


def record_dtype(layout: FixedLayout, itemsize: int) -> np.dtype[np.void]:
    """The structured dtype of one Message record of ``layout`` (see module docstring).

    Parameters
    ----------
    layout : FixedLayout
        The body layout.
    itemsize : int
        The record size (``>= BODY_OFFSET + layout.size``; larger if the payload has
        trailing padding).

    Returns
    -------
    numpy.dtype
        Fields ``op, len, ch, seq, log, pub, enc``, ``n<i>`` for numeric leaves,
        ``l<i>`` / ``s<i>`` for string lengths and bytes.
    """
    names = ["op", "len", "ch", "seq", "log", "pub", "enc"]
    formats: list[Any] = ["u1", "<u8", "<u2", "<u4", "<u8", "<u8", "<u2"]
    offsets = [0, 1, 9, 11, 15, 23, 31]
    for i, (leaf, off) in enumerate(layout.nums):
        assert leaf.prim is not None
        base = "<" + leaf.prim.dtype
        names.append(f"n{i}")
        formats.append((base, leaf.shape) if leaf.shape else base)
        offsets.append(BODY_OFFSET + off)
    for i, (_leaf, off, n) in enumerate(layout.strings):
        names.append(f"l{i}")
        formats.append("<u4")
        offsets.append(BODY_OFFSET + off)
        if n:
            names.append(f"s{i}")
            formats.append(("u1", (n,)))
            offsets.append(BODY_OFFSET + off + 4)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": itemsize})


def _strings_column(raw: NDArray[np.uint8], n_rows: int) -> NDArray[Any] | None:
    """Object column of ``str`` from a ``(rows, length)`` byte array; None if not UTF-8."""
    out = np.empty(n_rows, dtype=object)
    if n_rows == 0:
        return out
    try:
        if raw.shape[1] == 0:
            out[:] = ""
        elif (raw == raw[0]).all():
            out[:] = raw[0].tobytes().decode("utf-8")
        else:
            for i in range(n_rows):
                out[i] = raw[i].tobytes().decode("utf-8")
    except UnicodeDecodeError:
        return None
    return out


def decode_records(
    data: bytes | bytearray | memoryview,
    registry: MsgRegistry,
    name: str,
    channel_id: int,
    *,
    offsets: NDArray[np.int64] | None,
    wanted: Sequence[Leaf] | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64], dict[str, NDArray[Any]]] | None:
    """Decode a chunk's messages of one channel at once, or return None.

    Parameters
    ----------
    data : bytes-like
        The decompressed records of a chunk.
    registry, name
        The channel's message type.
    channel_id : int
        The channel.
    offsets : numpy.ndarray of int64, optional
        Offsets of the channel's Message records in ``data``; None if the chunk holds
        nothing but this channel's Message records.
    wanted : sequence of Leaf, optional
        Columns to return (default: all numeric and string leaves).

    Returns
    -------
    tuple or None
        ``(log_time_ns, record_offsets, columns)``, or None if the records are not all of
        one fixed layout (the caller then decodes them one by one). Numeric columns are
        strided views into ``data`` (copy them to release it).
    """
    u8 = np.frombuffer(data, dtype=np.uint8)
    if offsets is None:
        if len(u8) < BODY_OFFSET or u8[0] != Op.MESSAGE:
            return None
        itemsize = 9 + int(u8[1:9].view("<u8")[0])
        if itemsize < BODY_OFFSET or len(u8) % itemsize:
            return None
        first = 0
    else:
        if len(offsets) == 0:
            return None
        first = int(offsets[0])
        if first < 0 or first + 9 > len(u8):
            return None
        itemsize = 9 + int(u8[first + 1 : first + 9].view("<u8")[0])
        if itemsize < BODY_OFFSET or int(offsets.max()) + itemsize > len(u8) or offsets.min() < 0:
            return None
    found = _record_layout(registry, name, u8[first + BODY_OFFSET : first + itemsize], itemsize)
    if found is None:
        return None
    layout, dtype = found
    if offsets is None:
        recs = u8.view(dtype)
        rec_offsets = np.arange(0, len(u8), itemsize, dtype=np.int64)
    else:
        rows = u8[offsets[:, None] + np.arange(itemsize)]
        recs = rows.view(dtype)[:, 0]
        rec_offsets = offsets.astype(np.int64, copy=False)
    ok = (
        (recs["op"] == Op.MESSAGE).all()
        and (recs["len"] == itemsize - 9).all()
        and (recs["ch"] == channel_id).all()
        and (recs["enc"] == _CDR_LE).all()
    )
    for i, (_leaf, _off, n) in enumerate(layout.strings):
        ok = ok and bool((recs[f"l{i}"] == n + 1).all())
    if not ok:
        return None
    want = {leaf.name for leaf in wanted} if wanted is not None else None
    cols: dict[str, NDArray[Any]] = {}
    for i, (leaf, _off) in enumerate(layout.nums):
        if want is not None and leaf.name not in want:
            continue
        col = recs[f"n{i}"]  # a strided view into ``data``: the caller copies it
        cols[leaf.name] = col != 0 if leaf.dtype == np.bool_ else col
    for i, (leaf, _off, n) in enumerate(layout.strings):
        if want is not None and leaf.name not in want:
            continue
        raw = recs[f"s{i}"] if n else np.zeros((len(recs), 0), np.uint8)
        col_or_none = _strings_column(raw, len(recs))
        if col_or_none is None:
            return None
        cols[leaf.name] = col_or_none
    times = recs["log"].astype(np.int64)
    return times, rec_offsets, cols


def check_column(leaf: Leaf, value: Any, n: int, where: str) -> NDArray[Any]:
    """Validate a numeric column given to ``write_columns``; return it as an array.

    Raises
    ------
    MessageEncodeError
        If the shape is not ``(n, *leaf.shape)`` (or a scalar for a scalar leaf), the
        dtype is not numeric (integer or bool for integer fields), or an integer value
        is out of the field's range.
    """
    assert leaf.prim is not None
    arr = np.asarray(value)
    want_shape = (n, *leaf.shape)
    if arr.shape not in (want_shape, ()):
        raise MessageEncodeError(
            f"{where}: column {leaf.name!r} has shape {arr.shape}, expected {want_shape}"
            + (" or a scalar" if not leaf.shape else "")
        )
    if arr.shape == () and leaf.shape:
        raise MessageEncodeError(f"{where}: column {leaf.name!r} needs shape {want_shape}")
    kind = arr.dtype.kind
    prim = leaf.prim
    if prim.kind == "float":
        if kind not in "fiub":
            raise MessageEncodeError(f"{where}: column {leaf.name!r} has dtype {arr.dtype}")
        return arr
    if kind not in "iub":
        raise MessageEncodeError(
            f"{where}: column {leaf.name!r} ({prim.name}) needs integers or bools,"
            f" got dtype {arr.dtype}"
        )
    if prim.kind == "int" and arr.size and kind != "b":
        lo, hi = int(arr.min()), int(arr.max())
        if lo < prim.min_value or hi > prim.max_value:
            raise MessageEncodeError(
                f"{where}: column {leaf.name!r} has values in [{lo}, {hi}], outside"
                f" the range of {prim.name}"
            )
    if prim.kind == "bool" and kind != "b":
        flags: NDArray[np.bool_] = arr != 0
        return flags
    return arr


def encode_records(
    layout: FixedLayout,
    channel_id: int,
    *,
    first_sequence: int,
    log_time_ns: NDArray[np.int64],
    columns: Mapping[str, NDArray[Any]],
    strings: Mapping[str, bytes],
) -> NDArray[np.void]:
    """Build the Message records of ``n`` messages as one structured array.

    Parameters
    ----------
    layout : FixedLayout
        From :func:`layout_for_strings` with ``strings``.
    channel_id : int
        The channel.
    first_sequence : int
        Sequence number of the first message (then +1 each, modulo 2**32).
    log_time_ns : numpy.ndarray of int64, shape (n,)
        Log (and publish) times.
    columns : mapping
        Leaf name -> array of shape ``(n, *leaf.shape)`` or scalar, checked by
        :func:`check_column`; leaves that are left out take their fill value.
    strings : mapping
        Leaf name -> UTF-8 bytes for the string leaves (constant over the records).

    Returns
    -------
    numpy.ndarray
        ``n`` records; ``.tobytes()`` is their MCAP encoding.
    """
    n = len(log_time_ns)
    dtype = record_dtype(layout, BODY_OFFSET + layout.size)
    recs = np.zeros(n, dtype=dtype)
    recs["op"] = Op.MESSAGE
    recs["len"] = dtype.itemsize - 9
    recs["ch"] = channel_id
    recs["seq"] = (np.arange(n, dtype=np.uint64) + np.uint64(first_sequence)) & np.uint64(
        0xFFFFFFFF
    )
    recs["log"] = log_time_ns
    recs["pub"] = log_time_ns
    recs["enc"] = _CDR_LE
    for i, (leaf, _off) in enumerate(layout.nums):
        if leaf.name in columns:
            recs[f"n{i}"] = columns[leaf.name]
        elif leaf.fill != 0:
            recs[f"n{i}"] = leaf.fill
    for i, (leaf, _off, length) in enumerate(layout.strings):
        recs[f"l{i}"] = length + 1
        if length:
            recs[f"s{i}"] = np.frombuffer(strings.get(leaf.name, b""), np.uint8)
    return recs


def _get_path(message: Mapping[str, Any], path: tuple[str, ...]) -> Any:
    value: Any = message
    for key in path:
        value = value[key]
    return value


def columns_from_messages(
    wanted: Sequence[Leaf], messages: Sequence[Mapping[str, Any]]
) -> dict[str, NDArray[Any]]:
    """Assemble columns from generically decoded messages (the fallback path).

    Parameters
    ----------
    wanted : sequence of Leaf
        The columns to build.
    messages : sequence of dict
        Decoded messages.

    Returns
    -------
    dict
        Leaf name -> column, with the same dtypes and shapes as the fast path.
    """
    n = len(messages)
    out: dict[str, NDArray[Any]] = {}
    for leaf in wanted:
        values = [_get_path(m, leaf.path) for m in messages]
        if leaf.kind == "num":
            if leaf.shape:
                out[leaf.name] = (
                    np.stack(values).astype(leaf.dtype, copy=False)
                    if values
                    else np.empty((0, *leaf.shape), leaf.dtype)
                )
            else:
                out[leaf.name] = np.array(values, dtype=leaf.dtype)
        else:
            col = np.empty(n, dtype=object)
            for i, value in enumerate(values):
                col[i] = value
            out[leaf.name] = col
    return out
