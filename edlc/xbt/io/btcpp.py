"""Importing BehaviorTree.CPP (v4) XML trees, as Groot2 draws them, into XBT trees.

:func:`import_btcpp` reads the subset of BT.CPP's XML that maps onto XBT nodes and returns the
tree with notes on the mappings that are close rather than exact (see ``docs/xbt-semantics.md``,
"Other libraries", for the table and every difference):

==============================  ===============================================================
BT.CPP element                  XBT node
==============================  ===============================================================
``Sequence``                    ``sequence`` (memory): exact
``SequenceWithMemory``          ``sequence`` (memory); after a failure BT.CPP resumes at the
                                failed child, XBT restarts from the first (a note)
``ReactiveSequence``            ``sequence`` with ``memory = false``
``Fallback``                    ``choice`` (memory)
``ReactiveFallback``            ``choice`` with ``memory = false``
``Parallel``                    ``parallel``: ``success_count``/``failure_count`` (-1: all)
                                ``n``/``1`` -> ``all``, ``1``/``n`` -> ``any``, ``1``/``1`` ->
                                ``success_on_one``; other thresholds are refused
``Inverter``                    ``negate``
``ForceSuccess``                ``suppress_failure``
``ForceFailure``                ``negate(suppress_failure(negate(child)))`` (two extra levels)
``Repeat num_cycles=n``         ``repeat times=n`` (``-1``, forever, is refused)
``RetryUntilSuccessful``        ``retry times=num_attempts`` (``-1`` refused)
``Timeout msec=m``              ``timeout ticks=ceil(m / tick_ms)``: needs ``tick_ms``
``SubTree ID=X`` (or ``<X/>``)  the ``BehaviorTree ID=X`` of the same file, inlined
``Action``/``Condition ID=a``,  ``action``/``condition`` with leaf ``a``; a custom tag is a
custom tag ``<a .../>``         condition if ``TreeNodesModel`` declares it one, else an action
==============================  ===============================================================

A leaf's attributes (its ports, literal values only) become part of its leaf name,
``a(key=value, ...)`` in document order; ``name`` names the node (node ids use it). Two attributes
are the XBT way of giving a leaf arguments: ``generate="g"`` makes the leaf the template of an
``external_choice`` over the candidates of generator ``g`` (plus ``key``, ``epsilon``, ``alpha``,
``initial``: a ``q_choice``). Anything else (other BT.CPP nodes, ``include``, blackboard ports
``{x}``, pre/post conditions ``_skipIf``..., subtree port remapping) is refused with one line
naming the element and its line: :class:`BtcppImportError`. Metadata (``_uid``, ``_fullpath``,
``_description``, ``_autoremap``, ``project_name``) is ignored.

The XML is parsed with :mod:`xml.parsers.expat` into :mod:`xml.etree.ElementTree` elements,
keeping each element's line number.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal
from xml.parsers import expat

from edlc.xbt._tree import index_tree
from edlc.xbt.errors import TreeFileError, XbtError
from edlc.xbt.io.loader import MAX_TREE_DEPTH
from edlc.xbt.io.schema import Tree, valid_name
from edlc.xbt.nodes import (
    Action,
    Choice,
    Condition,
    ExternalChoice,
    Negate,
    Node,
    Parallel,
    QChoice,
    Repeat,
    Retry,
    Sequence,
    SuppressFailure,
    Timeout,
)

__all__ = ["BTCPP_NODES", "BtcppImportError", "Imported", "import_btcpp", "load_btcpp"]

BTCPP_NODES = (
    "Sequence",
    "SequenceWithMemory",
    "ReactiveSequence",
    "Fallback",
    "ReactiveFallback",
    "Parallel",
    "Inverter",
    "ForceSuccess",
    "ForceFailure",
    "Repeat",
    "RetryUntilSuccessful",
    "Timeout",
    "SubTree",
    "Action",
    "Condition",
)
"""The BT.CPP elements the importer maps (besides custom leaf tags)."""

_UNSUPPORTED = frozenset(
    {
        "AsyncFallback",
        "AsyncSequence",
        "SequenceStar",
        "ParallelAll",
        "IfThenElse",
        "WhileDoElse",
        "TryCatch",
        "Switch2",
        "Switch3",
        "Switch4",
        "Switch5",
        "Switch6",
        "ManualSelector",
        "KeepRunningUntilFailure",
        "Delay",
        "RunOnce",
        "AlwaysSuccess",
        "AlwaysFailure",
        "Script",
        "ScriptCondition",
        "SetBlackboard",
        "UnsetBlackboard",
        "Sleep",
        "Precondition",
        "WasEntryUpdated",
        "SkipUnlessUpdated",
        "WaitValueUpdate",
        "LoopInt",
        "LoopDouble",
        "LoopString",
        "LoopBool",
        "SubTreePlus",
        "BlackboardCheckInt",
        "BlackboardCheckDouble",
        "BlackboardCheckString",
        "BlackboardCheckBool",
        "Control",
        "Decorator",
        "include",
        "BehaviorTree",
        "TreeNodesModel",
        "root",
    }
)
"""BT.CPP built-ins (and structural elements out of place) that are refused, not taken as leaves."""

_COMPOSITES = frozenset(
    {"Sequence", "SequenceWithMemory", "ReactiveSequence", "Fallback", "ReactiveFallback"}
)
_DECORATORS = frozenset(
    {"Inverter", "ForceSuccess", "ForceFailure", "Repeat", "RetryUntilSuccessful", "Timeout"}
)
_PARAMS = {"Repeat": "num_cycles", "RetryUntilSuccessful": "num_attempts", "Timeout": "msec"}
_CHOICE_ATTRS = ("generate", "key", "epsilon", "alpha", "initial")
_METADATA = frozenset({"_uid", "_fullpath", "_description", "_autoremap"})
"""Attributes ignored wherever they appear: BT.CPP's own metadata (``WriteTreeToXML`` writes
``_uid``/``_fullpath``), Groot2's descriptions, and ``_autoremap`` (there is no blackboard)."""


