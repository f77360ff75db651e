r"""Generic CDR (XCDR1, ROS 2) encoder and decoder for any ``ros2msg`` type.

A payload is a 4-byte encapsulation header (``00 01 00 00`` for little-endian CDR,
``00 00 00 00`` for big-endian) followed by the fields in definition order. Each
primitive is aligned to its own size (1, 2, 4 or 8 bytes), counted from the first byte
after the header; a string is a ``uint32`` length that includes a terminating NUL, then
the bytes and the NUL; a sequence is a ``uint32`` count then its elements (aligned only
if there is at least one); a fixed array is its elements; a nested message is its fields
inline. A message without fields holds one ``uint8`` (ROS 2 adds
``structure_needs_at_least_one_member``).

For speed, Python source is generated per type (as rosbags does): runs of fields whose
alignment is known when the code is generated are read or written with one
:class:`struct.Struct`, and fixed arrays with :func:`numpy.frombuffer`.

Decoded values: ``bool``, ``int`` (``byte`` and ``char`` as unsigned 8-bit integers),
``float``, ``str``, nested ``dict``; arrays of numbers or bools as 1-D NumPy arrays;
arrays of strings or messages as lists.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formats.errors import MessageDecodeError, MessageEncodeError, MsgDefError
from formats.msgdefs import Field, FieldType, MsgDef, MsgRegistry, Primitive, default_registry

__all__ = ["Codec", "codec_for", "min_size"]

#: Encapsulation header of little-endian XCDR1 (``CDR_LE``).
CDR_LE_HEADER = b"\x00\x01\x00\x00"

Message = dict[str, Any]
_DecodeFn = Callable[[memoryview, int, int], tuple[Message, int]]
_EncodeFn = Callable[[Mapping[str, Any], bytearray], None]


class _ShortError(Exception):
    """A length or count points past the end of the payload."""


class _Align:
    """What is known at code-generation time about ``pos`` (``pos % mod == res``)."""

    __slots__ = ("mod", "res")

    def __init__(self, mod: int) -> None:
        self.mod = mod
        self.res = 0

    def static_pad(self, size: int) -> int | None:
        if size <= 1:
            return 0
        if self.mod >= size:
            return (-self.res) % size
        return None

    def advance(self, n: int) -> None:
        self.res = (self.res + n) % self.mod

    def aligned(self, size: int) -> None:
        self.mod, self.res = max(size, 1), 0

    def forget(self) -> None:
        self.mod, self.res = 1, 0


def min_size(registry: MsgRegistry, msgdef: MsgDef, _depth: int = 0) -> int:
    """Smallest possible CDR size of a message body, ignoring padding (>= 1).

    Parameters
    ----------
    registry : MsgRegistry
        Where nested types are looked up.
    msgdef : MsgDef
        The type.

    Returns
    -------
    int
        A lower bound of the encoded size in bytes.
    """
    if _depth > 64:
        raise MsgDefError(f"message type {msgdef.name} nests too deeply")
    total = 0
    for fld in msgdef.fields:
        t = fld.type
        if t.array == "sequence":
            total += 4
            continue
        count = t.length if t.array == "fixed" and t.length is not None else 1
        if t.primitive is None:
            total += count * min_size(registry, registry.nested(t), _depth + 1)
        elif t.primitive.size == 0:
            total += 4 * count
        else:
            total += t.primitive.size * count
    return max(total, 1)


@dataclass
class _Group:
    """Fields read or written together with one struct, at statically known offsets."""

    fmt: list[str] = field(default_factory=list)
    size: int = 0
    scalars: list[str] = field(default_factory=list)
    # (variable, offset in group, primitive, count)
    arrays: list[tuple[str, int, Primitive, int]] = field(default_factory=list)

    def pad(self, n: int) -> None:
        if n:
            self.fmt.append(f"{n}x")
            self.size += n

    def empty(self) -> bool:
        return not self.fmt


class _Gen:
    """Shared bookkeeping of generated source: constants, variables, functions."""

    def __init__(self, registry: MsgRegistry, endian: str) -> None:
        self.registry = registry
        self.e = endian
        self.ns: dict[str, Any] = {"_np": np, "_Short": _ShortError, "_str": str}
        self.funcs: list[str] = []
        self.elem_funcs: dict[str, str] = {}
        self._n = 0
        self._consts: dict[tuple[str, str], str] = {}
        self.u32 = self.const_struct("I")

    def fresh(self, prefix: str = "v") -> str:
        self._n += 1
        return f"{prefix}{self._n}"

    def const(self, key: str, kind: str, value: object) -> str:
        name = self._consts.get((kind, key))
        if name is None:
            name = self.fresh(f"_{kind}")
            self._consts[(kind, key)] = name
            self.ns[name] = value
        return name

    def const_struct(self, fmt: str) -> str:
        return self.const(fmt, "S", struct.Struct(self.e + fmt))

    def const_dtype(self, prim: Primitive, endian: str | None = None) -> str:
        code = (endian or self.e) + prim.dtype
        return self.const(code, "D", np.dtype(code))

    def compile(self, entry: str) -> Callable[..., Any]:
        source = "\n\n".join(self.funcs)
        try:
            code = compile(source, f"<cdr {entry}>", "exec")
        except (SyntaxError, ValueError, RecursionError, MemoryError) as err:
            raise MsgDefError(f"cannot generate a codec for {entry}: {err}") from err
        exec(code, self.ns)  # the source is generated from parsed definitions only
        fn: Callable[..., Any] = self.ns[entry]
        return fn


def _check_supported(t: FieldType, where: str) -> None:
    if t.primitive is not None and t.primitive.kind == "wstring":
        raise MsgDefError(f"{where}: wstring fields are not supported")


class _DecoderGen(_Gen):
    """Generates ``def f(buf, pos, end) -> (dict, pos)`` for a message type."""

    def function_for(self, msgdef: MsgDef, name: str, mod: int) -> str:
        lines: list[str] = []
        state = _Align(mod)
        group = _Group()
        expr = self.body(msgdef, lines, state, group, depth=0)
        self.flush(lines, group)
        src = [f"def {name}(buf, pos, end):"]
        src += ["    " + line for line in lines]
        src.append(f"    return {expr}, pos")
        self.funcs.append("\n".join(src))
        return name

    def element(self, msgdef: MsgDef) -> str:
        name = self.elem_funcs.get(msgdef.name)
        if name is None:
            name = self.fresh("_dec_")
            self.elem_funcs[msgdef.name] = name
            self.function_for(msgdef, name, 1)
        return name

    def flush(self, lines: list[str], group: _Group) -> None:
        if group.empty():
            return
        s = self.const_struct("".join(group.fmt))
        if group.scalars:
            targets = ", ".join(group.scalars)
            lines.append(f"{targets}, = {s}.unpack_from(buf, pos)")
        elif group.arrays:
            lines.append(f"{s}.unpack_from(buf, pos)")  # bounds check for the arrays
        for var, off, prim, count in group.arrays:
            if prim.kind == "bool":
                u1 = self.const("u1", "D", np.dtype("u1"))
                lines.append(f"{var} = _np.frombuffer(buf, {u1}, {count}, pos + {off}) != 0")
            else:
                dt = self.const_dtype(prim)
                conv = ".copy()" if self.e == "<" else f".astype({self.const_dtype(prim, '<')})"
                lines.append(f"{var} = _np.frombuffer(buf, {dt}, {count}, pos + {off}){conv}")
        lines.append(f"pos += {group.size}")
        group.fmt.clear()
        group.scalars.clear()
        group.arrays.clear()
        group.size = 0

    def align(self, lines: list[str], group: _Group, state: _Align, size: int) -> None:
        pad = state.static_pad(size)
        if pad is None:
            self.flush(lines, group)
            lines.append(f"pos += (-pos) & {size - 1}")
            state.aligned(size)
        else:
            group.pad(pad)
            state.advance(pad)

    def body(
        self, msgdef: MsgDef, lines: list[str], state: _Align, group: _Group, *, depth: int
    ) -> str:
        if depth > 64:
            raise MsgDefError(f"message type {msgdef.name} nests too deeply")
        if not msgdef.fields:
            group.fmt.append("x")
            group.size += 1
            state.advance(1)
            return "{}"
        entries: list[str] = []
        for fld in msgdef.fields:
            expr = self.field(msgdef, fld, lines, state, group=group, depth=depth)
            entries.append(f"{fld.name!r}: {expr}")
        return "{" + ", ".join(entries) + "}"

    def field(
        self,
        msgdef: MsgDef,
        fld: Field,
        lines: list[str],
        state: _Align,
        *,
        group: _Group,
        depth: int,
    ) -> str:
        t = fld.type
        where = f"{msgdef.name}.{fld.name}"
        _check_supported(t, where)
        prim = t.primitive
        if prim is None and t.array == "scalar":
            return self.body(self.registry.nested(t), lines, state, group, depth=depth + 1)
        if prim is not None and prim.size and t.array in ("scalar", "fixed"):
            self.align(lines, group, state, prim.size)
            var = self.fresh()
            if t.array == "scalar":
                group.fmt.append(prim.struct_char)
                group.scalars.append(var)
                group.size += prim.size
                state.advance(prim.size)
            else:
                count = t.length or 0
                group.arrays.append((var, group.size, prim, count))
                group.pad(count * prim.size)
                state.advance(count * prim.size)
            return var
        # Everything else has a size known only at run time.
        self.flush(lines, group)
        var = self.fresh()
        u32 = self.u32
        if prim is not None and prim.kind == "string" and t.array == "scalar":
            self.align(lines, group, state, 4)
            self.flush(lines, group)
            lines += [
                f"n, = {u32}.unpack_from(buf, pos)",
                "pos += 4",
                "if n > end - pos: raise _Short(n)",
                f"{var} = _str(buf[pos:pos + n - 1], 'utf-8') if n > 1 else ''",
                "pos += n",
            ]
            state.forget()
            return var
        if t.array == "sequence":
            self.align(lines, group, state, 4)
            self.flush(lines, group)
            lines += [f"n, = {u32}.unpack_from(buf, pos)", "pos += 4"]
            state.advance(4)
        else:
            lines.append(f"n = {t.length}")
        if prim is not None and prim.size:
            dt = self.const_dtype(prim)
            pad = state.static_pad(prim.size)
            pad_stmt = f"pos += {pad}" if pad is not None else f"pos += (-pos) & {prim.size - 1}"
            if prim.kind == "bool":
                u1 = self.const("u1", "D", np.dtype("u1"))
                read = f"{var} = _np.frombuffer(buf, {u1}, n, pos) != 0"
            elif self.e == "<":
                read = f"{var} = _np.frombuffer(buf, {dt}, n, pos).copy()"
            else:
                le = self.const_dtype(prim, "<")
                read = f"{var} = _np.frombuffer(buf, {dt}, n, pos).astype({le})"
            empty = self.const_dtype(prim, "<")
            lines += [
                "if n:",
                f"    {pad_stmt}",
                f"    if n * {prim.size} > end - pos: raise _Short(n)",
                f"    {read}",
                f"    pos += n * {prim.size}",
                "else:",
                f"    {var} = _np.empty(0, {empty if prim.kind != 'bool' else 'bool'})",
            ]
        elif prim is not None:  # strings
            lines += [
                "if n * 4 > end - pos: raise _Short(n)",
                f"{var} = []",
                "for _ in range(n):",
                "    pos += (-pos) & 3",
                f"    k, = {u32}.unpack_from(buf, pos)",
                "    pos += 4",
                "    if k > end - pos: raise _Short(k)",
                f"    {var}.append(_str(buf[pos:pos + k - 1], 'utf-8') if k > 1 else '')",
                "    pos += k",
            ]
        else:
            nested = self.registry.nested(t)
            fn = self.element(nested)
            least = min_size(self.registry, nested)
            lines += [
                f"if n * {least} > end - pos: raise _Short(n)",
                f"{var} = []",
                "for _ in range(n):",
                f"    item, pos = {fn}(buf, pos, end)",
                f"    {var}.append(item)",
            ]
        state.forget()
        return var


_MISSING = object()


def _as_array(value: Any, prim: Primitive, length: int | None, fixed: bool) -> NDArray[Any]:
    """Convert an array-like to a little-endian array of ``prim``, checking kind and range."""
    if isinstance(value, (bytes, bytearray, memoryview)) and prim.dtype == "u1":
        arr: NDArray[Any] = np.frombuffer(value, np.uint8)
    else:
        arr = np.asarray(value)
    if arr.ndim != 1:
        raise TypeError(f"expected a 1-D array, got shape {arr.shape}")
    if fixed and arr.shape[0] != length:
        raise ValueError(f"expected {length} elements, got {arr.shape[0]}")
    if not fixed and length is not None and arr.shape[0] > length:
        raise ValueError(f"expected at most {length} elements, got {arr.shape[0]}")
    target = np.dtype("<" + prim.dtype)
    if arr.size == 0:
        return np.empty(0, target)
    kind = arr.dtype.kind
    if prim.kind == "float":
        if kind not in "fiub":
            raise TypeError(f"expected numbers, got dtype {arr.dtype}")
    elif prim.kind == "int":
        if kind not in "iub":
            raise TypeError(f"expected integers, got dtype {arr.dtype}")
        lo, hi = (int(arr.min()), int(arr.max())) if kind != "b" else (0, 1)
        if lo < prim.min_value or hi > prim.max_value:
            raise ValueError(f"values outside the range of {prim.name}")
    elif prim.kind == "bool" and (
        kind not in "biu" or (kind != "b" and not np.isin(arr, (0, 1)).all())
    ):
        raise TypeError(f"expected booleans, got dtype {arr.dtype}")
    return arr.astype(target, copy=False)


def _as_str_bytes(value: Any, bound: int | None) -> bytes:
    if not isinstance(value, str):
        raise TypeError(f"expected str, got {type(value).__name__}")
    data = value.encode("utf-8")
    if b"\x00" in data:
        raise ValueError("strings must not contain NUL characters")
    if bound is not None and len(data) > bound:
        raise ValueError(f"string longer than its bound of {bound} bytes")
    return data


def _zero_value(t: FieldType, default: object) -> Any:
    """The value of a field that the caller left out: its default, else zero.

    Returns None where a literal in the generated code does (scalars, sequences).
    """
    if default is not None:
        if isinstance(default, list) and t.primitive is not None:
            return np.asarray(default, dtype="<" + t.primitive.dtype)
        return default
    if t.array == "fixed":
        count = t.length or 0
        if t.primitive is None:
            return tuple({} for _ in range(count))
        if t.primitive.size:
            return np.zeros(count, dtype="<" + t.primitive.dtype)
        return ("",) * count
    return None


class _EncoderGen(_Gen):
    """Generates ``def f(m, out) -> None`` that appends a message body to ``out``."""

    def __init__(self, registry: MsgRegistry) -> None:
        super().__init__(registry, "<")
        self.ns.update(
            _as_array=_as_array,
            _as_str=_as_str_bytes,
            _MISSING=_MISSING,
            _EMPTY={},
            _Z=bytes(8),
        )

    def function_for(self, msgdef: MsgDef, name: str, mod: int) -> str:
        lines: list[str] = []
        state = _Align(mod)
        group: _WGroup = _WGroup()
        self.body(msgdef, "m", lines, state=state, group=group, depth=0)
        self.flush(lines, group)
        src = [f"def {name}(m, out):"]
        src += ["    " + line for line in lines] or ["    pass"]
        self.funcs.append("\n".join(src))
        return name

    def element(self, msgdef: MsgDef) -> str:
        name = self.elem_funcs.get(msgdef.name)
        if name is None:
            name = self.fresh("_enc_")
            self.elem_funcs[msgdef.name] = name
            self.function_for(msgdef, name, 1)
        return name

    def flush(self, lines: list[str], group: _WGroup) -> None:
        if not group.fmt:
            return
        s = self.const_struct("".join(group.fmt))
        lines.append(f"out += {s}.pack({', '.join(group.values)})")
        group.fmt.clear()
        group.values.clear()

    def align(self, lines: list[str], group: _WGroup, state: _Align, size: int) -> None:
        pad = state.static_pad(size)
        if pad is None:
            self.flush(lines, group)
            lines.append(f"out += _Z[:(4 - len(out)) & {size - 1}]")
            state.aligned(size)
        else:
            if pad:
                group.fmt.append(f"{pad}x")
            state.advance(pad)

    def body(
        self,
        msgdef: MsgDef,
        src: str,
        lines: list[str],
        *,
        state: _Align,
        group: _WGroup,
        depth: int,
    ) -> None:
        if depth > 64:
            raise MsgDefError(f"message type {msgdef.name} nests too deeply")
        known = self.const(msgdef.name, "K", frozenset(f.name for f in msgdef.fields))
        lines.append(f"if not {known}.issuperset({src}): raise KeyError({src}.keys() - {known})")
        if not msgdef.fields:
            group.fmt.append("x")
            state.advance(1)
            return
        for fld in msgdef.fields:
            self.field(msgdef, fld, src, lines, state=state, group=group, depth=depth)

    def default_expr(self, t: FieldType, fld: Field) -> str:
        zero = _zero_value(t, fld.default)
        if zero is None:
            if t.array != "scalar":
                return "()"
            assert t.primitive is not None
            kind = t.primitive.kind
            return {"bool": "False", "int": "0", "float": "0.0"}.get(kind, "''")
        return self.const(repr((t.name, zero)), "V", zero)

    def field(
        self,
        msgdef: MsgDef,
        fld: Field,
        src: str,
        lines: list[str],
        *,
        state: _Align,
        group: _WGroup,
        depth: int,
    ) -> None:
        t = fld.type
        _check_supported(t, f"{msgdef.name}.{fld.name}")
        prim = t.primitive
        if prim is None and t.array == "scalar":
            var = self.fresh("m")
            lines.append(f"{var} = {src}.get({fld.name!r}, _EMPTY)")
            self.body(
                self.registry.nested(t), var, lines, state=state, group=group, depth=depth + 1
            )
            return
        get = f"{src}.get({fld.name!r}, {self.default_expr(t, fld)})"
        if prim is not None and prim.size and t.array == "scalar":
            self.align(lines, group, state, prim.size)
            group.fmt.append(prim.struct_char)
            group.values.append(get)
            state.advance(prim.size)
            return
        if prim is not None and prim.size and t.array == "fixed":
            self.align(lines, group, state, prim.size)
            self.flush(lines, group)
            p = self.const(prim.name, "P", prim)
            lines.append(f"out += _as_array({get}, {p}, {t.length}, True).tobytes()")
            state.advance((t.length or 0) * prim.size)
            return
        self.flush(lines, group)
        var = self.fresh()
        if prim is not None and prim.kind == "string" and t.array == "scalar":
            self.align(lines, group, state, 4)
            self.flush(lines, group)
            lines += [
                f"{var} = _as_str({get}, {t.string_bound})",
                f"out += {self.u32}.pack(len({var}) + 1)",
                f"out += {var}",
                "out += b'\\x00'",
            ]
            state.forget()
            return
        if prim is not None and prim.size:  # numeric sequence
            p = self.const(prim.name, "P", prim)
            self.align(lines, group, state, 4)
            self.flush(lines, group)
            lines += [
                f"{var} = _as_array({get}, {p}, {t.length}, False)",
                f"out += {self.u32}.pack(len({var}))",
                f"if len({var}):",
                f"    out += _Z[:(4 - len(out)) & {prim.size - 1}]",
                f"    out += {var}.tobytes()",
            ]
            state.forget()
            return
        # Sequences and fixed arrays of strings or messages.
        lines.append(f"{var} = {get}")
        lines.append(f"if isinstance({var}, (str, bytes, Mapping)): raise TypeError('not a list')")
        self.ns["Mapping"] = Mapping
        if t.array == "sequence":
            self.align(lines, group, state, 4)
            self.flush(lines, group)
            lines.append(f"{var} = list({var})")
            if t.length is not None:
                lines.append(f"if len({var}) > {t.length}: raise ValueError('too many elements')")
            lines.append(f"out += {self.u32}.pack(len({var}))")
        else:
            lines.append(f"{var} = list({var})")
            lines.append(f"if len({var}) != {t.length}: raise ValueError('wrong array length')")
        if prim is not None:
            lines += [
                f"for item in {var}:",
                "    b = _as_str(item, " + str(t.string_bound) + ")",
                "    out += _Z[:(4 - len(out)) & 3]",
                f"    out += {self.u32}.pack(len(b) + 1)",
                "    out += b",
                "    out += b'\\x00'",
            ]
        else:
            fn = self.element(self.registry.nested(t))
            lines += [f"for item in {var}:", f"    {fn}(item, out)"]
        state.forget()


@dataclass
class _WGroup:
    fmt: list[str] = field(default_factory=list)
    values: list[str] = field(default_factory=list)


def _describe_path(path: tuple[str, ...]) -> str:
    return ".".join(path) if path else "<message>"


def _diagnose(registry: MsgRegistry, msgdef: MsgDef, value: Any, path: tuple[str, ...]) -> str:
    """Find the first field of ``value`` that does not fit ``msgdef``; describe it."""
    if not isinstance(value, Mapping):
        return f"{_describe_path(path)}: expected a mapping, got {type(value).__name__}"
    known = {f.name for f in msgdef.fields}
    extra = sorted(str(k) for k in value if k not in known)
    if extra:
        return (
            f"{_describe_path(path)}: unknown field(s) {', '.join(extra)} for {msgdef.name};"
            f" fields are {', '.join(sorted(known))}"
        )
    for fld in msgdef.fields:
        if fld.name not in value:
            continue
        v = value[fld.name]
        t = fld.type
        here = (*path, fld.name)
        where = _describe_path(here)
        prim = t.primitive
        if prim is None:
            nested = registry.nested(t)
            if t.array == "scalar":
                found = _diagnose(registry, nested, v, here)
                if found:
                    return found
                continue
            if isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__len__"):
                return f"{where}: expected a list of {nested.name}, got {type(v).__name__}"
            for i, item in enumerate(v):
                found = _diagnose(registry, nested, item, (*path, f"{fld.name}[{i}]"))
                if found:
                    return found
            continue
        try:
            if prim.kind == "string":
                items = [v] if t.array == "scalar" else list(v)
                for item in items:
                    _as_str_bytes(item, t.string_bound)
            elif t.array == "scalar":
                struct.pack("<" + prim.struct_char, v)
            else:
                _as_array(v, prim, t.length, t.array == "fixed")
        except (TypeError, ValueError, struct.error, OverflowError) as err:
            return f"{where} ({t.describe()}): {err} (value {v!r:.60})"
    return ""


class Codec:
    """Encoder and decoder of one ``ros2msg`` type to and from CDR payloads.

    Parameters
    ----------
    registry : MsgRegistry
        Where the type and its nested types are defined.
    name : str
        The full type name.

    Raises
    ------
    MsgDefError, UnknownMessageTypeError
        If the type does not resolve or uses an unsupported feature (``wstring``).
    """

    def __init__(self, registry: MsgRegistry, name: str) -> None:
        self.registry = registry
        self.msgdef = registry.check(name)
        self.name = self.msgdef.name
        self._decoders: dict[str, _DecodeFn] = {}
        self._decoders["<"] = self._build_decoder("<")
        gen = _EncoderGen(registry)
        gen.function_for(self.msgdef, "encode", 8)
        self._encode: _EncodeFn = gen.compile("encode")

    def _build_decoder(self, endian: str) -> _DecodeFn:
        gen = _DecoderGen(self.registry, endian)
        gen.function_for(self.msgdef, "decode", 8)
        fn: _DecodeFn = gen.compile("decode")
        return fn

    def decode(self, payload: bytes | bytearray | memoryview) -> Message:
        """Decode one CDR payload (with its encapsulation header).

        Parameters
        ----------
        payload : bytes-like
            The message data of an MCAP message record.

        Returns
        -------
        dict
            Field name -> value (see the module docstring).

        Raises
        ------
        MessageDecodeError
            If the header is not plain CDR or the payload does not fit the type.
        """
        mv = memoryview(payload)
        if len(mv) < 4 or mv[0] != 0 or mv[1] not in (0, 1):
            head = bytes(mv[:4]).hex(" ")
            raise MessageDecodeError(
                f"{self.name}: payload does not start with a plain CDR header"
                f" (expected 00 01 00 00, found {head or 'nothing'})"
            )
        endian = "<" if mv[1] == 1 else ">"
        fn = self._decoders.get(endian)
        if fn is None:
            fn = self._decoders[endian] = self._build_decoder(endian)
        body = mv[4:]
        try:
            value, _ = fn(body, 0, len(body))
        except _ShortError as err:
            raise MessageDecodeError(
                f"{self.name}: a length or count ({err}) points past the end of the"
                f" {len(mv)}-byte payload"
            ) from err
        except (struct.error, ValueError, UnicodeDecodeError, IndexError, OverflowError) as err:
            raise MessageDecodeError(
                f"{self.name}: {len(mv)}-byte payload does not decode: {err}"
            ) from err
        return value

    def encode(self, message: Mapping[str, Any]) -> bytes:
        """Encode a message as a little-endian CDR payload (with header).

        Missing fields take their ``.msg`` default, or zero, ``""``, empty.

        Parameters
        ----------
        message : mapping
            Field name -> value; nested messages as mappings.

        Returns
        -------
        bytes
            The payload.

        Raises
        ------
        MessageEncodeError
            Naming the first field that does not fit (unknown field, wrong type, value
            out of range, wrong array length).
        """
        out = bytearray(CDR_LE_HEADER)
        try:
            self._encode(message, out)
        except (
            TypeError,
            ValueError,
            KeyError,
            AttributeError,
            struct.error,
            OverflowError,
        ) as err:
            detail = _diagnose(self.registry, self.msgdef, message, ()) or str(err)
            raise MessageEncodeError(f"{self.name}: {detail}") from err
        return bytes(out)


@cache
def _cached_codec(schema_key: tuple[str, str]) -> Codec:
    name, text = schema_key
    registry = MsgRegistry.from_schema(name, text, fallback=default_registry())
    return Codec(registry, name)


def codec_for(name: str, schema_text: str | None = None) -> Codec:
    """A (cached) codec for a type of the default registry or of a schema text.

    Parameters
    ----------
    name : str
        The type name.
    schema_text : str, optional
        A concatenated ``ros2msg`` schema; if None, the default registry is used.

    Returns
    -------
    Codec
        Shared codec.
    """
    if schema_text is None:
        return _cached_default_codec(name, id(default_registry()))
    return _cached_codec((name, schema_text))


@cache
def _cached_default_codec(name: str, _registry_id: int) -> Codec:
    return Codec(default_registry(), name)
