"""Loading tree files (JSON or TOML) into :class:`~edlc.xbt.io.schema.Tree` objects.

Every problem raises :class:`~edlc.xbt.errors.TreeFileError` with a one-line message
``<file>: <node id>: <what is wrong>`` (syntax errors: ``<file>: line L, column C: ...``), where the
node id is the path defined in :mod:`edlc.xbt.nodes` (e.g. ``rescue-robot/return/move``).
"""

from __future__ import annotations

import difflib
import json
import os
import re
import tomllib
from pathlib import Path
from typing import Any, Literal

from edlc.xbt.errors import TreeFileError
from edlc.xbt.io.schema import (
    FORMAT_VERSION,
    NAME_FIELD,
    NODE_TYPES,
    TOP_LEVEL_FIELDS,
    FieldError,
    NodeSpec,
    Tree,
    describe,
    valid_name,
)
from edlc.xbt.nodes import Action, Condition, Node

__all__ = ["Format", "format_of", "from_data", "load", "loads"]

Format = Literal["json", "toml"]
_SUFFIXES: dict[str, Format] = {".json": "json", ".toml": "toml"}
_VALID_TYPES = ", ".join(NODE_TYPES)


def format_of(path: str | os.PathLike[str]) -> Format:
    """The file format implied by a path's suffix (``.json`` or ``.toml``).

    Raises:
        TreeFileError: For any other suffix.
    """
    suffix = Path(path).suffix.lower()
    try:
        return _SUFFIXES[suffix]
    except KeyError:
        raise TreeFileError(
            f"{os.fspath(path)}: cannot tell the tree format from the suffix {suffix or '(none)'!r}"
            " (use .json or .toml)"
        ) from None


def load(source: str | os.PathLike[str], *, fmt: Format | None = None) -> Tree:
    """Load a tree from a file, or from document text.

    Args:
        source: A path (``os.PathLike``, or a ``str`` naming a file), or the text of a document
            (a ``str`` that contains a newline or starts with ``{``; prefer :func:`loads` for text).
        fmt: ``"json"`` or ``"toml"``; by default from the file suffix (text: sniffed).

    Returns:
        The tree document (a bare node file gives a :class:`Tree` without name/description).

    Raises:
        TreeFileError: The file is malformed; the message names the file and node path.
        OSError: The file cannot be read.
    """
    if isinstance(source, str) and ("\n" in source or source.lstrip().startswith("{")):
        return loads(source, fmt)
    path = Path(source)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TreeFileError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return loads(text, fmt or format_of(path), filename=str(path))


def loads(text: str, fmt: Format | None = None, *, filename: str = "<string>") -> Tree:
    """Parse the text of a tree document.

    Args:
        text: JSON or TOML text.
        fmt: ``"json"`` or ``"toml"``; by default from ``filename``'s suffix, else JSON if the
            text starts with ``{``, else TOML.
        filename: Name used in error messages.

    Raises:
        TreeFileError: Bad syntax or a malformed tree.
    """
    if fmt is None:
        fmt = _SUFFIXES.get(Path(filename).suffix.lower())
    if fmt is None:
        fmt = "json" if text.lstrip().startswith("{") else "toml"
    if fmt == "json":
        data = _parse_json(text, filename)
    elif fmt == "toml":
        data = _parse_toml(text, filename)
    else:
        raise TreeFileError(f"{filename}: unknown tree format {fmt!r} (use 'json' or 'toml')")
    return from_data(data, filename=filename)


MAX_TREE_DEPTH = 100
"""Deepest tree the loader accepts (levels of nested tables): the engines recurse per level."""


def _depth(data: Any) -> int:
    """Levels of nested tables in ``data`` (iterative: any depth is measured without recursion)."""
    deepest, stack = 0, [(data, 0)]
    while stack:
        value, level = stack.pop()
        if isinstance(value, dict):
            level += 1
            deepest = max(deepest, level)
            stack.extend((v, level) for v in value.values())
        elif isinstance(value, list):
            stack.extend((v, level) for v in value)
    return deepest


def from_data(data: Any, *, filename: str = "<data>") -> Tree:
    """Build a tree from parsed data (dicts/lists as produced by ``json.loads`` or ``tomllib``).

    Raises:
        TreeFileError: The data does not describe a valid tree, or nests deeper than
            :data:`MAX_TREE_DEPTH`.
    """
    depth = _depth(data)
    if depth > MAX_TREE_DEPTH:
        raise TreeFileError(
            f"{filename}: the tree nests {depth} levels deep (at most {MAX_TREE_DEPTH})"
        )
    return _Parser(filename).document(data)


# ------------------------------------------------------------------------------------ syntax
class _Object(dict[str, Any]):
    """A JSON object that remembers keys given more than once (JSON allows it silently)."""

    duplicates: tuple[str, ...] = ()


def _object_pairs(pairs: list[tuple[str, Any]]) -> _Object:
    obj = _Object(pairs)
    if len(obj) != len(pairs):
        seen: set[str] = set()
        duplicates = []
        for k, _ in pairs:
            if k in seen:
                duplicates.append(k)
            seen.add(k)
        obj.duplicates = tuple(duplicates)
    return obj


def _parse_json(text: str, filename: str) -> Any:
    try:
        return json.loads(text, object_pairs_hook=_object_pairs)
    except json.JSONDecodeError as exc:
        raise TreeFileError(
            f"{filename}: line {exc.lineno}, column {exc.colno}: invalid JSON: {exc.msg}"
        ) from None
    except RecursionError:
        raise TreeFileError(f"{filename}: invalid JSON: nested too deeply") from None


_TOML_POSITION = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")


