"""Fast protobuf wire encoding of messages whose arrays are packed fixed-width fields.

The packed encoding of a repeated fixed-width field (``double``, ``float``, ``sfixed32``, ...) is
the tag, the byte length and the little-endian array itself; a packed ``bool`` (or an enum with
values below 128) is one byte per element. So a per-robot array is encoded with one numpy
``tobytes()`` instead of one Python call per element. :class:`MessageEncoder` builds such an
encoder from a message descriptor; it produces exactly the bytes of ``SerializeToString()`` of the
generated class (checked by the tests), so every protobuf decoder reads them.

Supported fields: scalar integers, bools and enums (varint), ``double``/``float`` scalars,
strings and bytes, repeated fixed-width numbers, repeated bools and enums (values 0..127), repeated
strings, and sub-messages given as already-encoded bytes.

Every field's encoder is a closure made once per message type; an array already of the field's
type is written with one ``tobytes()``, a string's encoding is remembered (the recorded strings come
from small sets: robot and teacher addresses, node ids). For the per-tick topics,
:meth:`MessageEncoder.positional` gives an encoder of fixed fields from positional values, without
building a dict per message.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from google.protobuf.descriptor import Descriptor, FieldDescriptor

from edlc.record.errors import InvalidRecordError

__all__ = ["MessageEncoder", "encode_varint", "length_delimited"]

_MASK64 = (1 << 64) - 1

_FIXED_DTYPES: dict[int, np.dtype[Any]] = {
    FieldDescriptor.TYPE_DOUBLE: np.dtype("<f8"),
    FieldDescriptor.TYPE_FLOAT: np.dtype("<f4"),
    FieldDescriptor.TYPE_SFIXED32: np.dtype("<i4"),
    FieldDescriptor.TYPE_FIXED32: np.dtype("<u4"),
    FieldDescriptor.TYPE_SFIXED64: np.dtype("<i8"),
    FieldDescriptor.TYPE_FIXED64: np.dtype("<u8"),
}
_VARINT_TYPES = {
    FieldDescriptor.TYPE_INT32,
    FieldDescriptor.TYPE_INT64,
    FieldDescriptor.TYPE_UINT32,
    FieldDescriptor.TYPE_UINT64,
    FieldDescriptor.TYPE_BOOL,
    FieldDescriptor.TYPE_ENUM,
}
_SMALL_VARINTS = [bytes([i]) for i in range(128)]


def encode_varint(value: int) -> bytes:
    """Base-128 varint of a non-negative int (negative ints as their 64-bit two's complement)."""
    if 0 <= value < 128:
        return _SMALL_VARINTS[value]
    if 0 < value < 16384:
        return bytes(((value & 0x7F) | 0x80, value >> 7))
    value &= _MASK64
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def length_delimited(tag: bytes, payload: bytes) -> bytes:
    """A length-delimited field: tag, varint length, payload."""
    return tag + encode_varint(len(payload)) + payload


def _tag(number: int, wire_type: int) -> bytes:
    return encode_varint((number << 3) | wire_type)


Encoder = Callable[[list[bytes], Any], None]
"""Appends the encoding of one field value to a list of byte strings (joined once at the end)."""


def _varint_field(tag: bytes) -> Encoder:
    small = [tag + _SMALL_VARINTS[v] for v in range(128)]  # the whole field, for values < 128

    def enc(parts: list[bytes], value: Any) -> None:
        v = int(value)
        if 0 < v < 128:
            parts.append(small[v])
        elif v:
            parts += (tag, encode_varint(v))

    return enc


def _float_field(tag: bytes, fmt: str) -> Encoder:
    zero = struct.pack(fmt, 0.0)
    pack = struct.Struct(fmt).pack

    def enc(parts: list[bytes], value: Any) -> None:
        raw = pack(float(value))
        if raw != zero:  # proto3 skips +0.0 only (-0.0 differs bitwise and is written)
            parts.append(tag + raw)

    return enc


_CACHE_SIZE = 4096
"""Entries of a field encoder's cache (short strings, array lengths); emptied when full."""


def _string_bytes(tag: bytes, value: Any) -> bytes:
    """The whole field (tag, length, UTF-8); empty for an empty string (proto3: not written)."""
    raw = value.encode() if isinstance(value, str) else bytes(value)
    return tag + encode_varint(len(raw)) + raw if raw else b""


def _string_field(tag: bytes) -> Encoder:
    cache: dict[str, bytes] = {}

    def cached(value: str) -> bytes:
        field = cache.get(value)
        if field is None:
            if len(cache) >= _CACHE_SIZE:
                cache.clear()
            field = cache[value] = _string_bytes(tag, value)
        return field

    def enc(parts: list[bytes], value: Any) -> None:
        short = type(value) is str and len(value) <= 64
        field = cached(value) if short else _string_bytes(tag, value)
        if field:
            parts.append(field)

    return enc


def _message_field(tag: bytes) -> Encoder:
    # A sub-message given as its encoding; None = not set. An empty encoding is still "set".
    def enc(parts: list[bytes], value: Any) -> None:
        raw = bytes(value)
        parts += (tag, encode_varint(len(raw)), raw)

    return enc


def _packed_fixed(tag: bytes, dtype: np.dtype) -> Encoder:
    """A packed array of ``dtype`` (also used for bools: ``dtype`` bool, one byte each)."""
    heads: dict[int, bytes] = {}  # byte length -> tag and length (arrays keep their size)

    def enc(parts: list[bytes], value: Any) -> None:
        if type(value) is np.ndarray and value.dtype is dtype:  # builtin dtypes are singletons
            raw = value.tobytes()  # any layout: the elements in order
        else:
            raw = np.ascontiguousarray(value, dtype=dtype).tobytes()
        n = len(raw)
        if n:
            head = heads.get(n)
            if head is None:
                if len(heads) >= _CACHE_SIZE:
                    heads.clear()
                head = heads[n] = tag + encode_varint(n)
            parts += (head, raw)

    return enc


def _packed_bool(tag: bytes) -> Encoder:
    return _packed_fixed(tag, np.dtype(np.bool_))


def _small_codes(arr: np.ndarray, name: str) -> bytes:
    """The codes as bytes; raises unless every code is in 0..127 (a one-byte varint).

    One-byte arrays are checked on their bytes (``isascii``: all below 128, int8 negatives are
    128..255), without a numpy reduction.
    """
    if arr.dtype.itemsize == 1 and arr.dtype.kind in "iub":
        raw = arr.tobytes()
        if raw.isascii():
            return raw
        lo, hi = arr.min(), arr.max()
    else:
        lo, hi = arr.min(), arr.max()
        if lo >= 0 and hi <= 127:
            return arr.astype(np.uint8).tobytes()
    raise InvalidRecordError(f"{name}: codes must be in 0..127, got {lo}..{hi}")


def _packed_small_enum(tag: bytes, name: str) -> Encoder:
    def enc(parts: list[bytes], value: Any) -> None:
        arr = np.asarray(value)
        if arr.size == 0:
            return
        raw = _small_codes(arr, name)
        parts += (tag, encode_varint(len(raw)), raw)

    return enc


def _repeated_string(tag: bytes) -> Encoder:
    def enc(parts: list[bytes], value: Any) -> None:
        for s in value:
            raw = s.encode() if isinstance(s, str) else bytes(s)
            parts += (tag, encode_varint(len(raw)), raw)

    return enc


def _field_encoder(field: FieldDescriptor) -> Encoder:
    t = field.type
    if field.is_repeated:
        if t in _FIXED_DTYPES:
            return _packed_fixed(_tag(field.number, 2), _FIXED_DTYPES[t])
        if t == FieldDescriptor.TYPE_BOOL:
            return _packed_bool(_tag(field.number, 2))
        if t == FieldDescriptor.TYPE_ENUM:
            return _packed_small_enum(_tag(field.number, 2), field.name)
        if t in (FieldDescriptor.TYPE_STRING, FieldDescriptor.TYPE_BYTES):
            return _repeated_string(_tag(field.number, 2))
        if t == FieldDescriptor.TYPE_MESSAGE:
            return _repeated_string(_tag(field.number, 2))  # items: encoded sub-messages
        raise TypeError(f"unsupported repeated field type {t} of {field.full_name}")
    if t in _VARINT_TYPES:
        return _varint_field(_tag(field.number, 0))
    if t == FieldDescriptor.TYPE_DOUBLE:
        return _float_field(_tag(field.number, 1), "<d")
    if t == FieldDescriptor.TYPE_FLOAT:
        return _float_field(_tag(field.number, 5), "<f")
    if t in (FieldDescriptor.TYPE_STRING, FieldDescriptor.TYPE_BYTES):
        return _string_field(_tag(field.number, 2))
    if t == FieldDescriptor.TYPE_MESSAGE:
        return _message_field(_tag(field.number, 2))
    raise TypeError(f"unsupported field type {t} of {field.full_name}")


def _falsy_is_unset(field: FieldDescriptor) -> bool:
    """Whether a falsy value (0, False, "") of the field is written as nothing.

    True for singular integers, bools, enums and strings; not for floats (-0.0 is written) nor
    for sub-messages (an empty one is set).
    """
    return not field.is_repeated and field.type not in (
        FieldDescriptor.TYPE_DOUBLE,
        FieldDescriptor.TYPE_FLOAT,
        FieldDescriptor.TYPE_MESSAGE,
    )


class MessageEncoder:
    """Encodes one message type from a mapping of field name -> value (numpy arrays for arrays).

    Fields missing from the mapping (or ``None``) are not written, like unset fields. Scalars
    equal to zero and empty arrays are not written either (proto3 implicit presence), so the
    output equals ``SerializeToString()`` of the generated class with the same values.

    Args:
        descriptor: The message descriptor (``MessageClass.DESCRIPTOR``).
    """

    def __init__(self, descriptor: Descriptor) -> None:
        fields = sorted(descriptor.fields, key=lambda f: f.number)
        self.names: tuple[str, ...] = tuple(f.name for f in fields)
        self._name_set = frozenset(self.names)
        self._encoders: tuple[tuple[str, Encoder], ...] = tuple(
            (f.name, _field_encoder(f)) for f in fields
        )
        self._falsy_unset = tuple(_falsy_is_unset(f) for f in fields)

    def positional(self, *names: str) -> Callable[..., bytes]:
        """An encoder of just the fields ``names`` from positional values (``None``: not set).

        The names must be in field-number order (the order of the encoding), so the result of
        ``enc(a, b)`` is ``encode({names[0]: a, names[1]: b})``, without a dict per message.

        Raises:
            InvalidRecordError: An unknown field, or the names out of order.
        """
        if not self._name_set.issuperset(names):
            raise InvalidRecordError(f"unknown fields {sorted(set(names) - self._name_set)}")
        order = [self.names.index(n) for n in names]
        if order != sorted(set(order)):
            raise InvalidRecordError(f"fields {names} are not in field-number order")
        encoders = tuple(self._encoders[i][1] for i in order)
        # A falsy value of these fields is written as nothing: no need to call their encoder.
        falsy_unset = tuple(self._falsy_unset[i] for i in order)

        def encode(*values: Any) -> bytes:
            parts: list[bytes] = []
            for enc, unset, value in zip(encoders, falsy_unset, values, strict=True):
                if value is None or (unset and not value):
                    continue
                enc(parts, value)
            return b"".join(parts)

        return encode

    def encode(self, values: Mapping[str, Any]) -> bytes:
        """Encode the message.

        Args:
            values: Field name -> value; ``None`` or absent means "not set".

        Returns:
            The protobuf encoding.

        Raises:
            InvalidRecordError: A key is not a field of the message, or an enum code is out of
                range.
        """
        if not self._name_set.issuperset(values):
            unknown = sorted(set(values) - self._name_set)
            raise InvalidRecordError(f"unknown fields {unknown}")
        parts: list[bytes] = []
        get = values.get
        for name, enc in self._encoders:
            value = get(name)
            if value is not None:
                enc(parts, value)
        return b"".join(parts)

    def encode_strings(self, name: str, items: Sequence[str]) -> bytes:
        """Encode just the repeated string field ``name`` (to pre-encode a constant table)."""
        for field_name, enc in self._encoders:
            if field_name == name:
                parts: list[bytes] = []
                enc(parts, items)
                return b"".join(parts)
        raise InvalidRecordError(f"unknown field {name!r}")
