"""The tree as text: one node per line, box-drawing branches, an aligned column of node ids.

Example (``render_text(load("edlc/data/xbt/rescue.json"))``, first lines)::

    choice memory=true                           rescue-robot
    ├── when at_home                             rescue-robot/home
    │   └── sequence memory=true                 rescue-robot/home/0
"""

from __future__ import annotations

from edlc.xbt.io.schema import NODE_TYPES, Tree
from edlc.xbt.nodes import Node

__all__ = ["describe_node", "node_label", "node_parts", "render_text", "walk"]

_UNICODE = ("├── ", "└── ", "│   ", "    ")
_ASCII = ("|-- ", "`-- ", "|   ", "    ")
_MAIN_FIELD = {"leaf", "condition"}


def walk(root: Node) -> list[tuple[str, Node, int, tuple[bool, ...]]]:
    """The nodes in pre-order as ``(id, node, depth, last_flags)``.

    ``last_flags[i]`` tells whether the ancestor (or the node itself) at depth ``i + 1`` is the last
    of its siblings. Ids are those of :func:`edlc.xbt.nodes.iter_nodes`.
    """
    out: list[tuple[str, Node, int, tuple[bool, ...]]] = []

    def visit(node: Node, node_id: str, lasts: tuple[bool, ...]) -> None:
        out.append((node_id, node, len(lasts), lasts))
        kids = node.children
        for index, child in enumerate(kids):
            child_id = f"{node_id}/{child.name if child.name else index}"
            visit(child, child_id, (*lasts, index == len(kids) - 1))

    visit(root, root.name or "root", ())
    return out


def node_parts(node: Node) -> tuple[str, list[str]]:
    """Split a node's description into a head and parameters.

    Sequences and choices always show ``memory``, parallels with policy ``all`` always show
    ``synchronise`` (booleans as in files: ``true``/``false``).

    Returns:
        The kind with the leaf or condition name (``"when at_home"``) and the other parameters as
        ``key=value`` strings (``["times=3"]``, ``["memory=false"]``).
    """
    spec = NODE_TYPES.get(node.kind)
    head, params = node.kind, []
    for field in spec.fields if spec else ():
        if field.key in ("child", "children"):
            continue
        value = getattr(node, field.attr)
        if field.key in _MAIN_FIELD:
            head = f"{head} {value}"
        elif field.key == "synchronise" and getattr(node, "policy", None) != "all":
            continue  # meaningful (and shown) with policy "all" only
        elif isinstance(value, bool):
            params.append(f"{field.key}={'true' if value else 'false'}")
        else:
            params.append(f"{field.key}={value}")
    return head, params


def describe_node(node: Node) -> str:
    """The node's kind and parameters on one line, e.g. ``when at_home``, ``repeat times=3``."""
    head, params = node_parts(node)
    return " ".join([head, *params])


def node_label(node: Node) -> str:
    """:func:`describe_node` followed by the node's name in quotes, if it has one."""
    text = describe_node(node)
    return f'{text} "{node.name}"' if node.name else text


def render_text(tree: Tree | Node, *, ids: bool = True, unicode: bool = True) -> str:
    """Render a tree as indented text, one node per line.

    Args:
        tree: A tree document or a node.
        ids: Append each node's id in an aligned column (else named nodes show their name).
        unicode: Box-drawing characters; ``False``: 7-bit ASCII only.

    Returns:
        The lines, ending with a newline.
    """
    root = tree.root if isinstance(tree, Tree) else tree
    tee, corner, pipe, blank = _UNICODE if unicode else _ASCII
    rows: list[tuple[str, str]] = []
    for node_id, node, depth, lasts in walk(root):
        prefix = "".join(blank if last else pipe for last in lasts[:-1])
        if depth:
            prefix += corner if lasts[-1] else tee
        rows.append((prefix + (describe_node(node) if ids else node_label(node)), node_id))
    if not ids:
        return "\n".join(left for left, _ in rows) + "\n"
    width = max(len(left) for left, _ in rows) + 2
    return "\n".join(f"{left:<{width}}{node_id}" for left, node_id in rows) + "\n"
