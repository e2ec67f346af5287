"""The samples students hand in to teachers: one row per move attempt, as arrays.

A row is either a move (``failed=False``: the robot went ``src -> dst`` and paid ``cost``) or a
failure (``failed=True``: the plan's next hop ``src -> dst`` does not exist in the real world;
``cost`` holds the failure penalty). Rows are in the order they happened; teachers fold them in
that order. The robots collect their rows in a :class:`~edlc.sim.rescue.arrays.SampleBuffer` and
hand them in at home as one :class:`Samples` batch.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from edlc.errors import EdlcError

__all__ = ["Samples", "SamplesError"]

_FIELDS = (
    ("src", np.int32),
    ("dst", np.int32),
    ("cost", np.float64),
    ("failed", np.bool_),
    ("robot", np.int32),
    ("tick", np.int64),
)


class SamplesError(EdlcError):
    """A sample batch has inconsistent arrays."""


@dataclass(frozen=True, eq=False)
class Samples:
    """A batch of move samples (structure of arrays, all the same length).

    Attributes:
        src: int32 node the robot was at.
        dst: int32 node it moved to (or tried to: the plan's next hop, for failures).
        cost: float64 cost paid (failures: the failure penalty; teachers ignore it).
        failed: bool, True where the planned hop did not exist.
        robot: int32 id of the robot that made the sample.
        tick: int64 global tick at which it was made.
    """

    src: np.ndarray
    dst: np.ndarray
    cost: np.ndarray
    failed: np.ndarray
    robot: np.ndarray
    tick: np.ndarray

    def __post_init__(self) -> None:
        length = None
        for name, dtype in _FIELDS:
            arr = np.ascontiguousarray(np.asarray(getattr(self, name)).reshape(-1), dtype=dtype)
            if length is None:
                length = arr.shape[0]
            elif arr.shape[0] != length:
                raise SamplesError(f"samples: {name} has {arr.shape[0]} rows, expected {length}")
            object.__setattr__(self, name, arr)

    @classmethod
    def build(
        cls,
        src: Any,
        dst: Any,
        cost: Any,
        failed: Any = False,
        robot: Any = 0,
        tick: Any = 0,
    ) -> Samples:
        """Build a batch, broadcasting scalars (e.g. one ``tick`` for all rows)."""
        arrays = np.broadcast_arrays(
            np.asarray(src),
            np.asarray(dst),
            np.asarray(cost),
            np.asarray(failed),
            np.asarray(robot),
            np.asarray(tick),
        )
        return cls(*(np.array(a) for a in arrays))

    @classmethod
    def allocate(cls, n: int) -> Samples:
        """A batch of ``n`` uninitialised rows, to be filled in place (by the sample buffer)."""
        batch = object.__new__(cls)
        for name, dtype in _FIELDS:
            object.__setattr__(batch, name, np.empty(n, dtype))
        return batch

    @classmethod
    def empty(cls) -> Samples:
        """A batch with no rows."""
        return cls(*(np.zeros(0, dtype) for _, dtype in _FIELDS))

    @classmethod
    def concat(cls, batches: Iterable[Samples]) -> Samples:
        """Concatenate batches in the given order."""
        batches = list(batches)
        if not batches:
            return cls.empty()
        return cls(*(np.concatenate([getattr(b, n) for b in batches]) for n, _ in _FIELDS))

    def __len__(self) -> int:
        return int(self.src.shape[0])

    @property
    def n_failed(self) -> int:
        """Number of failure rows."""
        return int(np.count_nonzero(self.failed))

    def select(self, mask_or_index: np.ndarray) -> Samples:
        """The rows picked by a boolean mask or an index array (in that order)."""
        return Samples(*(getattr(self, n)[mask_or_index] for n, _ in _FIELDS))

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """Flat dict of the arrays (``np.savez``-friendly)."""
        return {f"{prefix}{n}": getattr(self, n) for n, _ in _FIELDS}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Any], prefix: str = "") -> Samples:
        """Inverse of :meth:`to_arrays`."""
        try:
            return cls(*(arrays[f"{prefix}{n}"] for n, _ in _FIELDS))
        except KeyError as exc:
            raise SamplesError(f"samples lack {exc.args[0]!r}") from None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Samples):
            return NotImplemented
        return all(np.array_equal(getattr(self, n), getattr(other, n)) for n, _ in _FIELDS)

    __hash__ = None  # type: ignore[assignment]
