"""The generic CDR codec, cross-checked byte for byte against mcap_ros2's."""

from __future__ import annotations

import contextlib
import struct
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from formats.cdr import Codec
from formats.errors import MessageDecodeError, MessageEncodeError, MsgDefError
from formats.msgdefs import MsgRegistry

from .helpers import plain, ros_to_plain, same_value

SINK = """\
bool b
byte y
char c
int8 i8
uint8 u8
int16 i16
uint16 u16
int32 i32
uint32 u32
int64 i64
uint64 u64
float32 f32
float64 f64
string s
float64[3] fa
uint8[] ua
int16[] ia
string[] sa
Inner inner
Inner[] inners
Inner[2] inner_pair
string<=5 bs
float32[] fs
bool[2] bools
Empty empty
int64 tail
"""
INNER = "uint8 a\nfloat64 x\nstring label\n"
SCHEMA = f"{SINK}\n{'=' * 80}\nMSG: p/Inner\n{INNER}\n{'=' * 80}\nMSG: p/Empty\n"


@pytest.fixture(scope="module")
def sink() -> Codec:
    return Codec(MsgRegistry.from_schema("p/msg/Sink", SCHEMA), "p/msg/Sink")


text = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=9)


def ints(bits: int, signed: bool) -> st.SearchStrategy[int]:
    return (
        st.integers(-(1 << (bits - 1)), (1 << (bits - 1)) - 1)
        if signed
        else st.integers(0, (1 << bits) - 1)
    )


inner = st.fixed_dictionaries({"a": ints(8, False), "x": st.floats(), "label": text})
sink_messages = st.fixed_dictionaries(
    {
        "b": st.booleans(),
        "y": ints(8, False),
        "c": st.integers(0, 127),  # mcap_ros2 decodes char as int8
        "i8": ints(8, True),
        "u8": ints(8, False),
        "i16": ints(16, True),
        "u16": ints(16, False),
        "i32": ints(32, True),
        "u32": ints(32, False),
        "i64": ints(64, True),
        "u64": ints(64, False),
        "f32": st.floats(width=32, allow_nan=False),
        "f64": st.floats(),
        "s": text,
        "fa": st.lists(st.floats(), min_size=3, max_size=3),
        "ua": st.lists(ints(8, False), max_size=5),
        "ia": st.lists(ints(16, True), max_size=5),
        "sa": st.lists(text, max_size=3),
        "inner": inner,
        "inners": st.lists(inner, max_size=3),
        "inner_pair": st.lists(inner, min_size=2, max_size=2),
        "bs": st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=5),
        "fs": st.lists(st.floats(width=32, allow_nan=False), max_size=4),
        "bools": st.lists(st.booleans(), min_size=2, max_size=2),
        "empty": st.just({}),
        "tail": ints(64, True),
    }
)


@settings(max_examples=150, deadline=None)
@given(sink_messages)
def test_encoding_matches_mcap_ros2_byte_for_byte(sink: Codec, msg: dict[str, Any]) -> None:
    ours = sink.encode(msg)
    theirs = serialize_dynamic("p/msg/Sink", SCHEMA)["p/msg/Sink"](msg)
    assert ours == theirs
    decoded = sink.decode(ours)
    assert same_value(plain(decoded), msg)
    ros = generate_dynamic("p/msg/Sink", SCHEMA)["p/msg/Sink"](ours)
    assert same_value(ros_to_plain(ros), plain(decoded))


def test_decoded_types(sink: Codec) -> None:
    d = sink.decode(
        sink.encode({"fa": [1, 2, 3], "ua": b"\x01\x02", "sa": ["x"], "bools": [True, False]})
    )
    assert d["fa"].dtype == np.float64 and d["fa"].tolist() == [1.0, 2.0, 3.0]
    assert d["ua"].dtype == np.uint8 and d["ua"].tolist() == [1, 2]
    assert d["bools"].dtype == np.bool_ and d["bools"].tolist() == [True, False]
    assert d["sa"] == ["x"] and d["inner_pair"] == [{"a": 0, "x": 0.0, "label": ""}] * 2
    assert d["fs"].dtype == np.float32 and d["empty"] == {}


