"""The XBT data model: statuses, results and the (immutable) node types.

A tree is plain data: every node is a frozen dataclass, leaves reference registered functions by
name (see :mod:`edlc.xbt.leaves`), and all execution memory (which child is RUNNING, counters,
Q-tables) lives outside the tree, per agent, in the interpreters. The same tree object therefore
serves one agent or ten thousand, the reference interpreter and the batched evaluator alike.

Node ids are stable paths: the root's id is its ``name`` (default ``"root"``); a child's id is its
parent's id, a ``/``, and the child's ``name`` if it has one, else its index among its siblings,
e.g. ``root/3/move``. Plans carry per-node decisions keyed by these ids and traces name nodes by
them.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from enum import IntEnum
from typing import ClassVar, Literal, NamedTuple

__all__ = [
    "Action",
    "Choice",
    "Condition",
    "Decorator",
    "ExternalChoice",
    "Negate",
    "Node",
    "Parallel",
    "Plan",
    "QChoice",
    "Repeat",
    "Result",
    "Retry",
    "Sequence",
    "Status",
    "SuppressFailure",
    "Timeout",
    "Until",
    "When",
    "iter_nodes",
    "node_ids",
]


class Status(IntEnum):
    """Execution status of a node. Values are stable: they are stored in arrays and recordings."""

    INACTIVE = 0
    """Not ticked yet (or reset). In a trace: a halt record (see :mod:`edlc.xbt.trace`)."""
    SUCCEEDED = 1
    FAILED = 2
    RUNNING = 3


class Result(NamedTuple):
    """What a tick returns: a status and the reward obtained in that tick."""

    status: Status
    reward: float = 0.0


@dataclass(frozen=True)
class Node:
    """Base class of all XBT nodes.

    Attributes:
        name: Optional explicit name; it replaces the child index in the node's id path.
    """

    kind: ClassVar[str] = "node"
    name: str | None = field(default=None, kw_only=True)

    @property
    def children(self) -> tuple[Node, ...]:
        """The node's children in order (empty for leaves)."""
        return ()


# ---------------------------------------------------------------------------------------- leaves
@dataclass(frozen=True)
class Action(Node):
    """A leaf that acts on the world through the state.

    Attributes:
        leaf: Registered name of the action function. A reference action is called as
            ``fn(state)`` (or ``fn(state, arg)`` under an external choice) and returns a reward
            (``float``: SUCCEEDED with that reward), a :class:`Status`, or a :class:`Result`.
    """

    kind: ClassVar[str] = "action"
    leaf: str


@dataclass(frozen=True)
class Condition(Node):
    """A leaf that tests the state: SUCCEEDED if the predicate holds, else FAILED, reward 0.

    Attributes:
        leaf: Registered name of the predicate, called as ``pred(state) -> bool``.
    """

    kind: ClassVar[str] = "condition"
    leaf: str


# ------------------------------------------------------------------------------------ composites
@dataclass(frozen=True)
class Sequence(Node):
    """Ticks children in order; FAILED at the first failure, SUCCEEDED when all succeed.

    Attributes:
        memory: ``True`` (default): a RUNNING child is resumed on the next tick without re-ticking
            the children before it (py_trees ``Sequence(memory=True)``, BT.CPP
            ``SequenceWithMemory``). ``False`` (reactive): every tick starts again from the first
            child; a child RUNNING on the previous tick that is not reached this tick (a child
            before it failed or is RUNNING) is halted (py_trees ``Sequence(memory=False)``,
            BT.CPP ``ReactiveSequence``).
    """

    kind: ClassVar[str] = "sequence"
    nodes: tuple[Node, ...]
    memory: bool = True

    @property
    def children(self) -> tuple[Node, ...]:  # noqa: D102
        return self.nodes


@dataclass(frozen=True)
class Choice(Node):
    """Ticks children in order; SUCCEEDED at the first success, FAILED when all fail.

    Attributes:
        memory: ``True`` (default): a RUNNING child is resumed on the next tick; if it then fails,
            the children after it are tried (py_trees ``Selector(memory=True)``). ``False``
            (reactive): every tick starts again from the first child; a child RUNNING on the
            previous tick that is not reached this tick (a higher-priority child before it
            succeeded or is RUNNING) is halted (py_trees ``Selector(memory=False)``, BT.CPP
            ``ReactiveFallback``).
    """

    kind: ClassVar[str] = "choice"
    nodes: tuple[Node, ...]
    memory: bool = True

    @property
    def children(self) -> tuple[Node, ...]:  # noqa: D102
        return self.nodes


@dataclass(frozen=True)
class Parallel(Node):
    """Ticks its children every tick, then decides by ``policy``.

    When the result is decided, children still RUNNING are halted (reset).

    Attributes:
        policy: ``"all"``: SUCCEEDED when all children succeeded, FAILED as soon as one fails
            (py_trees ``SuccessOnAll``); ``"any"``: SUCCEEDED as soon as one succeeds, FAILED when
            all failed (failed children are not ticked again); ``"success_on_one"``: FAILED as
            soon as one fails, else SUCCEEDED as soon as one succeeds (py_trees ``SuccessOnOne``;
            every child is ticked every tick).
        synchronise: With ``"all"``: ``True`` (default) skips the children that already succeeded
            (py_trees ``SuccessOnAll(synchronise=True)``); ``False`` ticks every child every tick,
            restarting those that succeeded, so all must succeed in the same tick
            (``SuccessOnAll(synchronise=False)``). Other policies need ``True``.
    """

    kind: ClassVar[str] = "parallel"
    nodes: tuple[Node, ...]
    policy: Literal["all", "any", "success_on_one"]
    synchronise: bool = True

    @property
    def children(self) -> tuple[Node, ...]:  # noqa: D102
        return self.nodes