class BtcppImportError(TreeFileError):
    """A BT.CPP XML file cannot be imported; the message names the file, line and element."""


@dataclass(frozen=True)
class Imported:
    """The result of an import.

    Attributes:
        tree: The XBT tree document (its name is the main tree's ID).
        notes: One line per mapping that is close rather than exact (with its line number).
    """

    tree: Tree
    notes: tuple[str, ...]


class _Parsed:
    """The XML as ElementTree elements with their line numbers (from expat)."""

    def __init__(self, text: str, filename: str) -> None:
        self.lines: dict[int, int] = {}
        self.filename = filename
        stack: list[ET.Element] = []
        roots: list[ET.Element] = []
        parser = expat.ParserCreate()
        parser.ordered_attributes = True

        def start(tag: str, attrs: list[str]) -> None:
            element = ET.Element(tag, dict(zip(attrs[::2], attrs[1::2], strict=True)))
            self.lines[id(element)] = parser.CurrentLineNumber
            if stack:
                stack[-1].append(element)
            else:
                roots.append(element)
            stack.append(element)

        def end(tag: str) -> None:
            stack.pop()

        parser.StartElementHandler = start
        parser.EndElementHandler = end
        try:
            parser.Parse(text, True)
        except expat.ExpatError as exc:
            message = expat.errors.messages[exc.code] if exc.code is not None else str(exc)
            raise BtcppImportError(
                f"{filename}: line {exc.lineno}: malformed XML: {message}"
            ) from None
        self.root = roots[0]

    def line(self, element: ET.Element) -> int:
        return self.lines[id(element)]

    def error(self, element: ET.Element, message: str) -> BtcppImportError:
        return BtcppImportError(
            f"{self.filename}: line {self.line(element)}: <{element.tag}>: {message}"
        )