def _parse_toml(text: str, filename: str) -> Any:
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise TreeFileError(f"{filename}: invalid TOML: nested too deeply") from None
    except tomllib.TOMLDecodeError as exc:
        message = " ".join(str(exc).split())
        match = _TOML_POSITION.search(message)
        if match:
            where = f"line {match.group(1)}, column {match.group(2)}: "
            message = message[: match.start()]
        else:
            where = ""
            message = message.replace("(at end of document)", "at end of document")
        raise TreeFileError(f"{filename}: {where}invalid TOML: {message}") from None


# ------------------------------------------------------------------------------------ structure
def _suggest(word: object, options: tuple[str, ...] | list[str]) -> str:
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, options, n=1, cutoff=0.6)
    return f"did you mean {close[0]!r}? " if close else ""


class _Parser:
    def __init__(self, filename: str) -> None:
        self.filename = filename

    def error(self, node_id: str | None, message: str) -> TreeFileError:
        where = f"{node_id}: " if node_id else ""
        return TreeFileError(f"{self.filename}: {where}{message}")

    def document(self, data: Any) -> Tree:
        if not isinstance(data, dict):
            raise self.error(None, f"expected an object at the top level, got {describe(data)}")
        if "type" in data:
            return Tree(self.node(data, self.root_id(data)))
        if not data:
            raise self.error(None, 'empty document: expected {"xbt": 1, "root": {...}} or a node')
        self.check_duplicates(data, None)
        for key in data:
            if key not in TOP_LEVEL_FIELDS:
                hint = _suggest(key, TOP_LEVEL_FIELDS)
                raise self.error(
                    None,
                    f"unknown top-level field {key!r} ({hint}allowed: "
                    f'{", ".join(TOP_LEVEL_FIELDS)}; a bare node needs "type")',
                )
        version = data.get("xbt", FORMAT_VERSION)
        if isinstance(version, bool) or not isinstance(version, int) or version != FORMAT_VERSION:
            raise self.error(
                None,
                f"xbt: unsupported format version {describe(version)} (expected {FORMAT_VERSION})",
            )
        name = data.get("name")
        if name is not None and not valid_name(name):
            raise self.error(None, f"name: expected a non-empty string, got {describe(name)}")
        description = data.get("description")
        if description is not None and not isinstance(description, str):
            raise self.error(None, f"description: expected a string, got {describe(description)}")
        if "root" not in data:
            raise self.error(None, "missing field 'root' (the root node)")
        root = data["root"]
        return Tree(self.node(root, self.root_id(root)), name=name, description=description)

    @staticmethod
    def root_id(raw: Any) -> str:
        name = raw.get("name") if isinstance(raw, dict) else None
        return name if valid_name(name) else "root"

    def check_duplicates(self, raw: dict[str, Any], node_id: str | None) -> None:
        duplicates = getattr(raw, "duplicates", ())
        if duplicates:
            raise self.error(node_id, f"field {duplicates[0]!r} given more than once")

    def node(self, raw: Any, node_id: str) -> Node:
        if not isinstance(raw, dict):
            raise self.error(
                node_id, f'expected a node (an object with "type"), got {describe(raw)}'
            )
        self.check_duplicates(raw, node_id)
        if "type" not in raw:
            raise self.error(node_id, f"missing field 'type' (valid types: {_VALID_TYPES})")
        kind = raw["type"]
        spec = NODE_TYPES.get(kind) if isinstance(kind, str) else None
        if spec is None:
            hint = _suggest(kind, list(NODE_TYPES))
            raise self.error(
                node_id, f"unknown node type {describe(kind)} ({hint}valid types: {_VALID_TYPES})"
            )
        allowed = spec.keys
        for key in raw:
            if key not in allowed:
                hint = _suggest(key, allowed)
                raise self.error(
                    node_id,
                    f"unknown field {key!r} for {kind} ({hint}allowed: {', '.join(allowed[1:])})",
                )
        kwargs: dict[str, Any] = {}
        if "name" in raw:
            kwargs["name"] = self.scalar(NAME_FIELD.validate, "name", raw["name"], node_id)
        for field in spec.fields:
            if field.key not in raw:
                if field.required:
                    raise self.error(
                        node_id, f"{kind}: missing field {field.key!r}{_needs(field.key)}"
                    )
                continue
            value = raw[field.key]
            if field.key == "child":
                kwargs[field.attr] = self.child(value, node_id, 0, spec)
            elif field.key == "children":
                if not isinstance(value, list):
                    raise self.error(
                        node_id, f"children: expected a list of nodes, got {describe(value)}"
                    )
                kwargs[field.attr] = tuple(
                    self.child(item, node_id, index, spec) for index, item in enumerate(value)
                )
            else:
                kwargs[field.attr] = self.scalar(field.validate, field.key, value, node_id)
        if kwargs.get("synchronise") is False and kwargs.get("policy") != "all":
            raise self.error(
                node_id,
                f"synchronise: false needs policy 'all', got {describe(kwargs.get('policy'))}",
            )
        return spec.cls(**kwargs)

    def scalar(self, validate: Any, key: str, value: Any, node_id: str) -> Any:
        try:
            return validate(value)
        except FieldError as exc:
            raise self.error(node_id, f"{key}: {exc}") from None

    def child(self, raw: Any, parent_id: str, index: int, spec: NodeSpec) -> Node:
        name = raw.get("name") if isinstance(raw, dict) else None
        child_id = f"{parent_id}/{name if valid_name(name) else index}"
        node = self.node(raw, child_id)
        if spec.leaf_child and not isinstance(node, Action | Condition):
            raise self.error(
                parent_id,
                f"child: expected an action or condition (the template called with each"
                f" candidate), got a {node.kind}",
            )
        return node


def _needs(key: str) -> str:
    if key == "children":
        return " (a list of child nodes)"
    if key == "child":
        return " (one child node)"
    return ""
