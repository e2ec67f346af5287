"""The state protocols threaded through ticks, and :class:`DictState`, a simple state.

Every effect a leaf has on the world goes through the state it is handed (seed paper §III.B).

* :class:`State` — what the reference interpreter threads through one agent's tick. Its one
  required operation is :meth:`State.virtual`: a state whose operations *simulate* the expected
  outcome (from the agent's model) without touching the world. Plan nodes tick children in it.
* :class:`BatchedContext` — what the batched evaluator threads through one tick of many agents.
  Batched leaves receive it with an index array of agents. It must offer
  :meth:`~BatchedContext.agent` (a per-agent :class:`State` view, used for leaves that only have a
  reference form and by the per-agent path of :class:`~edlc.xbt.engines.ReferenceSwarm`) and
  :meth:`~BatchedContext.virtual`.

For the two engines to agree (the differential guarantee), a world must make
``ctx.virtual().agent(i)`` behave like ``ctx.agent(i).virtual()`` and its leaves *agent-separable*:
what a leaf does for agent ``i`` must not depend on what it did for other agents in the same call.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator, Mapping, MutableMapping
from typing import Any, Protocol, Self, runtime_checkable

__all__ = ["BatchedContext", "DictState", "State"]


@runtime_checkable
class State(Protocol):
    """Per-agent state protocol (reference interpreter)."""

    def virtual(self) -> Self:
        """A state that simulates operations without touching the real world.

        Writes to the returned state must never reach this one (nor the world).
        """
        ...


@runtime_checkable
class BatchedContext(Protocol):
    """Batched state protocol: the world seen by one tick of many agents.

    Batched leaves are called as ``fn(ctx, agents, ...)`` with ``agents`` a sorted, non-empty
    ``int64`` array of agent indices (see :mod:`edlc.xbt.leaves` for the return conventions).
    """

    def agent(self, i: int) -> State:
        """A per-agent :class:`State` view of agent ``i`` (its writes go to this context)."""
        ...

    def virtual(self) -> Self:
        """A context simulating operations for all agents without touching the real world."""
        ...


class DictState(MutableMapping[str, Any]):
    """A dict-backed :class:`State`, handy for small worlds, examples and tests.

    ``virtual()`` returns a deep copy flagged ``is_virtual``: writes to it never reach the original.

    Example:
        >>> s = DictState(battery=3)
        >>> v = s.virtual()
        >>> v["battery"] -= 1
        >>> s["battery"], v["battery"], v.is_virtual
        (3, 2, True)
    """

    __slots__ = ("_data", "is_virtual")

    def __init__(
        self, data: Mapping[str, Any] | None = None, *, is_virtual: bool = False, **values: Any
    ) -> None:
        self._data: dict[str, Any] = dict(data or {})
        self._data.update(values)
        self.is_virtual = is_virtual

    def virtual(self) -> DictState:
        """A deep copy whose writes do not reach this state."""
        return DictState(copy.deepcopy(self._data), is_virtual=True)

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __setitem__(self, key: str, value: Any) -> None:
        self._data[key] = value

    def __delitem__(self, key: str) -> None:
        del self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        flag = ", is_virtual=True" if self.is_virtual else ""
        return f"DictState({self._data!r}{flag})"
