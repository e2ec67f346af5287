"""Hypothesis strategy: random trees of every node type over uniquely named scripted leaves."""

from __future__ import annotations

import itertools

from hypothesis import strategies as st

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

LEAVES = ("action", "condition", "external_choice", "q_choice")
COMPOSITES = ("sequence", "choice", "parallel", "plan")
DECORATORS = ("negate", "when", "until", "suppress_failure", "repeat", "retry", "timeout")
ALL_KINDS = LEAVES + COMPOSITES + DECORATORS


@st.composite
def engine_trees(
    draw: st.DrawFn,
    max_nodes: int = 16,
    max_depth: int = 4,
    kinds: tuple[str, ...] = ALL_KINDS,
) -> Node:
    """A random tree; every leaf, guard, generator and key has its own name."""
    counter = itertools.count()
    budget = [max_nodes]

    def fresh(prefix: str) -> str:
        return f"{prefix}{next(counter)}"

    def name() -> str | None:
        return fresh("n") if draw(st.integers(0, 5)) == 0 else None

    def template() -> Node:
        return Action(fresh("t")) if draw(st.integers(0, 3)) else Condition(fresh("u"))

    def node(depth: int) -> Node:
        budget[0] -= 1
        if depth >= max_depth or budget[0] <= 0:
            allowed = [k for k in kinds if k in LEAVES]
        elif depth == 0:  # the root: something with children
            allowed = [k for k in kinds if k not in LEAVES] or list(kinds)
        else:  # composites weighted up so trees are not mostly leaves
            allowed = list(kinds) + [k for k in kinds if k in COMPOSITES] * 2
        kind = draw(st.sampled_from(allowed))
        if kind == "action":
            return Action(fresh("a"), name=name())
        if kind == "condition":
            return Condition(fresh("c"), name=name())
        if kind == "external_choice":
            return ExternalChoice(fresh("g"), template(), name=name())
        if kind == "q_choice":
            return QChoice(
                fresh("g"),
                template(),
                fresh("k"),
                epsilon=draw(st.sampled_from([0.0, 0.3, 1.0])),
                alpha=draw(st.sampled_from([0.5, 1.0])),
                initial=draw(st.sampled_from([0.0, 1.5])),
                name=name(),
            )
        if kind in COMPOSITES:
            kids = tuple(node(depth + 1) for _ in range(draw(st.sampled_from([0, 1, 2, 2, 3, 3]))))
            if kind == "sequence":
                return Sequence(kids, memory=draw(st.booleans()), name=name())
            if kind == "choice":
                return Choice(kids, memory=draw(st.booleans()), name=name())
            if kind == "plan":
                return Plan(kids, name=name())
            policy = draw(st.sampled_from(["all", "any", "success_on_one"]))
            sync = draw(st.booleans()) if policy == "all" else True
            return Parallel(kids, policy, synchronise=sync, name=name())
        child = node(depth + 1)
        if kind == "negate":
            return Negate(child, name=name())
        if kind == "suppress_failure":
            return SuppressFailure(child, name=name())
        if kind == "when":
            return When(fresh("w"), child, name=name())
        if kind == "until":
            return Until(fresh("w"), child, name=name())
        times = draw(st.integers(1, 3))
        if kind == "repeat":
            return Repeat(child, times, name=name())
        if kind == "retry":
            return Retry(child, times, name=name())
        return Timeout(child, times, name=name())

    return node(0)
