"""XBT trees as files: JSON and TOML documents, loaded and dumped round-trip.

A file holds either a tree document or a bare node::

    {"xbt": 1, "name": "rescue", "description": "...",
     "root": {"type": "choice", "name": "rescue-robot", "children": [...]}}

A node is an object with ``"type"`` (the node class's ``kind``: ``action``, ``condition``,
``sequence``, ``choice``, ``parallel``, ``external_choice``, ``q_choice``, ``plan``, ``negate``,
``when``, ``until``, ``suppress_failure``, ``repeat``, ``retry``, ``timeout``), an optional
``"name"`` (it replaces the child index in node ids) and its fields: ``children`` (composites),
``child`` (decorators, external choices), ``leaf``, ``condition``, ``memory``, ``policy``,
``synchronise``, ``times``, ``ticks``, ``generate``, ``key``, ``epsilon``, ``alpha``, ``initial``.
See ``datasets/xbt/README.md``. BehaviorTree.CPP XML is imported by :mod:`edlc.xbt.io.btcpp`.

Example:
    >>> from edlc.xbt.io import dump, loads
    >>> tree = loads('{"type": "when", "condition": "carrying", "child": '
    ...              '{"type": "action", "leaf": "drop_off"}}')
    >>> tree.root.condition, tree.root.child.leaf
    ('carrying', 'drop_off')
    >>> loads(dump(tree, "toml"), "toml") == tree
    True
"""

from edlc.xbt.io.dumper import digest, dump, save, to_data
from edlc.xbt.io.loader import Format, format_of, from_data, load, loads
from edlc.xbt.io.schema import FORMAT_VERSION, NODE_TYPES, Tree

__all__ = [
    "FORMAT_VERSION",
    "NODE_TYPES",
    "Format",
    "Tree",
    "digest",
    "dump",
    "format_of",
    "from_data",
    "load",
    "loads",
    "save",
    "to_data",
]
