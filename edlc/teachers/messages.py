"""Teacher/student messages of one tick, column-wise (the school writes, the recorder reads).

The ``kind`` column holds :class:`edlc.codes.MessageKind` codes (re-exported here).
"""

from __future__ import annotations

from dataclasses import dataclass

from edlc.codes import MessageKind

__all__ = ["MessageKind", "MessageLog"]


@dataclass
class MessageLog:
    """The messages of one tick; every attribute is a column with one entry per message."""

    kind: list[int]
    robot: list[int]
    teacher: list[int]
    entries: list[int]
    corrupted: list[int]
    dropped: list[int]
    expected_reward: list[float]
    epsilon: list[float]
    samples: list[int]
    accepted: list[bool]
    node: list[str]

    @classmethod
    def empty(cls) -> MessageLog:
        """A log with no messages."""
        return cls([], [], [], [], [], [], [], [], [], [], [])

    def clear(self) -> None:
        """Drop all messages."""
        for column in vars(self).values():
            column.clear()

    def add(
        self,
        kind: int,
        robot: int,
        teacher: int,
        *,
        entries: int = 0,
        corrupted: int = 0,
        dropped: int = 0,
        expected_reward: float = 0.0,
        epsilon: float = 0.0,
        samples: int = 0,
        accepted: bool = False,
        node: str = "",
    ) -> None:
        """Append one message."""
        self.kind.append(kind)
        self.robot.append(robot)
        self.teacher.append(teacher)
        self.entries.append(entries)
        self.corrupted.append(corrupted)
        self.dropped.append(dropped)
        self.expected_reward.append(expected_reward)
        self.epsilon.append(epsilon)
        self.samples.append(samples)
        self.accepted.append(accepted)
        self.node.append(node)

    def extend(self, kind: int, robot: list[int], teacher: list[int], samples: list[int]) -> None:
        """Append messages of one kind that carry only sample counts (reports)."""
        n = len(robot)
        self.kind.extend([kind] * n)
        self.robot.extend(robot)
        self.teacher.extend(teacher)
        for column in (self.entries, self.corrupted, self.dropped):
            column.extend([0] * n)
        self.expected_reward.extend([0.0] * n)
        self.epsilon.extend([0.0] * n)
        self.samples.extend(samples)
        self.accepted.extend([False] * n)
        self.node.extend([""] * n)

    def extend_columns(self, **columns: list) -> None:
        """Append messages given column by column (every column, the same length)."""
        for name, values in columns.items():
            getattr(self, name).extend(values)

    def __len__(self) -> int:
        return len(self.kind)