# ------------------------------------------------------------------------------------ one child
@dataclass(frozen=True)
class Decorator(Node):
    """Base of the nodes with exactly one child: the decorators and the external choices.

    Subclasses state only what they add. A field that comes before ``child`` in a subclass's
    constructor (``When("ready", child)``) is declared on a small base listed *after*
    :class:`Decorator` (:class:`_Guarded`, :class:`_Generated`): dataclasses collect fields in
    reverse MRO order, so the field order, the constructors, the file format and node ids are those
    of nodes declaring every field themselves.

    Attributes:
        child: The decorated node (of an external choice: its template leaf).
    """

    child: Node

    @property
    def children(self) -> tuple[Node, ...]:
        """``(child,)``: the node's one child."""
        return (self.child,)


@dataclass(frozen=True)
class _Guarded(Node):
    """The ``condition`` of :class:`When` and :class:`Until` (before ``child``)."""

    condition: str


@dataclass(frozen=True)
class _Generated(Node):
    """The ``generate`` of :class:`ExternalChoice` and :class:`QChoice` (before ``child``)."""

    generate: str


@dataclass(frozen=True)
class ExternalChoice(Decorator, _Generated):
    """A choice whose children are generated from the state whenever it is ticked while not running.

    Attributes:
        generate: Registered name of a generator, ``gen(state) -> sequence of args`` in preference
            order; each arg instantiates ``child``.
        child: The template leaf (an :class:`Action` or :class:`Condition`) called with each arg
            (``fn(state, arg)``) until one does not fail, as in a :class:`Choice`.
    """

    kind: ClassVar[str] = "external_choice"


@dataclass(frozen=True)
class QChoice(Decorator, _Generated):
    """RL(Q): an external choice that orders candidates by Q estimates and learns from rewards.

    Attributes:
        generate: Registered generator name (as for :class:`ExternalChoice`).
        child: Template leaf called with each candidate.
        key: Registered name of ``key(state) -> hashable`` (e.g. the robot's current node); Q is
            indexed by ``(key, candidate)``.
        epsilon: Exploration probability: with it, a uniformly random candidate is tried first.
        alpha: Learning rate of the update ``Q <- Q + alpha * (reward - Q)``.
        initial: Q value of an unseen ``(key, candidate)`` pair.
    """

    kind: ClassVar[str] = "q_choice"
    key: str
    epsilon: float = 0.1
    alpha: float = 0.5
    initial: float = 0.0


@dataclass(frozen=True)
class Plan(Node):
    """Ranks its children by ticking each in ``state.virtual()``, then runs them as a choice.

    When ticked while not running, every child is ticked once in a fresh virtual state; the children
    are then tried for real in order of decreasing virtual reward (ties: original order).
    """

    kind: ClassVar[str] = "plan"
    nodes: tuple[Node, ...]

    @property
    def children(self) -> tuple[Node, ...]:  # noqa: D102
        return self.nodes


# ------------------------------------------------------------------------------------ decorators
@dataclass(frozen=True)
class Negate(Decorator):
    """SUCCEEDED <-> FAILED; RUNNING passes through; reward passes through."""

    kind: ClassVar[str] = "negate"


@dataclass(frozen=True)
class When(Decorator, _Guarded):
    """Guard: ticks the child only while ``condition`` holds (checked every tick), else FAILED.

    If the condition stops holding while the child is RUNNING, the child is halted (reset).
    """

    kind: ClassVar[str] = "when"


@dataclass(frozen=True)
class Until(Decorator, _Guarded):
    """Loop: ticks the child and restarts it after each success until ``condition`` holds.

    Returns RUNNING after a success while the condition is false, SUCCEEDED after a success once it
    is true, FAILED when the child fails; RUNNING passes through. The condition is checked only
    after a success.
    """

    kind: ClassVar[str] = "until"


@dataclass(frozen=True)
class SuppressFailure(Decorator):
    """FAILED becomes SUCCEEDED; other statuses and the reward pass through."""

    kind: ClassVar[str] = "suppress_failure"


@dataclass(frozen=True)
class Repeat(Decorator):
    """Runs the child to success ``times`` times (one run may span ticks); FAILED if it fails.

    Returns RUNNING after each success but the last; the child restarts on the next tick.
    """

    kind: ClassVar[str] = "repeat"
    times: int


@dataclass(frozen=True)
class Retry(Decorator):
    """Restarts a failing child up to ``times`` attempts in all; FAILED when the last attempt fails.

    Returns RUNNING after each failure but the last; the child restarts on the next tick.
    """

    kind: ClassVar[str] = "retry"
    times: int


@dataclass(frozen=True)
class Timeout(Decorator):
    """FAILED (and the child halted) if the child is still RUNNING after ``ticks`` ticks of one run.

    The ticks of a run are counted including the current one, so ``ticks=1`` allows one tick.
    """

    kind: ClassVar[str] = "timeout"
    ticks: int


def iter_nodes(root: Node, root_id: str | None = None) -> Iterator[tuple[str, Node]]:
    """Yield ``(id, node)`` for every node in depth-first pre-order."""
    stack: list[tuple[str, Node]] = [(root_id or root.name or "root", root)]
    while stack:
        node_id, node = stack.pop()
        yield node_id, node
        kids = node.children
        for index in range(len(kids) - 1, -1, -1):
            child = kids[index]
            stack.append((f"{node_id}/{child.name if child.name else index}", child))


def node_ids(root: Node) -> list[str]:
    """All node ids of a tree in depth-first pre-order."""
    return [node_id for node_id, _ in iter_nodes(root)]
