"""The encoding of one ``edlc.TeacherMessage`` (an item of ``/messages``), written out by hand.

The generic :meth:`~edlc.record._wire.MessageEncoder.positional` encoder calls one closure per
field; a tick's teacher messages are a few items of eleven mostly-zero scalars, so here each field
is one test and, when set, one append of precomputed bytes. The result is the bytes of
``TeacherMessage.SerializeToString()`` (the tests check it): fields in number order, zeros, False
and empty strings not written, ``-0.0`` written, integers as varints (negatives as 64-bit two's
complement), the strings remembered (they are robot and teacher addresses and node ids).
"""

from __future__ import annotations

import struct
from typing import Any

from google.protobuf.descriptor import FieldDescriptor

from edlc.record._wire import encode_varint
from edlc.record.schemas import TeacherMessage

__all__ = ["encode_teacher_message"]

_CACHE_SIZE = 4096
"""Distinct strings remembered per string field (the cache is emptied when full)."""


def _tag(name: str) -> bytes:
    field = TeacherMessage.DESCRIPTOR.fields_by_name[name]
    if field.type in (FieldDescriptor.TYPE_STRING, FieldDescriptor.TYPE_BYTES):
        wire = 2
    elif field.type == FieldDescriptor.TYPE_DOUBLE:
        wire = 1
    else:
        wire = 0
    return encode_varint(field.number << 3 | wire)


def _small(name: str) -> tuple[bytes, list[bytes]]:
    """The tag of an integer field, and the whole field for each value 0..127."""
    tag = _tag(name)
    return tag, [tag + bytes((v,)) for v in range(128)]


_KIND, _ENTRIES, _CORRUPTED, _DROPPED, _SAMPLES, _ACCEPTED = (
    _small(n) for n in ("kind", "entries", "corrupted", "dropped", "samples", "accepted")
)
_EXPECTED_REWARD, _EPSILON = _tag("expected_reward"), _tag("epsilon")
_STRING_TAGS = {name: _tag(name) for name in ("sender", "receiver", "node")}
_STRINGS: dict[str, dict[str, bytes]] = {name: {} for name in _STRING_TAGS}
_DOUBLE = struct.Struct("<d").pack
_ZERO = _DOUBLE(0.0)


def _varint(field: tuple[bytes, list[bytes]], value: Any) -> bytes:
    """The field of an integer (``b""`` for 0)."""
    v = int(value)
    if 0 <= v < 128:
        return field[1][v] if v else b""
    return field[0] + encode_varint(v)


def _double(tag: bytes, value: Any) -> bytes:
    raw = _DOUBLE(float(value))
    return b"" if raw == _ZERO else tag + raw


def _string(name: str, value: Any) -> bytes:
    cache = _STRINGS[name]
    field = cache.get(value) if type(value) is str else None
    if field is None:
        raw = value.encode() if isinstance(value, str) else bytes(value)
        tag = _STRING_TAGS[name]
        field = tag + encode_varint(len(raw)) + raw if raw else b""
        if type(value) is str and len(value) <= 64:
            if len(cache) >= _CACHE_SIZE:
                cache.clear()
            cache[value] = field
    return field


def encode_teacher_message(
    kind: Any,
    sender: Any,
    receiver: Any,
    entries: Any,
    corrupted: Any,
    dropped: Any,
    expected_reward: Any,
    epsilon: Any,
    samples: Any,
    accepted: Any,
    node: Any,
) -> bytes:
    """The encoding of one ``edlc.TeacherMessage`` (arguments: its fields, in number order)."""
    return b"".join(
        (
            _varint(_KIND, kind) if kind else b"",
            _string("sender", sender) if sender else b"",
            _string("receiver", receiver) if receiver else b"",
            _varint(_ENTRIES, entries) if entries else b"",
            _varint(_CORRUPTED, corrupted) if corrupted else b"",
            _varint(_DROPPED, dropped) if dropped else b"",
            _double(_EXPECTED_REWARD, expected_reward),
            _double(_EPSILON, epsilon),
            _varint(_SAMPLES, samples) if samples else b"",
            _varint(_ACCEPTED, accepted) if accepted else b"",
            _string("node", node) if node else b"",
        )
    )