def test_defaults_fill_missing_fields() -> None:
    reg = MsgRegistry.from_schema("q/msg/D", "float64 w 1\nint32[2] pair [3, 4]\nstring s 'x'\n")
    d = Codec(reg, "q/msg/D").decode(Codec(reg, "q/msg/D").encode({}))
    assert d["w"] == 1.0 and d["pair"].tolist() == [3, 4] and d["s"] == "x"


def test_every_truncation_of_a_payload_is_a_decode_error(sink: Codec) -> None:
    payload = sink.encode(
        {"s": "hello", "ua": [1, 2, 3], "sa": ["a", "bb"], "inners": [{"label": "z"}], "fs": [1.0]}
    )
    for n in range(len(payload) - 1):  # the last byte is the padding-free tail of `tail`
        with pytest.raises(MessageDecodeError, match="p/msg/Sink"):
            sink.decode(payload[:n])


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_garbage_decodes_or_raises_decode_error(sink: Codec, garbage: bytes) -> None:
    with contextlib.suppress(MessageDecodeError):
        sink.decode(b"\x00\x01\x00\x00" + garbage)


def test_huge_counts_do_not_allocate_or_loop(sink: Codec) -> None:
    reg = MsgRegistry.from_schema("q/msg/S", "string[] many\n")
    with pytest.raises(MessageDecodeError, match="points past the end"):
        Codec(reg, "q/msg/S").decode(b"\x00\x01\x00\x00" + struct.pack("<I", 2**32 - 1))


def test_big_endian_payload() -> None:
    reg = MsgRegistry.from_schema("q/msg/B", "uint16 a\nfloat64 x\nint32[] v\n")
    payload = b"\x00\x00\x00\x00" + struct.pack(">H6xdI", 7, 2.5, 2) + struct.pack(">ii", -1, 5)
    d = Codec(reg, "q/msg/B").decode(payload)
    assert (d["a"], d["x"], d["v"].tolist(), d["v"].dtype.str) == (7, 2.5, [-1, 5], "<i4")


@pytest.mark.parametrize(
    "header", [b"", b"\x00", b"\x00\x02\x00\x00", b"\x01\x01\x00\x00", b"\x00\x07\x00\x00"]
)
def test_bad_encapsulation_header(header: bytes) -> None:
    reg = MsgRegistry.from_schema("q/msg/B", "uint8 a\n")
    with pytest.raises(MessageDecodeError, match="plain CDR header"):
        Codec(reg, "q/msg/B").decode(header + b"\x01")


@pytest.mark.parametrize(
    ("msg", "match"),
    [
        ({"nope": 1}, r"unknown field\(s\) nope"),
        ({"i32": "x"}, r"i32 \(int32\): required argument is not an integer"),
        ({"u8": 256}, r"u8 \(uint8\)"),
        ({"fa": [1.0, 2.0]}, r"fa \(float64\[3\]\): expected 3 elements"),
        ({"ia": [1.5]}, r"ia \(int16\[\]\): expected integers"),
        ({"ia": [70000]}, r"ia \(int16\[\]\): values outside the range"),
        ({"s": "a\x00b"}, r"s \(string\): strings must not contain NUL"),
        ({"bs": "toolong"}, r"bs \(string<=5\): string longer than its bound"),
        ({"inner": 3}, r"inner: expected a mapping, got int"),
        ({"inners": [{"a": -1}]}, r"inners\[0\]\.a \(uint8\)"),
        ({"inner_pair": [{}]}, r"wrong array length|expected 2"),
    ],
)
def test_encode_errors_name_the_field(sink: Codec, msg: dict[str, Any], match: str) -> None:
    with pytest.raises(MessageEncodeError, match=match):
        sink.encode(msg)


def test_wstring_is_rejected_when_building_a_codec() -> None:
    with pytest.raises(MsgDefError, match="wstring fields are not supported"):
        Codec(MsgRegistry.from_schema("q/msg/W", "wstring w\n"), "q/msg/W")