class _Importer:
    def __init__(self, parsed: _Parsed, tick_ms: float | None, main: str | None) -> None:
        self.p = parsed
        self.tick_ms = tick_ms
        self.main = main
        self.notes: list[str] = []
        self.trees: dict[str, ET.Element] = {}
        self.conditions: set[str] = set()
        self.inlining: list[str] = []
        self.depth = 0

    def note(self, element: ET.Element, text: str) -> None:
        self.notes.append(f"line {self.p.line(element)}: <{element.tag}>: {text}")

    # ---------------------------------------------------------------------------- document
    def document(self) -> Tree:
        root = self.p.root
        if root.tag != "root":
            raise self.p.error(root, "expected <root> (a BT.CPP XML document) at the top level")
        self.attributes(root, ("BTCPP_format", "main_tree_to_execute", "project_name"))
        version = root.get("BTCPP_format")
        if version is not None and version != "4":
            raise self.p.error(root, f"BTCPP_format {version!r}: only version 4 is supported")
        for element in root:
            if element.tag == "BehaviorTree":
                self.attributes(element, ("ID",))
                tree_id = element.get("ID")
                if tree_id is None:
                    raise self.p.error(element, "missing attribute 'ID'")
                if tree_id in self.trees:
                    raise self.p.error(element, f"BehaviorTree ID {tree_id!r} given twice")
                self.trees[tree_id] = element
            elif element.tag == "TreeNodesModel":
                for model in element:
                    if model.tag == "Condition" and model.get("ID"):
                        self.conditions.add(model.get("ID", ""))
            elif element.tag == "include":
                raise self.p.error(element, "includes are not supported (one file only)")
            else:
                raise self.p.error(element, "unexpected element under <root>")
        if not self.trees:
            raise self.p.error(root, "no <BehaviorTree> element")
        main = self.main or root.get("main_tree_to_execute")
        if main is None:
            if len(self.trees) > 1:
                raise self.p.error(
                    root,
                    "several <BehaviorTree> elements: give main_tree_to_execute (or --main)",
                )
            main = next(iter(self.trees))
        if main not in self.trees:
            raise self.p.error(root, f"main tree {main!r}: no BehaviorTree with that ID")
        node = self.tree(main, self.trees[main])
        name = main if valid_name(main) else None
        return Tree(node, name=name, description=f"imported from BT.CPP XML {self.p.filename}")

    def tree(self, tree_id: str, element: ET.Element) -> Node:
        if tree_id in self.inlining:
            raise self.p.error(element, f"BehaviorTree {tree_id!r} includes itself (recursion)")
        kids = list(element)
        if len(kids) != 1:
            raise self.p.error(element, f"expected one root node, got {len(kids)}")
        self.inlining.append(tree_id)
        try:
            return self.node(kids[0])
        finally:
            self.inlining.pop()

    # ---------------------------------------------------------------------------- nodes
    def attributes(self, element: ET.Element, allowed: tuple[str, ...]) -> None:
        for key in element.attrib:
            if key not in allowed and key not in _METADATA:
                if key.startswith("_"):
                    what = "pre/post conditions and other reserved attributes are not supported"
                else:
                    what = f"allowed: {', '.join(allowed) or 'none'}"
                raise self.p.error(element, f"unsupported attribute {key!r} ({what})")

    def name(self, element: ET.Element) -> str | None:
        name = element.get("name")
        if name is None:
            return None
        if not valid_name(name):
            raise self.p.error(
                element, f"name {name!r}: needs a non-empty name without '/' or outer spaces"
            )
        return name

    def children(self, element: ET.Element) -> tuple[Node, ...]:
        kids = [self.node(child) for child in element]
        seen: set[str] = set()
        out = []
        for kid in kids:  # sibling names must be unique (they are node ids): keep the first
            if kid.name is not None and kid.name in seen:
                kid = _renamed(kid, None)
            if kid.name is not None:
                seen.add(kid.name)
            out.append(kid)
        return tuple(out)

    def node(self, e: ET.Element) -> Node:
        self.depth += 1
        try:
            if self.depth >= MAX_TREE_DEPTH:  # the document is one more level in a file
                raise self.p.error(
                    e,
                    f"the tree nests more than {MAX_TREE_DEPTH - 1} nodes deep, subtrees inlined "
                    f"(XBT files hold at most {MAX_TREE_DEPTH} levels)",
                )
            return self._node(e)
        finally:
            self.depth -= 1

    def _node(self, e: ET.Element) -> Node:
        tag = e.tag
        if tag in _COMPOSITES:
            self.attributes(e, ("name",))
            kids = self.children(e)
            if tag == "SequenceWithMemory":
                self.note(
                    e,
                    "sequence with memory: after a failure BT.CPP resumes at the failed child, "
                    "XBT restarts from the first child",
                )
            memory = not tag.startswith("Reactive")
            if "Sequence" in tag:
                return Sequence(kids, memory=memory, name=self.name(e))
            return Choice(kids, memory=memory, name=self.name(e))
        if tag == "Parallel":
            return self.parallel(e)
        if tag in _DECORATORS:
            return self.decorator(e)
        if tag == "SubTree" or (tag in self.trees and tag not in _UNSUPPORTED):
            return self.subtree(e)
        if tag in _UNSUPPORTED:
            raise self.p.error(
                e, f"BT.CPP node not supported (supported: {', '.join(BTCPP_NODES)})"
            )
        return self.leaf(e)

    def parallel(self, e: ET.Element) -> Node:
        self.attributes(e, ("name", "success_count", "failure_count"))
        kids = self.children(e)
        n = len(kids)
        if not n:
            raise self.p.error(e, "a Parallel needs children")
        success = self.threshold(e, "success_count", -1, n)
        failure = self.threshold(e, "failure_count", 1, n)
        policy: Literal["all", "any", "success_on_one"]
        if (success, failure) == (n, 1):
            policy = "all"
        elif (success, failure) == (1, n):
            policy = "any"
        elif (success, failure) == (1, 1):
            policy = "success_on_one"
        else:
            raise self.p.error(
                e,
                f"success_count={success}, failure_count={failure} of {n} children maps onto no "
                f"XBT policy (all: {n}/1, any: 1/{n}, success_on_one: 1/1)",
            )
        self.note(
            e,
            f"parallel {policy}: BT.CPP decides after each child and does not tick the rest "
            "that tick; XBT ticks every (unfinished) child, then decides",
        )
        return Parallel(kids, policy, name=self.name(e))

    def threshold(self, e: ET.Element, key: str, default: int, n: int) -> int:
        raw = e.get(key)
        value = default if raw is None else self.integer(e, key, raw)
        return max(n + value + 1, 0) if value < 0 else value

    def integer(self, e: ET.Element, key: str, raw: str) -> int:
        try:
            return int(raw.strip())
        except ValueError:
            if "{" in raw:
                raise self.p.error(
                    e, f"{key}={raw!r}: blackboard ports are not supported"
                ) from None
            raise self.p.error(e, f"{key}={raw!r}: expected an integer") from None

    def decorator(self, e: ET.Element) -> Node:
        tag = e.tag
        param = _PARAMS.get(tag)
        self.attributes(e, ("name", param) if param else ("name",))
        kids = self.children(e)
        if len(kids) != 1:
            raise self.p.error(e, f"a decorator needs exactly one child, got {len(kids)}")
        (child,) = kids
        name = self.name(e)
        if tag == "Inverter":
            return Negate(child, name=name)
        if tag == "ForceSuccess":
            return SuppressFailure(child, name=name)
        if tag == "ForceFailure":
            self.note(e, "ForceFailure is negate(suppress_failure(negate(...))): two extra levels")
            return Negate(SuppressFailure(Negate(child)), name=name)
        assert param is not None
        raw = e.get(param)
        if raw is None:
            raise self.p.error(e, f"missing attribute {param!r}")
        value = self.integer(e, param, raw)
        if tag == "Timeout":
            if self.tick_ms is None:
                raise self.p.error(
                    e, f"msec={value}: XBT timeouts count ticks: give the tick length (--tick-ms)"
                )
            if value < 1:
                raise self.p.error(e, f"msec={value}: expected a positive integer")
            return Timeout(child, max(1, math.ceil(value / self.tick_ms)), name=name)
        if value < 1:
            forever = " (-1, forever, has no XBT counterpart)" if value == -1 else ""
            raise self.p.error(e, f"{param}={value}: expected a positive integer{forever}")
        self.note(
            e,
            f"{tag}: a child that was RUNNING and then finishes is re-run in the same tick by "
            "BT.CPP, on the next tick by XBT",
        )
        if tag == "Repeat":
            return Repeat(child, value, name=name)
        return Retry(child, value, name=name)

    def subtree(self, e: ET.Element) -> Node:
        if e.tag == "SubTree":
            tree_id = e.get("ID")
            if tree_id is None:
                raise self.p.error(e, "missing attribute 'ID'")
        else:
            tree_id = e.tag
        for key in e.attrib:
            if key not in ("ID", "name") and key not in _METADATA:
                raise self.p.error(
                    e, f"unsupported attribute {key!r} (subtree port remapping is not supported)"
                )
        if tree_id not in self.trees:
            raise self.p.error(e, f"no BehaviorTree with ID {tree_id!r} in this file")
        if len(list(e)):
            raise self.p.error(e, "a SubTree has no children")
        node = self.tree(tree_id, self.trees[tree_id])
        name = self.name(e) or node.name or (tree_id if valid_name(tree_id) else None)
        return _renamed(node, name)

    def leaf(self, e: ET.Element) -> Node:
        if e.tag in ("Action", "Condition"):
            leaf = e.get("ID")
            if leaf is None:
                raise self.p.error(e, "missing attribute 'ID'")
            condition = e.tag == "Condition"
            skip = {"ID", "name"}
        else:
            leaf, condition, skip = e.tag, e.tag in self.conditions, {"name"}
        if len(list(e)):
            raise self.p.error(
                e, "custom control or decorator nodes are not supported (a leaf has no children)"
            )
        ports: list[str] = []
        choice: dict[str, str] = {}
        for key, value in e.attrib.items():
            if key in skip or key in _METADATA:
                continue
            if key.startswith("_"):
                raise self.p.error(
                    e, f"unsupported attribute {key!r} (pre/post conditions are not supported)"
                )
            if key in _CHOICE_ATTRS:
                choice[key] = value
            elif "{" in value:
                raise self.p.error(e, f"{key}={value!r}: blackboard ports are not supported")
            else:
                ports.append(f"{key}={value}")
        full = f"{leaf}({', '.join(ports)})" if ports else leaf
        if not valid_name(full):
            raise self.p.error(e, f"leaf name {full!r}: needs a name without '/' or outer spaces")
        name = self.name(e)
        template: Node = Condition(full) if condition else Action(full)
        if not choice:
            return _renamed(template, name)
        return self.choice(e, template, choice, name)

    def choice(
        self, e: ET.Element, template: Node, attrs: dict[str, str], name: str | None
    ) -> Node:
        generate = attrs.get("generate")
        if generate is None or not valid_name(generate):
            raise self.p.error(e, f"{', '.join(attrs)} given without a valid 'generate'")
        if "key" not in attrs:
            extra = [k for k in attrs if k != "generate"]
            if extra:
                raise self.p.error(e, f"{extra[0]!r} needs 'key' (a q_choice)")
            return ExternalChoice(generate, template, name=name)
        key = attrs["key"]
        if not valid_name(key):
            raise self.p.error(e, f"key {key!r}: expected a key name")
        numbers: dict[str, float] = {}
        for field in ("epsilon", "alpha", "initial"):
            if field in attrs:
                try:
                    numbers[field] = float(attrs[field])
                except ValueError:
                    raise self.p.error(e, f"{field}={attrs[field]!r}: expected a number") from None
                if not math.isfinite(numbers[field]) or (
                    field != "initial" and not 0.0 <= numbers[field] <= 1.0
                ):
                    raise self.p.error(e, f"{field}={attrs[field]!r}: out of range")
        return QChoice(generate, template, key, name=name, **numbers)


