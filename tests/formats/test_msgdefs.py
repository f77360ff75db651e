"""ros2msg parsing, the registry, and schema texts as rosbag2 writes them."""

from __future__ import annotations

import pytest

from formats import column_names, message_types
from formats.errors import MsgDefError, UnknownMessageTypeError
from formats.msgdefs import (
    SEPARATOR,
    MsgRegistry,
    default_registry,
    parse_msg,
    split_schema,
    strict_name_violations,
)
from formats.stdmsgs import STANDARD_MSGS

SHEARER_TYPES = [
    "ChassisVelocity",
    "Cutter",
    "Event",
    "FacePosition",
    "ForceEstimate",
    "Haulage",
    "Hydraulics",
    "Inclinometer",
    "Strain",
    "TruthForces",
    "TruthState",
]


def test_registry_holds_standard_and_shearer_types() -> None:
    expected = set(STANDARD_MSGS) | {f"shearer_msgs/msg/{n}" for n in SHEARER_TYPES}
    assert set(message_types()) == expected


def test_grammar_fields_arrays_bounds_defaults_constants() -> None:
    text = """\
# a comment line
uint8 KIND_A=1      # constant
string GREETING="hi # not a comment"
float64[9] cov      # fixed array
int32[] samples
string<=8 name "abc"
bool[<=3] flags
geometry_msgs/Vector3 v
Vector3 same_package
float32 w 1.5
"""
    d = parse_msg("geometry_msgs/Test", text)
    assert d.name == "geometry_msgs/msg/Test"
    assert [c.name for c in d.constants] == ["KIND_A", "GREETING"]
    assert d.constants[1].value == "hi # not a comment"
    f = {x.name: x for x in d.fields}
    assert (f["cov"].type.array, f["cov"].type.length) == ("fixed", 9)
    assert (f["samples"].type.array, f["samples"].type.length) == ("sequence", None)
    assert (f["name"].type.string_bound, f["name"].default) == (8, "abc")
    assert (f["flags"].type.array, f["flags"].type.length) == ("sequence", 3)
    assert f["v"].type.name == f["same_package"].type.name == "geometry_msgs/msg/Vector3"
    assert f["w"].default == 1.5
    assert f["cov"].type.describe() == "float64[9]"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("float64", "expected '<type> <name>'"),
        ("float64[x] x", "not a valid field type"),
        ("float64 x\nfloat64 x", "defined twice"),
        ("int8 x 300", "not a valid int8"),
        ("float64[0] x", "fixed array length"),
        ("uint8[] K=1", "constants must be"),
        ("float64 2x", "not a valid field name"),
        ("int32<=3 x", "only strings can be bounded"),
        ("float64[2] x [1.0]", "default has 1 elements"),
    ],
)
def test_grammar_errors(text: str, match: str) -> None:
    with pytest.raises(MsgDefError, match=match):
        parse_msg("pkg/msg/Bad", text)


def test_unknown_type_lists_known_types() -> None:
    with pytest.raises(
        UnknownMessageTypeError, match=r"unknown message type 'x/msg/Nope'.*sensor_msgs/msg/Imu"
    ):
        default_registry().get("x/msg/Nope")
    with pytest.raises(MsgDefError, match="not of the form"):
        default_registry().get("Nope")


def test_unknown_nested_type_names_the_field() -> None:
    reg = MsgRegistry()
    reg.add_text("p/msg/A", "float65 x")  # a bare name is a type of the same package
    with pytest.raises(
        UnknownMessageTypeError, match=r"p/msg/A\.x: unknown message type 'p/msg/float65'"
    ):
        reg.check("p/msg/A")


def test_cycle_is_rejected() -> None:
    reg = MsgRegistry()
    reg.add_text("p/msg/A", "p/B b")
    reg.add_text("p/msg/B", "p/A a")
    with pytest.raises(MsgDefError, match="contains itself"):
        reg.check("p/msg/A")


def test_imu_schema_text_is_rosbag2_layout() -> None:
    text = default_registry().schema_text("sensor_msgs/msg/Imu")
    assert text.startswith(STANDARD_MSGS["sensor_msgs/msg/Imu"])
    # Dependencies depth-first in sorted order of their written names, each once.
    heads = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert heads == [
        "MSG: geometry_msgs/Quaternion",
        "MSG: geometry_msgs/Vector3",
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
    ]
    assert (
        f"\n\n{SEPARATOR}\nMSG: geometry_msgs/Quaternion\n# This represents an orientation" in text
    )
    assert text.count(SEPARATOR) == 4


def test_shearer_schema_has_header_and_time() -> None:
    text = default_registry().schema_text("shearer_msgs/msg/Cutter")
    names = [name for name, _ in split_schema("shearer_msgs/msg/Cutter", text)]
    assert names == ["shearer_msgs/msg/Cutter", "std_msgs/Header", "builtin_interfaces/Time"]


@pytest.mark.parametrize(
    "msgtype", sorted(STANDARD_MSGS) + [f"shearer_msgs/msg/{n}" for n in SHEARER_TYPES]
)
def test_schema_text_parses_back_to_the_same_definition(msgtype: str) -> None:
    reg = default_registry()
    parsed = MsgRegistry.from_schema(msgtype, reg.schema_text(msgtype))
    assert parsed.same_definition(msgtype, reg, msgtype)


def test_same_definition_detects_changes() -> None:
    reg = default_registry()
    other = MsgRegistry.from_schema(
        "shearer_msgs/msg/Cutter",
        reg.schema_text("shearer_msgs/msg/Cutter").replace(
            "float64 torque_right_nm", "float32 torque_right_nm"
        ),
    )
    assert not other.same_definition("shearer_msgs/msg/Cutter", reg, "shearer_msgs/msg/Cutter")


def test_imu_columns() -> None:
    assert column_names("sensor_msgs/msg/Imu") == [
        "header.stamp.sec",
        "header.stamp.nanosec",
        "header.frame_id",
        "orientation.x",
        "orientation.y",
        "orientation.z",
        "orientation.w",
        "orientation_covariance",
        "angular_velocity.x",
        "angular_velocity.y",
        "angular_velocity.z",
        "angular_velocity_covariance",
        "linear_acceleration.x",
        "linear_acceleration.y",
        "linear_acceleration.z",
        "linear_acceleration_covariance",
    ]


def test_field_names_are_valid_ros2_names() -> None:
    reg = default_registry()
    bad = {name: strict_name_violations(reg.get(name)) for name in reg.names()}
    assert not any(bad.values()), bad
