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

__all__ = ["encode_payloads", "payload_bound"]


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
