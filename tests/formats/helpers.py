"""Hypothesis strategies and comparisons for the formats tests."""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st
from mcap.reader import make_reader

from formats import LogReader
from formats.chunks import load_chunk, walk_records
from formats.columnar import Leaf, leaves
from formats.msgdefs import default_registry
from formats.records import MESSAGE_HEAD, Op

T0_NS = 1_700_000_000_000_000_000  # 2023-11-14T22:13:20Z

#: Every registered message type.
ALL_TYPES = default_registry().names()


def type_leaves(msgtype: str) -> tuple[Leaf, ...]:
    """The columns of a registered type."""
    return leaves(default_registry(), msgtype)


# --- values ---------------------------------------------------------------------------


def _float_strategy(dtype: str) -> st.SearchStrategy[float]:
    width = 32 if dtype == "f4" else 64
    # NaN payloads beyond the default quiet NaN, infinities and -0.0 included.
    payload_nan = struct.unpack("<d", b"\x01\x00\x00\x00\x00\x00\xf8\x7f")[0]
    nans = st.sampled_from([math.nan, -math.nan, payload_nan])
    return st.one_of(st.floats(width=width), nans) if width == 64 else st.floats(width=32)


def leaf_strategy(leaf: Leaf, *, text: bool = True) -> st.SearchStrategy[Any]:
    """Values of one leaf (Python scalars, or arrays for fixed arrays)."""
    prim = leaf.prim
    assert prim is not None
    if leaf.kind == "str":
        alphabet = st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00")
        return st.text(alphabet=alphabet, max_size=12) if text else st.just("")
    if prim.kind == "bool":
        scalar: st.SearchStrategy[Any] = st.booleans()
    elif prim.kind == "int":
        scalar = st.integers(prim.min_value, prim.max_value)
    else:
        scalar = _float_strategy(prim.dtype)
    if leaf.shape:
        return st.lists(scalar, min_size=leaf.shape[0], max_size=leaf.shape[0]).map(
            lambda values: np.array(values, dtype=leaf.dtype)
        )
    return scalar


def nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}``."""
    out: dict[str, Any] = {}
    for name, value in flat.items():
        *parents, last = name.split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value
    return out


@st.composite
def messages(draw: st.DrawFn, msgtype: str) -> dict[str, Any]:
    """A full message of ``msgtype`` (every field given), as a nested dict."""
    flat = {leaf.name: draw(leaf_strategy(leaf)) for leaf in type_leaves(msgtype)}
    if "header.stamp.sec" in flat:  # stamps must be valid ROS times
        flat["header.stamp.sec"] = draw(st.integers(0, 2**31 - 1))
        flat["header.stamp.nanosec"] = draw(st.integers(0, 999_999_999))
    return nest(flat)


@st.composite
def column_sets(draw: st.DrawFn, msgtype: str, n: int) -> dict[str, Any]:
    """Columns for ``write_columns``: arrays for the numbers, one str per string field.

    ``header`` is left to the writer (filled from the times and the channel).
    """
    cols: dict[str, Any] = {}
    for leaf in type_leaves(msgtype):
        if leaf.name.startswith("header."):
            continue
        if leaf.kind == "str":
            cols[leaf.name] = draw(leaf_strategy(leaf))
        elif draw(st.booleans()) or leaf.shape:  # sometimes left out: then zero / default
            values = [draw(leaf_strategy(leaf)) for _ in range(n)]
            cols[leaf.name] = np.array(values, dtype=leaf.dtype).reshape((n, *leaf.shape))
    return cols


# --- comparisons ------------------------------------------------------------------------


def same_value(a: Any, b: Any) -> bool:
    """Equality that compares floats (also NaN, -0.0) and arrays bit for bit."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a_arr, b_arr = np.asarray(a), np.asarray(b)
        if a_arr.dtype.kind == "f" or b_arr.dtype.kind == "f":
            return (
                a_arr.shape == b_arr.shape
                and a_arr.astype("<f8").tobytes() == b_arr.astype("<f8").tobytes()
            )
        return a_arr.shape == b_arr.shape and bool((a_arr == b_arr).all())
    if isinstance(a, float) or isinstance(b, float):
        return struct.pack("<d", float(a)) == struct.pack("<d", float(b))
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return a.keys() == b.keys() and all(same_value(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def ros_to_plain(value: Any) -> Any:
    """An mcap_ros2 decoded message (namespaces, lists, bytes) as dicts and lists."""
    if hasattr(value, "__slots__") and not isinstance(value, (str, bytes)):
        return {k: ros_to_plain(getattr(value, k)) for k in value.__slots__}
    if isinstance(value, bytes):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [ros_to_plain(v) for v in value]
    return value


def plain(value: Any) -> Any:
    """Our decoded message with arrays as lists (to compare with :func:`ros_to_plain`)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain(v) for v in value]
    return value


# --- damaged logs -------------------------------------------------------------------


def log_structure(path: Path) -> dict[str, int]:
    """Byte offsets of interesting places in a log written by make_log."""
    r = LogReader(path)
    chunks = sorted(r._index.chunks, key=lambda c: c.offset)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    size = path.stat().st_size
    footer = size - 8 - 29
    with path.open("rb") as f:
        f.seek(footer + 9)
        summary_start = int.from_bytes(f.read(8), "little")
    c1, c3 = chunks[1], chunks[3]
    return {
        "chunk start": c1.offset,
        "inside magic": 5,
        "inside header": 12,
        "inside a chunk header": c1.offset + 20,
        "inside a chunk": c1.offset + c1.length // 2,
        "after a chunk": c1.offset + c1.length,
        "inside a message index": c1.offset + c1.length + 12,
        "at a chunk start": c3.offset,
        "at the summary": summary_start,
        "inside the summary": summary_start + 50,
        "inside the footer": footer + 10,
        "one byte short": size - 1,
    }


def intact_messages(path: Path, cut: int) -> list[tuple[str, int, dict[str, Any]]]:
    """Messages of the original log that lie in chunks wholly before ``cut``."""
    r = LogReader(path)
    keys: set[tuple[int, int]] = set()
    with path.open("rb") as f:
        for chunk in r._index.chunks:
            if chunk.offset + chunk.length <= cut:
                data = load_chunk(f, chunk, r._index)
                for op, start, _end in walk_records(data, ""):
                    if op == Op.MESSAGE:
                        cid, _seq, t, _pub = MESSAGE_HEAD.unpack_from(data, start)
                        keys.add((cid, t))
    topics = {c.topic: c.id for c in r._index.channels.values()}
    return [m for m in r.messages() if (topics[m[0]], m[1]) in keys]


CUTS = [
    "inside magic",
    "inside header",
    "inside a chunk header",
    "inside a chunk",
    "after a chunk",
    "inside a message index",
    "at a chunk start",
    "at the summary",
    "inside the summary",
    "inside the footer",
    "one byte short",
]
