"""The tree as a SCEL-style process term (the seed paper defines XBT semantics via SCEL).

The translation (documented with examples in ``docs/xbt-scel.md``); ``P``, ``Q`` are the terms of
the children, ``c`` a condition name, ``self`` the robot's own knowledge repository:

===================  ==========================================  =================================
node                 term (unicode)                              ASCII form
===================  ==========================================  =================================
action ``a``         ``a``                                       same
condition ``c``      ``qry(c)@self``                             same
sequence             ``P ; Q``  (sequential composition)         same
choice               ``P ▷ Q``  (``Q`` runs if ``P`` fails)       ``P |> Q``
sequence, reactive   ``{reactive}(P ; Q)``  (``memory=false``)     same
choice, reactive     ``{reactive}(P ▷ Q)``                       ``{reactive}(P |> Q)``
parallel(policy)     ``all(P | Q)`` / ``any(P | Q)`` /           same
                     ``success_on_one(P | Q)``
parallel, unsync.    ``all{unsynchronised}(P | Q)``              same
when(c)              ``[c] P``  (guard, re-tested every tick)    same
until(c)             ``until[c](P)``                             same
negate               ``negate(P)``                               same
suppress_failure     ``suppress_failure(P)``                     same
repeat/retry(n)      ``repeat[n](P)`` / ``retry[n](P)``          same
timeout(n)           ``timeout[n](P)``                           same
external_choice      ``qry(g, ?X)@self. Σ x ∈ X. a(x)``          ``... sum x in X. a(x)``
q_choice             ``qry(g, ?X)@self. qry(k, ?k)@self.``       ``sum{Q(k, x), ...}``
                     ``Σ{Q(k, x), epsilon=e, alpha=a,``
                     ``initial=q0} x ∈ X. a(x)``
plan                 ``{plan}(P ▷ Q)``                           ``{plan}(P |> Q)``
===================  ==========================================  =================================

Conditions read the knowledge repository (``qry``), generators and keys bind their results
(``qry(g, ?X)@self``); a template condition under an external choice is ``qry(c, x)@self``. The
sum over generated candidates is ordered like ``▷`` (candidates in the generator's preference
order, the next tried when one fails); the annotation ``{Q(k, x), ...}`` says that a ``q_choice``
orders them by its Q estimates, and ``{plan}`` that a ``plan`` orders its children by virtual
execution. Empty composites: ``nil`` (an empty sequence succeeds), ``fail`` (an empty choice fails).

The guard ``[c]`` binds tighter than ``;``, ``▷`` and ``|``; those three are never mixed without
parentheses; the prefix ``qry(...)@self. P`` extends as far right as possible, so it is
parenthesised inside an operator. With ``definitions=True`` every named inner node becomes a
process definition ``name ≜ term`` (``:=`` in ASCII), referenced by name; nodes sharing a name and a
term share one definition, others fall back to their id.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from edlc.xbt.io.schema import Tree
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
    node_ids,
)

__all__ = ["render_scel"]

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
_ATOM, _INFIX, _PREFIX = "atom", "infix", "prefix"


@dataclass(frozen=True)
class _Symbols:
    seq: str
    choice: str
    par: str
    sum: str
    member: str
    define: str


_UNICODE = _Symbols(" ; ", " ▷ ", " | ", "Σ", "∈", " ≜ ")
_ASCII = _Symbols(" ; ", " |> ", " | ", "sum", "in", " := ")


def _ident(name: str) -> str:
    if _IDENT.match(name):
        return name
    return '"' + name.replace("\\", "\\\\").replace('"', '\\"') + '"'


class _Translator:
    def __init__(self, symbols: _Symbols, definitions: bool) -> None:
        self.sym = symbols
        self.definitions = definitions
        self.constants: dict[str, str] = {}  # node id -> constant name
        self.bodies: dict[str, str] = {}  # constant name -> term
        self.order: list[tuple[str, str]] = []  # (id, constant) in post-order

    def term(self, node: Node, node_id: str, *, top: bool = False) -> tuple[str, str]:
        """The term of a node and its syntactic class (atom, infix or prefix)."""
        text, cls = self._term(node, node_id)
        if self.definitions and not top and node.name and node.children:
            constant = self._define(node.name, node_id, text)
            return constant, _ATOM
        return text, cls

    def _define(self, name: str, node_id: str, text: str) -> str:
        constant = _ident(name)
        if self.bodies.get(constant, text) != text:
            constant = _ident(node_id)
        if constant not in self.bodies:
            self.bodies[constant] = text
            self.order.append((node_id, constant))
        self.constants[node_id] = constant
        return constant

    def _kids(self, node: Node, node_id: str) -> list[tuple[str, str]]:
        return [
            self.term(child, f"{node_id}/{child.name if child.name else index}")
            for index, child in enumerate(node.children)
        ]

    @staticmethod
    def _operand(term: tuple[str, str]) -> str:
        text, cls = term
        return text if cls == _ATOM else f"({text})"

    def _infix(self, node: Node, node_id: str, op: str, empty: str) -> tuple[str, str]:
        kids = self._kids(node, node_id)
        if not kids:
            return empty, _ATOM
        if len(kids) == 1:
            return kids[0]
        return op.join(self._operand(k) for k in kids), _INFIX

    def _sum(self, node: ExternalChoice | QChoice, node_id: str) -> tuple[str, str]:
        s = self.sym
        child = node.child
        if isinstance(child, Condition):
            body = f"qry({_ident(child.leaf)}, x)@self"
        elif isinstance(child, Action):
            body = f"{_ident(child.leaf)}(x)"
        else:  # not a file-valid tree; translate the template as a process anyway
            body = self._operand(self.term(child, f"{node_id}/{child.name or 0}"))
        prefix = f"qry({_ident(node.generate)}, ?X)@self. "
        if isinstance(node, QChoice):
            prefix += f"qry({_ident(node.key)}, ?k)@self. "
            note = (
                f"{{Q(k, x), epsilon={node.epsilon!r}, alpha={node.alpha!r},"
                f" initial={node.initial!r}}}"
            )
        else:
            note = ""
        return f"{prefix}{s.sum}{note} x {s.member} X. {body}", _PREFIX

    def _term(self, node: Node, node_id: str) -> tuple[str, str]:
        s = self.sym
        if isinstance(node, Action):
            return _ident(node.leaf), _ATOM
        if isinstance(node, Condition):
            return f"qry({_ident(node.leaf)})@self", _ATOM
        if isinstance(node, Sequence | Choice):
            op, empty = (s.seq, "nil") if isinstance(node, Sequence) else (s.choice, "fail")
            text, cls = self._infix(node, node_id, op, empty)
            if not node.memory and len(node.nodes) > 1:  # re-ticked from the first child
                return f"{{reactive}}({text})", _ATOM
            return text, cls
        if isinstance(node, Parallel):
            kids = self._kids(node, node_id)
            inner = s.par.join(self._operand(k) for k in kids) if kids else "nil"
            note = "{unsynchronised}" if not node.synchronise else ""
            return f"{node.policy}{note}({inner})", _ATOM
        if isinstance(node, Plan):
            text, _ = self._infix(node, node_id, s.choice, "fail")
            return f"{{plan}}({text})", _ATOM
        if isinstance(node, ExternalChoice | QChoice):
            return self._sum(node, node_id)
        if isinstance(node, When):
            (kid,) = self._kids(node, node_id)
            return f"[{_ident(node.condition)}] {self._operand(kid)}", _ATOM
        (kid,) = self._kids(node, node_id)
        if isinstance(node, Until):
            head = f"until[{_ident(node.condition)}]"
        elif isinstance(node, Repeat | Retry):
            head = f"{node.kind}[{node.times}]"
        elif isinstance(node, Timeout):
            head = f"timeout[{node.ticks}]"
        elif isinstance(node, Negate | SuppressFailure):
            head = node.kind
        else:
            raise TypeError(f"cannot translate a {type(node).__name__} node to SCEL")
        return f"{head}({kid[0]})", _ATOM


def render_scel(tree: Tree | Node, *, definitions: bool = False, unicode: bool = True) -> str:
    """Export a tree as a SCEL-style process term (see the module docstring for the translation).

    Args:
        tree: A tree document or a node.
        definitions: Emit one process definition per named inner node (root first) instead of
            a single term.
        unicode: Use ``▷``, ``Σ``, ``∈``, ``≜``; ``False``: ASCII (``|>``, ``sum``, ``in``, ``:=``).

    Returns:
        The term (or the definitions, one per line), ending with a newline.
    """
    root = tree.root if isinstance(tree, Tree) else tree
    root_id = root.name or "root"
    translator = _Translator(_UNICODE if unicode else _ASCII, definitions)
    translator.bodies[_ident(root_id)] = "\0root"  # reserved: a same-named descendant uses its id
    text, _ = translator.term(root, root_id, top=True)
    if not definitions:
        return text + "\n"
    define = translator.sym.define
    lines = [f"{_ident(root_id)}{define}{text}"]
    ids = [node_id for node_id, _ in translator.order]
    position = {node_id: i for i, node_id in enumerate(node_ids(root))}
    for node_id in sorted(ids, key=position.__getitem__):
        constant = translator.constants[node_id]
        lines.append(f"{constant}{define}{translator.bodies[constant]}")
    return "\n".join(lines) + "\n"
