"""Internal: a tree flattened to pre-order arrays, validated, with its leaves resolved.

Both engines (:mod:`edlc.xbt.reference` and :mod:`edlc.xbt.batched`) start from an
:class:`IndexedTree`: node ``i`` is the ``i``-th node in depth-first pre-order, so a node's subtree
is the contiguous index range ``[i, end[i])`` — resetting (halting) a subtree is a slice.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from edlc.xbt.errors import UnknownLeafError, XbtError
from edlc.xbt.leaves import LeafKind, LeafRegistry
from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    ExternalChoice,
    Node,
    Parallel,
    QChoice,
    Repeat,
    Retry,
    Sequence,
    Timeout,
    Until,
    When,
)

__all__ = ["PARALLEL_POLICIES", "IndexedTree", "LeafRef", "index_tree", "resolve_leaves"]

PARALLEL_POLICIES = ("all", "any", "success_on_one")
"""The values of :attr:`Parallel.policy <edlc.xbt.nodes.Parallel.policy>`."""


@dataclass(frozen=True)
class IndexedTree:
    """A validated tree in pre-order.

    Attributes:
        root: The root node.
        nodes: All nodes in depth-first pre-order (``nodes[0]`` is the root).
        ids: The node ids (paths), aligned with ``nodes``.
        end: ``end[i]``: one past the last index of node ``i``'s subtree.
        children: Indices of each node's children, in order.
        templates: Indices of nodes that are the template child of an external/q choice.
        explore_slot: For each q_choice with ``epsilon > 0`` its row in the per-tick random block
            (in pre-order); other nodes are absent.
    """

    root: Node
    nodes: tuple[Node, ...]
    ids: tuple[str, ...]
    end: tuple[int, ...]
    children: tuple[tuple[int, ...], ...]
    templates: frozenset[int]
    explore_slot: dict[int, int]

    @property
    def n_explore(self) -> int:
        """Number of exploring q_choice nodes (rows of the per-tick random block)."""
        return len(self.explore_slot)

    def index_of(self, node_id: str) -> int:
        """The pre-order index of a node id; raises :class:`XbtError` if absent."""
        try:
            return self.ids.index(node_id)
        except ValueError:
            raise XbtError(f"no node with id {node_id!r} in the tree") from None


def _check_node(node_id: str, node: Node) -> None:
    if isinstance(node, Repeat | Retry) and node.times < 1:
        raise XbtError(f"node {node_id}: {node.kind} times must be >= 1, got {node.times}")
    if isinstance(node, Timeout) and node.ticks < 1:
        raise XbtError(f"node {node_id}: timeout ticks must be >= 1, got {node.ticks}")
    if isinstance(node, Parallel):
        if node.policy not in PARALLEL_POLICIES:
            raise XbtError(
                f"node {node_id}: parallel policy must be 'all', 'any' or 'success_on_one', "
                f"got {node.policy!r}"
            )
        if not isinstance(node.synchronise, bool):
            raise XbtError(f"node {node_id}: parallel synchronise must be true or false")
        if not node.synchronise and node.policy != "all":
            raise XbtError(
                f"node {node_id}: parallel synchronise=false needs policy 'all', "
                f"got {node.policy!r}"
            )
    if isinstance(node, Sequence | Choice) and not isinstance(node.memory, bool):
        raise XbtError(f"node {node_id}: {node.kind} memory must be true or false")
    if isinstance(node, ExternalChoice | QChoice) and not isinstance(
        node.child, Action | Condition
    ):
        raise XbtError(
            f"node {node_id}: the child of a {node.kind} must be an action or condition leaf, "
            f"got {node.child.kind}"
        )
    if isinstance(node, QChoice):
        if not 0.0 <= node.epsilon <= 1.0:
            raise XbtError(
                f"node {node_id}: q_choice epsilon must be in [0, 1], got {node.epsilon}"
            )
        if not 0.0 <= node.alpha <= 1.0:
            raise XbtError(f"node {node_id}: q_choice alpha must be in [0, 1], got {node.alpha}")


def index_tree(root: Node) -> IndexedTree:
    """Flatten and validate a tree; raises :class:`XbtError` on duplicate ids or bad parameters."""
    nodes: list[Node] = []
    ids: list[str] = []
    end: list[int] = []
    children: list[tuple[int, ...]] = []
    templates: set[int] = set()

    def visit(node: Node, node_id: str) -> int:
        if not isinstance(node, Node):
            raise XbtError(f"node {node_id}: not an XBT node: {type(node).__name__}")
        _check_node(node_id, node)
        index = len(nodes)
        nodes.append(node)
        ids.append(node_id)
        end.append(-1)
        children.append(())
        kids = []
        for pos, child in enumerate(node.children):
            kids.append(visit(child, f"{node_id}/{child.name if child.name else pos}"))
        if isinstance(node, ExternalChoice | QChoice):
            templates.add(kids[0])
        children[index] = tuple(kids)
        end[index] = len(nodes)
        return index

    visit(root, root.name or "root")
    seen: set[str] = set()
    for node_id in ids:
        if node_id in seen:
            raise XbtError(f"duplicate node id {node_id!r}: give siblings distinct names")
        seen.add(node_id)
    explore = [i for i, n in enumerate(nodes) if isinstance(n, QChoice) and n.epsilon > 0.0]
    return IndexedTree(
        root=root,
        nodes=tuple(nodes),
        ids=tuple(ids),
        end=tuple(end),
        children=tuple(children),
        templates=frozenset(templates),
        explore_slot={i: slot for slot, i in enumerate(explore)},
    )


@dataclass(frozen=True)
class LeafRef:
    """The functions a node needs, resolved from the registry (``None`` where absent).

    Attributes:
        kind: Leaf kind.
        name: Registered name.
        fn: Reference form.
        batched: Batched form.
    """

    kind: LeafKind
    name: str
    fn: Callable[..., Any] | None
    batched: Callable[..., Any] | None


def node_leaves(node: Node) -> dict[str, tuple[LeafKind, str]]:
    """The leaf references of one node, by role (``leaf``, ``condition``, ``generate``, ``key``)."""
    if isinstance(node, Action):
        return {"leaf": ("action", node.leaf)}
    if isinstance(node, Condition):
        return {"leaf": ("condition", node.leaf)}
    if isinstance(node, When | Until):
        return {"condition": ("condition", node.condition)}
    if isinstance(node, QChoice):
        return {"generate": ("generator", node.generate), "key": ("key", node.key)}
    if isinstance(node, ExternalChoice):
        return {"generate": ("generator", node.generate)}
    return {}


def resolve_leaves(
    tree: IndexedTree, registry: LeafRegistry, *, need_reference: bool
) -> list[dict[str, LeafRef]]:
    """Look every leaf up once; fail fast naming the node.

    Args:
        tree: The indexed tree.
        registry: Where the names are registered.
        need_reference: Require the reference (per-agent) form of every leaf (the reference
            interpreter); otherwise either form will do (the batched evaluator).

    Returns:
        Per node (pre-order), a mapping role -> :class:`LeafRef`.

    Raises:
        UnknownLeafError: A name is not registered, or lacks the required form.
    """
    out: list[dict[str, LeafRef]] = []
    for node_id, node in zip(tree.ids, tree.nodes, strict=True):
        refs: dict[str, LeafRef] = {}
        for role, (kind, name) in node_leaves(node).items():
            try:
                spec = registry.get(kind, name)
            except UnknownLeafError as exc:
                raise UnknownLeafError(f"node {node_id}: {exc}") from None
            if need_reference and spec.fn is None:
                raise UnknownLeafError(
                    f"node {node_id}: {kind} {name!r} has no reference (per-agent) form"
                )
            if spec.fn is None and spec.batched is None:
                raise UnknownLeafError(f"node {node_id}: {kind} {name!r} has no implementation")
            refs[role] = LeafRef(kind, name, spec.fn, spec.batched)
        out.append(refs)
    return out
