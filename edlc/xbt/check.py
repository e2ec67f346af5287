"""Validation of trees: structure always, leaf names against a :class:`LeafRegistry` when given.

:func:`check` returns a list of :class:`Problem` (empty: the tree is fine); each names the node id
and what is wrong, e.g. ``rescue-robot/explore/move/0: unknown action 'gogo' (known: drop_off, go,
...)``. Trees loaded from files are structurally valid already (the loader rejects the rest);
:func:`check` also covers trees built in Python, duplicate ids and empty composites.

The tree engine knows no world: the caller passes the registry of the leaves a tree may name
(``edlc xbt check --world graph`` passes :func:`edlc.sim.worlds.world_registry`).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, fields

from edlc.xbt.io.schema import NAME_FIELD, NODE_TYPES, FieldError, Tree, describe
from edlc.xbt.leaves import LeafKind, LeafRegistry
from edlc.xbt.nodes import (
    Action,
    Condition,
    ExternalChoice,
    Node,
    Parallel,
    QChoice,
    Until,
    When,
    iter_nodes,
)

__all__ = ["Problem", "check", "leaf_refs", "tree_stats"]


@dataclass(frozen=True)
class Problem:
    """One problem found by :func:`check`.

    Attributes:
        node_id: The id of the node concerned (see :mod:`edlc.xbt.nodes`).
        message: What is wrong.
    """

    node_id: str
    message: str

    def __str__(self) -> str:
        return f"{self.node_id}: {self.message}"


def leaf_refs(node: Node) -> list[tuple[str, LeafKind, str]]:
    """The registered names a node references, as ``(field, kind, name)``.

    Under an external choice, the template leaf's function is called with each candidate; it is
    still an ``action`` or ``condition``.
    """
    if isinstance(node, Action):
        return [("leaf", "action", node.leaf)]
    if isinstance(node, Condition):
        return [("leaf", "condition", node.leaf)]
    if isinstance(node, When | Until):
        return [("condition", "condition", node.condition)]
    if isinstance(node, QChoice):
        return [("generate", "generator", node.generate), ("key", "key", node.key)]
    if isinstance(node, ExternalChoice):
        return [("generate", "generator", node.generate)]
    return []


def tree_stats(tree: Tree | Node) -> tuple[int, int]:
    """``(number of nodes, number of leaves)`` of a tree (leaves: actions and conditions)."""
    root = tree.root if isinstance(tree, Tree) else tree
    nodes = leaves = 0
    for _, node in iter_nodes(root):
        nodes += 1
        leaves += isinstance(node, Action | Condition)
    return nodes, leaves


def check(tree: Tree | Node, registry: LeafRegistry | None = None) -> list[Problem]:
    """Validate a tree; with a registry, also every leaf, condition, generator and key name.

    Args:
        tree: A tree document or its root node.
        registry: The leaves available (e.g. a world's registry); ``None``: structure only.

    Returns:
        The problems in depth-first order of the nodes (empty if there are none).
    """
    root = tree.root if isinstance(tree, Tree) else tree
    problems: list[Problem] = []
    seen: set[str] = set()
    templates = {
        id(n.child) for _, n in iter_nodes(root) if isinstance(n, ExternalChoice | QChoice)
    }
    for node_id, node in iter_nodes(root):
        if node_id in seen:
            problems.append(Problem(node_id, "duplicate node id (give siblings distinct names)"))
        seen.add(node_id)
        problems.extend(Problem(node_id, text) for text in _structure(node))
        if registry is not None:
            for field, kind, name in leaf_refs(node):
                if isinstance(name, str) and not registry.has(kind, name):
                    problems.append(Problem(node_id, _unknown(registry, field, kind, name)))
            if isinstance(node, Action | Condition) and registry.has(_leaf_kind(node), node.leaf):
                problem = _arity(registry, node, templated=id(node) in templates)
                if problem:
                    problems.append(Problem(node_id, problem))
    return problems


def _leaf_kind(node: Action | Condition) -> LeafKind:
    return "action" if isinstance(node, Action) else "condition"


def _arity(registry: LeafRegistry, node: Action | Condition, *, templated: bool) -> str | None:
    """Whether the leaf's reference function takes the arguments it will be called with.

    A leaf is called as ``fn(state)``; the template leaf of an external or Q choice as
    ``fn(state, candidate)``.
    """
    fn = registry.get(_leaf_kind(node), node.leaf).fn
    if fn is None:
        return None
    try:
        params = list(inspect.signature(fn).parameters.values())[1:]
    except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
        return None
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    required = [p for p in positional if p.default is p.empty]
    varargs = any(p.kind is p.VAR_POSITIONAL for p in params)
    if not templated and required:
        return (
            f"{node.kind} {node.leaf!r} takes a candidate ({required[0].name}): use it as the "
            "child of an external_choice or q_choice"
        )
    if templated and not positional and not varargs:
        return f"{node.kind} {node.leaf!r} takes no candidate: it cannot be a choice's child"
    if templated and len(required) > 1:
        return f"{node.kind} {node.leaf!r} needs {len(required)} arguments, a choice gives one"
    return None


def _structure(node: Node) -> list[str]:
    spec = NODE_TYPES.get(node.kind)
    if spec is None or type(node) is not spec.cls:
        return [f"not a node type of XBT files: {type(node).__name__}"]
    out: list[str] = []
    if node.name is not None:
        out.extend(_field_problem(NAME_FIELD.validate, "name", node.name))
    attrs = {f.name for f in fields(node)}
    for field in spec.fields:
        if field.attr not in attrs:  # pragma: no cover - guarded by the schema tests
            out.append(f"{field.key}: not a field of {node.kind}")
            continue
        value = getattr(node, field.attr)
        if field.key == "child":
            if not isinstance(value, Node):
                out.append(f"child: expected a node, got {describe(value)}")
            elif spec.leaf_child and not isinstance(value, Action | Condition):
                out.append(f"child: expected an action or condition, got a {value.kind}")
        elif field.key == "children":
            if not isinstance(value, tuple) or not all(isinstance(v, Node) for v in value):
                out.append(f"children: expected a tuple of nodes, got {describe(value)}")
            elif not value:
                out.append(f"{node.kind} has no children")
        else:
            out.extend(_field_problem(field.validate, field.key, value))
    if isinstance(node, Parallel) and node.synchronise is False and node.policy != "all":
        out.append(f"synchronise: false needs policy 'all', got {node.policy!r}")
    return out


def _field_problem(validate: object, key: str, value: object) -> list[str]:
    try:
        validate(value)  # type: ignore[operator]
    except FieldError as exc:
        return [f"{key}: {exc}"]
    return []


def _unknown(registry: LeafRegistry, field: str, kind: LeafKind, name: str) -> str:
    known = ", ".join(registry.names(kind)) or "none"
    others = [k for k in ("action", "condition", "generator", "key") if registry.has(k, name)]
    also = f"; {name!r} is a registered {others[0]}" if others else ""
    where = "" if field == "leaf" else f"{field}: "
    return f"{where}unknown {kind} {name!r}{also} (known: {known})"
