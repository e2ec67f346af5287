"""The integer codes shared by the parts: robot activities, reward kinds, message kinds.

The simulation writes them into its arrays, the school into its message log, and the recorder
stores them as they are; readers turn them back into names. One definition here, imported by
``sim``, ``teachers`` and ``record`` alike, so the parts cannot drift apart. Each enum mirrors a
protobuf enum of ``edlc/record/proto/`` (``Activity``: ``codes.proto``; ``RewardKind``:
``swarm.proto``; ``MessageKind``: ``teachers.proto``); ``tests/test_codes.py`` pins the values.

Like :mod:`edlc.errors`, this module is part of the shared kernel: it imports nothing of ours, and
every part may import it.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Activity", "MessageKind", "RewardKind", "names"]


class Activity(IntEnum):
    """Root branch a robot ran in a tick (``/swarm/state`` ``activity``; ``edlc.Activity``)."""

    IDLE = 0
    HOME = 1
    RESCUE = 2
    RETURN = 3
    EXPLORE = 4


class RewardKind(IntEnum):
    """Kind of a reward event (``/rewards`` ``kind``; ``edlc.RewardKind``)."""

    MOVE = 0
    PICKUP = 1
    DROPOFF = 2
    FAILURE = 3


class MessageKind(IntEnum):
    """Kind of a teacher/student message (``/messages`` ``kind``; ``edlc.MessageKind``)."""

    PLAN_REQUEST = 0
    PLAN = 1
    REPORT = 2


def names(codes: type[IntEnum]) -> tuple[str, ...]:
    """The lower-case member names of a code enum, indexed by code (``names(Activity)[2]``).

    Args:
        codes: One of the code enums (values ``0..n-1``).

    Returns:
        ``("idle", "home", ...)`` for :class:`Activity`.
    """
    return tuple(member.name.lower() for member in sorted(codes))
