"""The schema of XBT tree files: node types, their fields, and the validators of field values.

A node in a file is an object with ``"type"`` (the node class's ``kind``), an optional ``"name"``
and the fields listed here, in this (canonical) order. Scalar fields come before ``"child"`` /
``"children"`` so that the TOML form can write them before the sub-tables.

The validators are shared by the loader (raw values from a file) and by
:func:`edlc.xbt.check.check` (attributes of trees built in Python); each returns the normalised
value or raises :class:`FieldError` with the text after ``"<field>: "``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeGuard

from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    ExternalChoice,
    Negate,
    Node,
    Parallel,
    Plan,
    QChoice,
    Repeat,
    Retry,
    Sequence,
    SuppressFailure,
    Timeout,
    Until,
    When,
)

__all__ = [
    "FORMAT_VERSION",
    "NAME_FIELD",
    "NODE_TYPES",
    "TOP_LEVEL_FIELDS",
    "FieldError",
    "FieldSpec",
    "NodeSpec",
    "Tree",
    "describe",
    "valid_name",
]

FORMAT_VERSION = 1
"""The value of ``"xbt"`` in a tree document."""

TOP_LEVEL_FIELDS = ("xbt", "name", "description", "root")
"""The fields of a tree document (the wrapper around the root node), in canonical order."""


@dataclass(frozen=True)
class Tree:
    """A tree document: a root node with the document's metadata.

    Attributes:
        root: The root node.
        name: The design's name (e.g. ``"rescue"``); not part of node ids (the root's own
            ``name`` is).
        description: Free text.
    """

    root: Node
    name: str | None = None
    description: str | None = None


class FieldError(ValueError):
    """A field value is invalid; the message says what was expected and what was found."""


def describe(value: Any) -> str:
    """A short description of a raw file value for error messages (``'x'``, ``3``, ``a list``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, str):
        text = value if len(value) <= 40 else value[:37] + "..."
        return repr(text)
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, Node):
        return f"a {value.kind} node"
    return f"a {type(value).__name__}"


def valid_name(value: Any) -> TypeGuard[str]:
    """Whether a value is a valid node or leaf name.

    Names are non-empty printable strings without ``/`` (the id separator) and without leading or
    trailing white space.
    """
    return (
        isinstance(value, str)
        and value != ""
        and "/" not in value
        and value.isprintable()
        and value == value.strip()
    )


def _name(value: Any) -> str:
    if not valid_name(value):
        raise FieldError(
            f"expected a non-empty printable string without '/' or surrounding spaces, "
            f"got {describe(value)}"
        )
    return value


def _leaf_name(value: Any) -> str:
    if not valid_name(value):
        raise FieldError(f"expected a leaf name (a non-empty string), got {describe(value)}")
    return value


def _policy(value: Any) -> str:
    if not isinstance(value, str) or value not in ("all", "any", "success_on_one"):
        raise FieldError(f"expected 'all', 'any' or 'success_on_one', got {describe(value)}")
    return value


def _bool(value: Any) -> bool:
    if not isinstance(value, bool):
        raise FieldError(f"expected true or false, got {describe(value)}")
    return value


def _positive_int(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise FieldError(f"expected a positive integer, got {describe(value)}")
    return value


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise FieldError(f"expected a finite number, got {describe(value)}")
    return float(value)


def _probability(value: Any) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or not 0.0 <= value <= 1.0
    ):
        raise FieldError(f"expected a number in [0, 1], got {describe(value)}")
    return float(value)


@dataclass(frozen=True)
class FieldSpec:
    """One field of a node type.

    Attributes:
        key: The key in files (``"children"`` is stored in the attribute ``nodes``).
        attr: The dataclass attribute.
        validate: Validator of a scalar value (``None`` for ``child`` / ``children``).
        required: Whether files must give it.
        default: The value used when an optional field is absent.
        omit_default: The canonical form leaves the field out when it has its default (fields
            added after files and digests existed: ``memory``, ``synchronise``), so files and
            digests of trees that do not use them are unchanged.
    """

    key: str
    attr: str
    validate: Callable[[Any], Any] | None = None
    required: bool = True
    default: Any = None
    omit_default: bool = False


@dataclass(frozen=True)
class NodeSpec:
    """A node type of the file format.

    Attributes:
        kind: The ``"type"`` string (the class's ``kind``).
        cls: The node class.
        fields: Its fields in canonical order (without ``type`` and ``name``).
        leaf_child: Whether ``child`` must be an action or condition (external choices).
    """

    kind: str
    cls: type[Node]
    fields: tuple[FieldSpec, ...]
    leaf_child: bool = False

    @property
    def keys(self) -> tuple[str, ...]:
        """All keys allowed in a file for this type, in canonical order."""
        return ("type", "name", *(f.key for f in self.fields))


_LEAF = FieldSpec("leaf", "leaf", _leaf_name)
_CHILD = FieldSpec("child", "child")
_CHILDREN = FieldSpec("children", "nodes")
_CONDITION = FieldSpec("condition", "condition", _leaf_name)
_GENERATE = FieldSpec("generate", "generate", _leaf_name)
_MEMORY = FieldSpec("memory", "memory", _bool, required=False, default=True, omit_default=True)
_SYNCHRONISE = FieldSpec(
    "synchronise", "synchronise", _bool, required=False, default=True, omit_default=True
)


def _spec(cls: type[Node], *fields: FieldSpec, leaf_child: bool = False) -> NodeSpec:
    return NodeSpec(cls.kind, cls, fields, leaf_child)


NODE_TYPES: dict[str, NodeSpec] = {
    spec.kind: spec
    for spec in (
        _spec(Action, _LEAF),
        _spec(Condition, _LEAF),
        _spec(Sequence, _MEMORY, _CHILDREN),
        _spec(Choice, _MEMORY, _CHILDREN),
        _spec(Parallel, FieldSpec("policy", "policy", _policy), _SYNCHRONISE, _CHILDREN),
        _spec(ExternalChoice, _GENERATE, _CHILD, leaf_child=True),
        _spec(
            QChoice,
            _GENERATE,
            FieldSpec("key", "key", _leaf_name),
            FieldSpec("epsilon", "epsilon", _probability, required=False, default=0.1),
            FieldSpec("alpha", "alpha", _probability, required=False, default=0.5),
            FieldSpec("initial", "initial", _number, required=False, default=0.0),
            _CHILD,
            leaf_child=True,
        ),
        _spec(Plan, _CHILDREN),
        _spec(Negate, _CHILD),
        _spec(When, _CONDITION, _CHILD),
        _spec(Until, _CONDITION, _CHILD),
        _spec(SuppressFailure, _CHILD),
        _spec(Repeat, FieldSpec("times", "times", _positive_int), _CHILD),
        _spec(Retry, FieldSpec("times", "times", _positive_int), _CHILD),
        _spec(Timeout, FieldSpec("ticks", "ticks", _positive_int), _CHILD),
    )
}
"""Every node type by its ``"type"`` string."""

NAME_FIELD = FieldSpec("name", "name", _name, required=False)
"""The optional ``"name"`` of every node."""
