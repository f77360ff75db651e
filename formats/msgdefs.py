"""ROS 2 ``.msg`` definitions: parsing, a registry, and schema texts as rosbag2 writes them.

The grammar handled is the ``ros2msg`` subset that message files use::

    # comment
    <type> <name> [<default value>]
    <type> <NAME>=<constant value>

where ``<type>`` is a primitive (``bool byte char int8 uint8 int16 uint16 int32 uint32
int64 uint64 float32 float64 string wstring``, strings optionally bounded as
``string<=N``), a message type (``pkg/Type``, ``pkg/msg/Type`` or ``Type`` of the same
package), optionally followed by ``[N]`` (fixed array), ``[]`` (sequence) or ``[<=N]``
(bounded sequence).

Field names are accepted in the relaxed ROS 1 form ``[A-Za-z][A-Za-z0-9_]*`` so that
foreign logs still read; ``rosidl`` (and Foxglove's parser) only allow lower case, which
every ``shearer_msgs`` type follows (``f_nl`` is the paper's ``F_nl``; see
:func:`strict_name_violations`).

A schema (the MCAP ``ros2msg`` schema data) is the root definition followed by every
dependency, each introduced by a line of 80 ``=`` and a ``MSG: pkg/Type`` line,
depth-first in sorted order of the names as written, each type once
(rosbag2 ``LocalMessageDefinitionSource::get_full_text``).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Literal

from formats.errors import MsgDefError, UnknownMessageTypeError
from formats.stdmsgs import STANDARD_MSGS

__all__ = [
    "PRIMITIVES",
    "Constant",
    "Field",
    "FieldType",
    "MsgDef",
    "MsgRegistry",
    "Primitive",
    "default_registry",
    "normalize_type_name",
    "parse_msg",
    "strict_name_violations",
]

ArrayKind = Literal["scalar", "fixed", "sequence"]
PrimitiveKind = Literal["bool", "int", "float", "string", "wstring"]

#: The separator line between definitions of a schema (80 ``=``).
SEPARATOR = "=" * 80

#: Largest fixed array accepted, in elements (a guard against garbage schemas).
MAX_FIXED_ARRAY = 1 << 24


@dataclass(frozen=True, slots=True)
class Primitive:
    """A primitive ``ros2msg`` type and its CDR / NumPy representation.

    Attributes
    ----------
    name : str
        The ``.msg`` name, e.g. ``"float64"``.
    kind : {"bool", "int", "float", "string", "wstring"}
        Value category.
    size : int
        Size in bytes in CDR (and CDR alignment); 0 for strings.
    struct_char : str
        :mod:`struct` format character (empty for strings).
    dtype : str
        NumPy dtype string without byte order (empty for strings).
    """

    name: str
    kind: PrimitiveKind
    size: int
    struct_char: str
    dtype: str

    @property
    def min_value(self) -> int:
        """Smallest value of an integer type."""
        if self.struct_char.islower():
            return -(1 << (8 * self.size - 1))
        return 0

    @property
    def max_value(self) -> int:
        """Largest value of an integer type."""
        if self.struct_char.islower():
            return (1 << (8 * self.size - 1)) - 1
        return (1 << (8 * self.size)) - 1


# ``byte`` and ``char`` are both octets in ROS 2 (IDL ``octet`` / ``uint8``); they are
# decoded as unsigned integers.
PRIMITIVES: Mapping[str, Primitive] = {
    p.name: p
    for p in (
        Primitive("bool", "bool", 1, "?", "u1"),
        Primitive("byte", "int", 1, "B", "u1"),
        Primitive("char", "int", 1, "B", "u1"),
        Primitive("int8", "int", 1, "b", "i1"),
        Primitive("uint8", "int", 1, "B", "u1"),
        Primitive("int16", "int", 2, "h", "i2"),
        Primitive("uint16", "int", 2, "H", "u2"),
        Primitive("int32", "int", 4, "i", "i4"),
        Primitive("uint32", "int", 4, "I", "u4"),
        Primitive("int64", "int", 8, "q", "i8"),
        Primitive("uint64", "int", 8, "Q", "u8"),
        Primitive("float32", "float", 4, "f", "f4"),
        Primitive("float64", "float", 8, "d", "f8"),
        Primitive("string", "string", 0, "", ""),
        Primitive("wstring", "wstring", 0, "", ""),
    )
}

_NAME = r"[A-Za-z][A-Za-z0-9_]*"
_TYPE_RE = re.compile(
    rf"^(?P<base>{_NAME}(?:/{_NAME}){{0,2}})"
    r"(?:<=(?P<sbound>\d+))?"
    r"(?:\[(?P<abound><=)?(?P<size>\d*)\])?$"
)
_FIELD_NAME_RE = re.compile(rf"^{_NAME}$")
_CONSTANT_RE = re.compile(rf"^(?P<name>{_NAME})\s*=\s*(?P<value>.*)$")
_STRICT_FIELD_RE = re.compile(r"^(?!.*__)(?!.*_$)[a-z][a-z0-9_]*$")


@dataclass(frozen=True, slots=True)
class FieldType:
    """The type of a field.

    Attributes
    ----------
    name : str
        Primitive name (``"float64"``) or full message type name (``"pkg/msg/Type"``).
    written : str
        The type name as written in the ``.msg`` text, without array or bound suffix
        (rosbag2 lists dependencies under these names).
    primitive : Primitive or None
        The primitive, or None for a message type.
    array : {"scalar", "fixed", "sequence"}
        Whether the field is one value, a fixed-size array or a sequence.
    length : int or None
        Array length (``fixed``) or upper bound (bounded ``sequence``).
    string_bound : int or None
        Upper bound of a bounded string, in bytes.
    """

    name: str
    written: str
    primitive: Primitive | None
    array: ArrayKind = "scalar"
    length: int | None = None
    string_bound: int | None = None

    @property
    def is_message(self) -> bool:
        """True for a nested message type."""
        return self.primitive is None

    def describe(self) -> str:
        """The type in ``.msg`` notation, e.g. ``float64[9]``."""
        text = self.name
        if self.string_bound is not None:
            text += f"<={self.string_bound}"
        if self.array == "fixed":
            text += f"[{self.length}]"
        elif self.array == "sequence":
            text += f"[<={self.length}]" if self.length is not None else "[]"
        return text


@dataclass(frozen=True, slots=True)
class Field:
    """A field of a message definition, with its default value (None if not given)."""

    name: str
    type: FieldType
    default: object = None


@dataclass(frozen=True, slots=True)
class Constant:
    """A constant of a message definition (``uint8 KIND_A=1``)."""

    name: str
    type: str
    value: object


@dataclass(frozen=True, slots=True)
class MsgDef:
    """One parsed ``.msg`` definition.

    Attributes
    ----------
    name : str
        Full type name ``pkg/msg/Type``.
    fields : tuple of Field
        Fields in definition order.
    constants : tuple of Constant
        Constants (not serialised).
    text : str
        The original ``.msg`` text.
    """

    name: str
    fields: tuple[Field, ...]
    constants: tuple[Constant, ...]
    text: str

    @property
    def package(self) -> str:
        """The package name."""
        return self.name.split("/", 1)[0]

    def dependencies_as_written(self) -> list[str]:
        """Names of the nested message types as written, sorted, each once."""
        return sorted({f.type.written for f in self.fields if f.type.is_message})


def normalize_type_name(name: str, package: str | None = None) -> str:
    """Return the full ``pkg/msg/Type`` form of a message type name.

    Parameters
    ----------
    name : str
        ``pkg/msg/Type``, ``pkg/Type`` or (with ``package``) ``Type``.
    package : str, optional
        The package to which a bare ``Type`` belongs.

    Returns
    -------
    str
        The full name.

    Raises
    ------
    MsgDefError
        If the name has no package and none is given, or has too many parts.
    """
    parts = name.split("/")
    if len(parts) == 1 and package is not None and parts[0]:
        return f"{package}/msg/{parts[0]}"
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and all(parts):
        return name
    raise MsgDefError(f"message type name {name!r} is not of the form pkg/msg/Type")


def _strip_comment(line: str) -> str:
    quote = ""
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch == "#":
            return line[:i]
    return line


def _parse_scalar(prim: Primitive, text: str, where: str) -> object:
    text = text.strip()
    try:
        if prim.kind == "bool":
            lowered = text.lower()
            if lowered in ("true", "1"):
                return True
            if lowered in ("false", "0"):
                return False
            raise ValueError(text)
        if prim.kind == "int":
            try:
                value = int(text)
            except ValueError:
                value = int(text, 0)
            if not prim.min_value <= value <= prim.max_value:
                raise ValueError(f"{value} out of range of {prim.name}")
            return value
        if prim.kind == "float":
            return float(text)
    except ValueError as err:
        raise MsgDefError(f"{where}: value {text!r} is not a valid {prim.name}") from err
    # strings: quoted or bare
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        quote = text[0]
        return text[1:-1].replace("\\" + quote, quote)
    return text


def _parse_value(ftype: FieldType, text: str, where: str) -> object:
    prim = ftype.primitive
    if prim is None:
        raise MsgDefError(f"{where}: a field of message type cannot have a default value")
    if ftype.array == "scalar":
        return _parse_scalar(prim, text, where)
    text = text.strip()
    if not (text.startswith("[") and text.endswith("]")):
        raise MsgDefError(f"{where}: array default {text!r} must be written as [a, b, ...]")
    inner = text[1:-1].strip()
    items = [_parse_scalar(prim, item, where) for item in inner.split(",")] if inner else []
    if ftype.array == "fixed" and len(items) != ftype.length:
        raise MsgDefError(
            f"{where}: default has {len(items)} elements, the array has {ftype.length}"
        )
    if ftype.length is not None and len(items) > ftype.length:
        raise MsgDefError(f"{where}: default has more than {ftype.length} elements")
    return items


def parse_type(text: str, package: str, where: str = "") -> FieldType:
    """Parse a field type such as ``float64[9]``, ``string<=8`` or ``std_msgs/Header``.

    Parameters
    ----------
    text : str
        The type as written.
    package : str
        The package of the definition (for bare nested type names).
    where : str
        Location for error messages.

    Returns
    -------
    FieldType
        The parsed type.

    Raises
    ------
    MsgDefError
        If the type is malformed.
    """
    match = _TYPE_RE.match(text)
    if match is None:
        raise MsgDefError(f"{where}: {text!r} is not a valid field type")
    base = match["base"]
    prim = PRIMITIVES.get(base)
    sbound = int(match["sbound"]) if match["sbound"] is not None else None
    if sbound is not None and (prim is None or prim.kind not in ("string", "wstring")):
        raise MsgDefError(f"{where}: only strings can be bounded with <=, got {text!r}")
    array: ArrayKind = "scalar"
    length: int | None = None
    if match["size"] is not None:
        size_text = match["size"]
        if match["abound"]:
            if not size_text:
                raise MsgDefError(f"{where}: bounded array {text!r} needs a bound")
            array, length = "sequence", int(size_text)
        elif size_text:
            array, length = "fixed", int(size_text)
            if not 0 < length <= MAX_FIXED_ARRAY:
                raise MsgDefError(
                    f"{where}: fixed array length {length} must be in 1..{MAX_FIXED_ARRAY}"
                )
        else:
            array = "sequence"
    name = base if prim is not None else normalize_type_name(base, package)
    return FieldType(name, base, prim, array, length, sbound)


def parse_msg(name: str, text: str) -> MsgDef:
    """Parse one ``.msg`` definition.

    Parameters
    ----------
    name : str
        The type name (``pkg/msg/Type`` or ``pkg/Type``).
    text : str
        The ``.msg`` text.

    Returns
    -------
    MsgDef
        The definition (nested types are not resolved here).

    Raises
    ------
    MsgDefError
        If a line cannot be parsed or a field name repeats.
    """
    full = normalize_type_name(name)
    package = full.split("/", 1)[0]
    fields: list[Field] = []
    constants: list[Constant] = []
    seen: set[str] = set()
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = _strip_comment(raw.replace("\t", " ")).strip()
        if not line:
            continue
        where = f"{full} line {lineno}"
        parts = line.split(None, 1)
        if len(parts) != 2:
            raise MsgDefError(f"{where}: expected '<type> <name>', got {line!r}")
        type_text, rest = parts
        ftype = parse_type(type_text, package, where)
        const = _CONSTANT_RE.match(rest)
        if const is not None:
            if ftype.primitive is None or ftype.array != "scalar":
                raise MsgDefError(f"{where}: constants must be of a primitive scalar type")
            value = _parse_scalar(ftype.primitive, const["value"], where)
            constants.append(Constant(const["name"], ftype.name, value))
            continue
        name_default = rest.split(None, 1)
        field_name = name_default[0]
        if not _FIELD_NAME_RE.match(field_name):
            raise MsgDefError(f"{where}: {field_name!r} is not a valid field name")
        if field_name in seen:
            raise MsgDefError(f"{where}: field {field_name!r} is defined twice")
        seen.add(field_name)
        default = _parse_value(ftype, name_default[1], where) if len(name_default) == 2 else None
        fields.append(Field(field_name, ftype, default))
    return MsgDef(full, tuple(fields), tuple(constants), text)


def strict_name_violations(msgdef: MsgDef) -> list[str]:
    """Field names that ``rosidl`` would reject (it wants ``[a-z][a-z0-9_]*``).

    Parameters
    ----------
    msgdef : MsgDef
        The definition to check.

    Returns
    -------
    list of str
        The offending field names (empty if all are valid ROS 2 names).
    """
    return [f.name for f in msgdef.fields if not _STRICT_FIELD_RE.match(f.name)]


def split_schema(name: str, text: str) -> Iterator[tuple[str, str]]:
    """Split a concatenated ``ros2msg`` schema into ``(type name, .msg text)`` pairs.

    Parameters
    ----------
    name : str
        The schema name (the root type).
    text : str
        The schema data.

    Yields
    ------
    tuple of (str, str)
        The root first, then every ``MSG:`` section.

    Raises
    ------
    MsgDefError
        If a dependency section lacks its ``MSG: pkg/Type`` line.
    """
    sections = re.split(r"^={3,}[ \t]*\r?$", text, flags=re.MULTILINE)
    yield name, sections[0]
    for section in sections[1:]:
        lines = section.lstrip("\r\n").splitlines()
        head = lines[0].strip() if lines else ""
        if not head.startswith("MSG:"):
            raise MsgDefError(f"schema {name}: a section does not start with 'MSG: pkg/Type'")
        yield head[4:].strip(), "\n".join(lines[1:]) + "\n"


class MsgRegistry:
    """A set of message definitions, looked up by full type name.

    Parameters
    ----------
    defs : iterable of MsgDef, optional
        Initial definitions.
    fallback : MsgRegistry, optional
        Where to look for a type that this registry lacks (used for schemas read from
        files, which fall back to the standard definitions).
    """

    def __init__(self, defs: Iterable[MsgDef] = (), fallback: MsgRegistry | None = None) -> None:
        self._defs: dict[str, MsgDef] = {}
        self._fallback = fallback
        for msgdef in defs:
            self.add(msgdef)

    def add(self, msgdef: MsgDef) -> None:
        """Add (or replace) a definition."""
        self._defs[msgdef.name] = msgdef

    def add_text(self, name: str, text: str) -> MsgDef:
        """Parse and add a ``.msg`` text; return the definition."""
        msgdef = parse_msg(name, text)
        self.add(msgdef)
        return msgdef

    def names(self) -> list[str]:
        """Sorted full names of the definitions held here (without the fallback)."""
        return sorted(self._defs)

    def __contains__(self, name: object) -> bool:
        if not isinstance(name, str):
            return False
        try:
            self.get(name)
        except (UnknownMessageTypeError, MsgDefError):
            return False
        return True

    def get(self, name: str) -> MsgDef:
        """Return the definition of ``name`` (any accepted spelling).

        Raises
        ------
        UnknownMessageTypeError
            If neither this registry nor its fallback defines the type.
        """
        full = normalize_type_name(name)
        found = self._defs.get(full)
        if found is not None:
            return found
        if self._fallback is not None and full in self._fallback:
            return self._fallback.get(full)
        if full.endswith("/msg/Header") and full != "std_msgs/msg/Header":
            # A bare ``Header`` means std_msgs/Header (ROS 1 convention, still seen).
            return self.get("std_msgs/msg/Header")
        known = ", ".join(self.names()) or "none"
        raise UnknownMessageTypeError(f"unknown message type {name!r}; known types: {known}")

    def nested(self, ftype: FieldType) -> MsgDef:
        """The definition of a nested field type."""
        return self.get(ftype.name)

    def check(self, name: str) -> MsgDef:
        """Resolve ``name`` and everything it contains; reject cycles.

        Raises
        ------
        UnknownMessageTypeError
            If a nested type is missing.
        MsgDefError
            If a type contains itself.
        """
        root = self.get(name)
        state: dict[str, bool] = {}

        def visit(msgdef: MsgDef) -> None:
            if state.get(msgdef.name) is False:
                raise MsgDefError(f"message type {msgdef.name} contains itself")
            if msgdef.name in state:
                return
            state[msgdef.name] = False
            for field in msgdef.fields:
                if field.type.is_message:
                    try:
                        visit(self.nested(field.type))
                    except UnknownMessageTypeError as err:
                        raise UnknownMessageTypeError(f"{msgdef.name}.{field.name}: {err}") from err
            state[msgdef.name] = True

        visit(root)
        return root

    def schema_text(self, name: str) -> str:
        """The complete ``ros2msg`` schema of ``name``, as rosbag2 writes it.

        Returns
        -------
        str
            The root text, then each dependency after a separator and ``MSG:`` line.
        """
        self.check(name)
        seen: set[str] = set()

        def append(msgdef: MsgDef) -> str:
            out = msgdef.text
            for dep in msgdef.dependencies_as_written():
                full = normalize_type_name(dep, msgdef.package)
                if full in seen:
                    continue
                seen.add(full)
                out += f"\n{SEPARATOR}\nMSG: {dep}\n" + append(self.get(full))
            return out

        return append(self.get(name))

    @classmethod
    def from_schema(cls, name: str, text: str, fallback: MsgRegistry | None = None) -> MsgRegistry:
        """Parse a concatenated schema into a registry whose root is ``name``.

        Parameters
        ----------
        name : str
            The schema name.
        text : str
            The schema data.
        fallback : MsgRegistry, optional
            Looked up for dependencies the schema lacks (default: none).

        Returns
        -------
        MsgRegistry
            Holding every definition of the schema.

        Raises
        ------
        MsgDefError, UnknownMessageTypeError
            If the schema does not parse or does not resolve.
        """
        registry = cls(fallback=fallback)
        root = normalize_type_name(name)
        for section_name, section_text in split_schema(root, text):
            full = normalize_type_name(section_name)
            if full in registry._defs:
                continue
            registry.add(parse_msg(full, section_text))
        registry.check(root)
        return registry

    def same_definition(self, name: str, other: MsgRegistry, other_name: str) -> bool:
        """True if ``name`` here and ``other_name`` in ``other`` have the same structure.

        Comments, constants and default values are ignored; field names, types, array
        shapes and nested structures must be equal.
        """
        memo: set[tuple[str, str]] = set()

        def same(a: MsgDef, b: MsgDef) -> bool:
            if (a.name, b.name) in memo:
                return True
            memo.add((a.name, b.name))
            if a.name != b.name or len(a.fields) != len(b.fields):
                return False
            for fa, fb in zip(a.fields, b.fields, strict=True):
                ta, tb = fa.type, fb.type
                if (fa.name, ta.name, ta.array, ta.length, ta.string_bound) != (
                    fb.name,
                    tb.name,
                    tb.array,
                    tb.length,
                    tb.string_bound,
                ):
                    return False
                if ta.is_message and not same(self.nested(ta), other.nested(tb)):
                    return False
            return True

        return same(self.get(name), other.get(other_name))


@cache
def default_registry() -> MsgRegistry:
    """The registry of every type our logs use.

    The standard types (``builtin_interfaces/msg/Time``, ``std_msgs/msg/Header``,
    ``geometry_msgs/msg/Vector3``, ``geometry_msgs/msg/Quaternion``,
    ``sensor_msgs/msg/Imu``) with their exact upstream texts, and every
    ``formats/msg/*.msg`` as ``shearer_msgs/msg/<Name>``.

    Returns
    -------
    MsgRegistry
        A shared registry; do not modify it.
    """
    registry = MsgRegistry()
    for name, text in STANDARD_MSGS.items():
        registry.add_text(name, text)
    # Next to this module (works for a source tree, an editable and a wheel install).
    msg_dir = Path(__file__).resolve().parent / "msg"
    for entry in sorted(msg_dir.glob("*.msg")):
        registry.add_text(f"shearer_msgs/msg/{entry.stem}", entry.read_text("utf-8"))
    for name in registry.names():
        registry.check(name)
    return registry
