"""Many messages of one topic encoded in one compiled call (the per-tick topics of a window).

A recorded run in compiled segments (:mod:`edlc.experiment.segments`) keeps each tick's rows and
writes a window of ticks at once. :func:`encode_payloads` encodes the payloads of ``M`` messages
of one layout: per message its integer scalars (written as varints, left out when 0, as proto3
does) and its fields, each a run of bytes per message: a packed repeated field (its tag, the
varint length and the bytes: a fixed-width array's little-endian bytes, one byte per bool or
small enum; left out when empty) or, with tag 0, bytes copied as they are (a constant or a
sub-message already encoded). In field number order that is exactly ``SerializeToString()``
(``tests/record/test_bulk_write.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from edlc._jit import njit

__all__ = [
    "encode_payloads",
    "encode_teacher_messages",
    "payload_bound",
    "teacher_messages_bound",
]


@njit(inline="always")
def _varint(out: Any, pos: int, value: int) -> int:
    """Base-128 varint of a non-negative ``value`` at ``out[pos]``; the position after it."""
    while value > 0x7F:
        out[pos] = (value & 0x7F) | 0x80
        value >>= 7
        pos += 1
    out[pos] = value
    return pos + 1


@njit
def encode_payloads(
    scalars: Any, scalar_tags: Any, tags: Any, fields: Any, offsets: Any, out: Any, ends: Any
) -> int:
    """Encode ``M`` message payloads one after the other into ``out``; the bytes written.

    Args:
        scalars: int64 ``(M, S)`` non-negative integer scalars of each message.
        scalar_tags: ``(S,)`` their one-byte tags (varint wire type).
        tags: ``(F,)`` each field's one-byte tag (length-delimited), 0: copied as it is.
        fields: ``F`` uint8 arrays, each field's bytes of every message one after the other.
        offsets: int64 ``(F, M + 1)`` where message ``m``'s bytes of field ``f`` start.
        out: uint8, at least :func:`payload_bound` bytes.
        ends: Output, int64 ``(M,)``: where each payload ends in ``out``.
    """
    pos = 0
    for m in range(ends.shape[0]):
        for j in range(scalar_tags.shape[0]):
            value = scalars[m, j]
            if value != 0:
                out[pos] = scalar_tags[j]
                pos = _varint(out, pos + 1, value)
        for f in range(tags.shape[0]):
            data = fields[f]
            lo, hi = offsets[f, m], offsets[f, m + 1]
            size = hi - lo
            if tags[f] != 0:
                if size == 0:
                    continue
                out[pos] = tags[f]
                pos = _varint(out, pos + 1, size)
            for b in range(size):
                out[pos + b] = data[lo + b]
            pos += size
        ends[m] = pos
    return pos


def payload_bound(messages: int, scalars: int, fields: list[np.ndarray]) -> int:
    """Bytes that :func:`encode_payloads` writes at most for these messages and fields."""
    return messages * (11 * scalars + 11 * len(fields)) + sum(int(f.size) for f in fields)


@njit(inline="always")
def _copy(out: Any, pos: int, data: Any, lo: int, hi: int) -> int:
    for b in range(hi - lo):
        out[pos + b] = data[lo + b]
    return pos + hi - lo


@njit
def encode_teacher_messages(
    heads: Any, items: Any, strings: Any, doubles: Any, out: Any, ends: Any
) -> int:
    """Encode ``M`` ``edlc.TeacherMessages`` payloads into ``out``; the bytes written.

    As ``_topics_learning``'s ``messages`` does message by message
    (:func:`~edlc.record._teacher_message.encode_teacher_message` per item): zeros, False and
    empty strings left out, ``-0.0`` written.

    Args:
        heads: int64 ``(M, 5)``: tick, episode, swarm, and the message's items ``lo .. hi - 1``.
        items: int64 ``(I, 9)``: kind, sender, receiver (string ids), entries, corrupted,
            dropped, samples, accepted, node (a string id).
        strings: ``(bytes, offsets)``: string id ``s`` is its whole encoded field (tag, length,
            bytes; empty: not written), ``bytes[offsets[s]:offsets[s + 1]]``.
        doubles: uint8 ``(I, 16)``: the little-endian bytes of expected_reward and epsilon.
        out: uint8, large enough (:func:`teacher_messages_bound`).
        ends: Output, int64 ``(M,)``: where each payload ends.
    """
    text, lo_of = strings
    item = np.empty(512, np.uint8)
    pos = 0
    for m in range(heads.shape[0]):
        for j in range(3):
            if heads[m, j] != 0:
                out[pos] = 0x08 + 8 * j  # tick 0x08, episode 0x10, swarm 0x18
                pos = _varint(out, pos + 1, heads[m, j])
        for i in range(heads[m, 3], heads[m, 4]):
            p = 0
            if items[i, 0] != 0:  # kind
                item[p] = 0x08
                p = _varint(item, p + 1, items[i, 0])
            for c in (1, 2):  # sender, receiver
                s = items[i, c]
                p = _copy(item, p, text, lo_of[s], lo_of[s + 1])
            for c, tag in ((3, 0x20), (4, 0x28), (5, 0x30)):  # entries, corrupted, dropped
                if items[i, c] != 0:
                    item[p] = tag
                    p = _varint(item, p + 1, items[i, c])
            for d, tag in ((0, 0x39), (8, 0x41)):  # expected_reward, epsilon (+0.0: left out)
                zero = True
                for b in range(8):
                    if doubles[i, d + b] != 0:
                        zero = False
                if not zero:
                    item[p] = tag
                    p = _copy(item, p + 1, doubles[i], d, d + 8)
            for c, tag in ((6, 0x48), (7, 0x50)):  # samples, accepted
                if items[i, c] != 0:
                    item[p] = tag
                    p = _varint(item, p + 1, items[i, c])
            s = items[i, 8]  # node
            p = _copy(item, p, text, lo_of[s], lo_of[s + 1])
            out[pos] = 0x22  # messages = 4, one field per item
            pos = _varint(out, pos + 1, p)
            pos = _copy(out, pos, item, 0, p)
        ends[m] = pos
    return pos


def teacher_messages_bound(messages: int, items: int, longest_string: int) -> int:
    """Bytes that :func:`encode_teacher_messages` writes at most."""
    return messages * 33 + items * (3 + 6 * 11 + 18 + 3 * longest_string)
