"""Hypothesis strategies of random, file-valid XBT trees of all node types (shared by tests)."""

from __future__ import annotations

from hypothesis import strategies as st

from edlc.xbt.io import Tree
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

# Names: printable, no "/", no surrounding spaces; include quotes, backslashes, '#', '<', unicode.
_chars = st.characters(categories=("L", "N", "P", "S"), exclude_characters="/")
names = st.builds(
    lambda head, tail: head + tail,
    _chars,
    st.text(alphabet=st.one_of(_chars, st.just(" ")), max_size=6),
).filter(lambda s: s == s.strip())
leaf_names = st.sampled_from(["go", "at_home", "pick_up", "candidate_edges", 'we"ird\\name', "ünï"])
opt_name = st.none() | names
probability = st.floats(0.0, 1.0, allow_nan=False)
finite = st.floats(allow_nan=False, allow_infinity=False)
positive = st.integers(1, 10**6)

leaves = st.one_of(
    st.builds(Action, leaf=leaf_names, name=opt_name),
    st.builds(Condition, leaf=leaf_names, name=opt_name),
)


def _extend(children: st.SearchStrategy[Node]) -> st.SearchStrategy[Node]:
    many = st.lists(children, min_size=1, max_size=4).map(tuple)
    return st.one_of(
        st.builds(Sequence, nodes=many, memory=st.booleans(), name=opt_name),
        st.builds(Choice, nodes=many, memory=st.booleans(), name=opt_name),
        st.builds(Plan, nodes=many, name=opt_name),
        st.builds(
            Parallel,
            nodes=many,
            policy=st.sampled_from(["all", "any", "success_on_one"]),
            name=opt_name,
        ),
        st.builds(Parallel, nodes=many, policy=st.just("all"), synchronise=st.just(False)),
        st.builds(Negate, child=children, name=opt_name),
        st.builds(SuppressFailure, child=children, name=opt_name),
        st.builds(When, condition=leaf_names, child=children, name=opt_name),
        st.builds(Until, condition=leaf_names, child=children, name=opt_name),
        st.builds(Repeat, child=children, times=positive, name=opt_name),
        st.builds(Retry, child=children, times=positive, name=opt_name),
        st.builds(Timeout, child=children, ticks=positive, name=opt_name),
    )


external = st.one_of(
    st.builds(ExternalChoice, generate=leaf_names, child=leaves, name=opt_name),
    st.builds(
        QChoice,
        generate=leaf_names,
        key=leaf_names,
        child=leaves,
        epsilon=probability,
        alpha=probability,
        initial=finite,
        name=opt_name,
    ),
)

nodes: st.SearchStrategy[Node] = st.recursive(leaves | external, _extend, max_leaves=12)
"""Random trees using every node type."""

trees: st.SearchStrategy[Tree] = st.builds(
    Tree,
    root=nodes,
    name=st.none() | names,
    description=st.none() | st.text(max_size=20),
)
"""Random tree documents (descriptions may contain any text, newlines and quotes included)."""