def _renamed(node: Node, name: str | None) -> Node:
    return node if node.name == name else replace(node, name=name)


def import_btcpp(
    text: str,
    *,
    filename: str = "<xml>",
    tick_ms: float | None = None,
    main: str | None = None,
) -> Imported:
    """Convert a BT.CPP v4 XML document into an XBT tree.

    Args:
        text: The XML text.
        filename: The name used in messages.
        tick_ms: The length of one XBT tick in milliseconds (converts ``Timeout msec``); without
            it a ``Timeout`` is refused.
        main: The ID of the tree to convert (as BT.CPP's ``createTree(ID)``); default: the
            root's ``main_tree_to_execute``, else the only ``BehaviorTree``.

    Returns:
        The tree and the notes on close-but-not-exact mappings.

    Raises:
        BtcppImportError: Malformed XML, an unsupported element or attribute (one line naming the
            element and its line number).
    """
    if tick_ms is not None and not (math.isfinite(tick_ms) and tick_ms > 0):
        raise BtcppImportError(f"{filename}: tick_ms must be a positive number, got {tick_ms}")
    importer = _Importer(_Parsed(text, filename), tick_ms, main)
    tree = importer.document()
    try:
        index_tree(tree.root)
    except XbtError as exc:
        raise BtcppImportError(f"{filename}: {exc}") from None
    return Imported(tree, tuple(importer.notes))


def load_btcpp(
    path: str | os.PathLike[str], *, tick_ms: float | None = None, main: str | None = None
) -> Imported:
    """Read and convert a BT.CPP XML file (see :func:`import_btcpp`)."""
    text = Path(path).read_text(encoding="utf-8")
    return import_btcpp(text, filename=str(path), tick_ms=tick_ms, main=main)
