"""Writing trees as canonical JSON or TOML.

The canonical form is what :func:`dump` writes: a :class:`~edlc.xbt.io.schema.Tree` as a document
``{"xbt": 1, "name": ..., "description": ..., "root": {...}}`` (a bare :class:`~edlc.xbt.nodes.Node`
as a node object), keys in schema order, every field written (defaults included, except the
``memory`` of sequences/choices and the ``synchronise`` of parallels, left out at their default
``true`` so that files and digests written before they existed are unchanged), JSON indented by
2 spaces, TOML as ``tomli_w`` writes it (a node is a ``[table]`` or an ``[[array of tables]]``
entry; a list of children that each fit on one line is an array of inline tables).
``dump(load(x)) == x`` for canonical files and ``load(dump(t)) == t`` for every valid tree.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import tomli_w

from edlc.xbt.io.loader import Format, format_of
from edlc.xbt.io.schema import FORMAT_VERSION, NODE_TYPES, Tree
from edlc.xbt.nodes import Node

__all__ = ["digest", "dump", "save", "to_data"]

_FLOAT_FIELDS = frozenset({"epsilon", "alpha", "initial"})


def to_data(tree: Tree | Node) -> dict[str, Any]:
    """The canonical data (dicts, lists, scalars) of a tree document or a bare node.

    Raises:
        TypeError: A node is not one of the types of the file format.
    """
    if isinstance(tree, Tree):
        data: dict[str, Any] = {"xbt": FORMAT_VERSION}
        if tree.name is not None:
            data["name"] = tree.name
        if tree.description is not None:
            data["description"] = tree.description
        data["root"] = _node_data(tree.root)
        return data
    return _node_data(tree)


def _node_data(node: Node) -> dict[str, Any]:
    spec = NODE_TYPES.get(node.kind)
    if spec is None or type(node) is not spec.cls:
        raise TypeError(f"cannot write a {type(node).__name__} node: not a node type of XBT files")
    data: dict[str, Any] = {"type": node.kind}
    if node.name is not None:
        data["name"] = node.name
    for field in spec.fields:
        value = getattr(node, field.attr)
        if field.omit_default and value == field.default:
            continue
        if field.key == "child":
            data["child"] = _node_data(value)
        elif field.key == "children":
            data["children"] = [_node_data(child) for child in value]
        elif field.key in _FLOAT_FIELDS:
            data[field.key] = float(value)
        else:
            data[field.key] = value
    return data


def dump(tree: Tree | Node, fmt: Format = "json") -> str:
    """Write a tree document (or a bare node) as canonical JSON or TOML text.

    Args:
        tree: A :class:`Tree` (written with its ``xbt``/``name``/``description`` wrapper) or a
            :class:`Node` (written bare).
        fmt: ``"json"`` or ``"toml"``.

    Returns:
        The text, ending with a newline.
    """
    data = to_data(tree)
    if fmt == "json":
        return json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    if fmt == "toml":
        return tomli_w.dumps(data)
    raise ValueError(f"unknown tree format {fmt!r} (use 'json' or 'toml')")


def save(tree: Tree | Node, path: str | os.PathLike[str], fmt: Format | None = None) -> None:
    """Write a tree to a file in the format given by ``fmt`` or the path's suffix."""
    text = dump(tree, fmt or format_of(path))
    Path(path).write_text(text, encoding="utf-8")


def digest(tree: Tree | Node) -> str:
    """SHA-256 (hex) of the tree's compact canonical JSON: equal trees have equal digests.

    For a :class:`Tree`, only the root counts (renaming the design does not change its digest).
    """
    root = tree.root if isinstance(tree, Tree) else tree
    text = json.dumps(_node_data(root), separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
