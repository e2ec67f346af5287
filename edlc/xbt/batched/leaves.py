"""Calling leaves from the batched evaluator (batched form, or a per-agent fallback).

Every wrapper takes ``(ctx, agents)`` (templates also ``args``) with ``agents`` a sorted, non-empty
``int64`` array and returns arrays aligned with it. A leaf with only a reference form is called
as ``fn(ctx.agent(i))`` for each agent in order, so any leaf works in the batched evaluator.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from edlc.xbt._tree import LeafRef
from edlc.xbt.batched.base import Kernel, Mask
from edlc.xbt.errors import XbtError
from edlc.xbt.reference.base import as_result

__all__ = [
    "action_kernel",
    "condition_caller",
    "condition_kernel",
    "generator_caller",
    "key_caller",
]

I8, F64, I64 = np.int8, np.float64, np.int64


def _check_len(node_id: str, what: str, arr: np.ndarray, k: int) -> None:
    if arr.shape != (k,):
        raise XbtError(
            f"node {node_id}: batched {what} returned shape {arr.shape}, expected ({k},)"
        )


def _check_status(node_id: str, st: np.ndarray) -> None:
    if st.min() < 1 or st.max() > 3:
        bad = st[(st < 1) | (st > 3)][0]
        raise XbtError(f"node {node_id}: action returned invalid status {int(bad)}")


def action_kernel(ref: LeafRef, node_id: str, template: bool, validate: bool) -> Kernel:
    """The kernel of an action leaf: ``(ctx, agents[, args]) -> (status int8, reward float64)``."""
    fn = ref.batched
    if fn is not None:
        if template:

            def batched_action_arg(
                ctx: Any, agents: np.ndarray, args: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
                st, rw = fn(ctx, agents, args)
                st, rw = np.asarray(st, I8), np.asarray(rw, F64)
                if validate:
                    _check_len(node_id, "action status", st, len(agents))
                    _check_len(node_id, "action reward", rw, len(agents))
                    _check_status(node_id, st)
                return st, rw

            return batched_action_arg

        def batched_action(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            st, rw = fn(ctx, agents)
            st, rw = np.asarray(st, I8), np.asarray(rw, F64)
            if validate:
                _check_len(node_id, "action status", st, len(agents))
                _check_len(node_id, "action reward", rw, len(agents))
                _check_status(node_id, st)
            return st, rw

        return batched_action

    ref_fn = ref.fn
    assert ref_fn is not None

    def per_agent(
        ctx: Any, agents: np.ndarray, args: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        k = len(agents)
        st, rw = np.empty(k, I8), np.empty(k, F64)
        extra = args.tolist() if args is not None else None
        for j, a in enumerate(agents.tolist()):
            value = ref_fn(ctx.agent(a)) if extra is None else ref_fn(ctx.agent(a), extra[j])
            st[j], rw[j] = as_result(value, node_id)
        return st, rw

    return per_agent


def condition_caller(ref: LeafRef, node_id: str, template: bool, validate: bool) -> Mask:
    """``(ctx, agents[, args]) -> bool[k]`` for a condition (leaf or guard)."""
    fn = ref.batched
    if fn is not None:

        def batched_condition(ctx: Any, agents: np.ndarray, *args: np.ndarray) -> np.ndarray:
            ok = np.asarray(fn(ctx, agents, *args), dtype=bool)
            if validate:
                _check_len(node_id, "condition", ok, len(agents))
            return ok

        return batched_condition
    pred = ref.fn
    assert pred is not None

    def per_agent(ctx: Any, agents: np.ndarray, args: np.ndarray | None = None) -> np.ndarray:
        if args is None:
            return np.fromiter((bool(pred(ctx.agent(a))) for a in agents.tolist()), bool)
        return np.fromiter(
            (
                bool(pred(ctx.agent(a), x))
                for a, x in zip(agents.tolist(), args.tolist(), strict=True)
            ),
            bool,
        )

    return per_agent


def condition_kernel(ref: LeafRef, node_id: str, template: bool, validate: bool) -> Kernel:
    """The kernel of a condition leaf: SUCCEEDED where it holds, else FAILED; reward 0."""
    call = condition_caller(ref, node_id, template, validate)
    zeros = np.zeros(0, F64)

    def condition(ctx: Any, agents: np.ndarray, *args: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nonlocal zeros
        ok = call(ctx, agents, *args)
        if len(zeros) < len(ok):
            zeros = np.zeros(len(ok), F64)
            zeros.flags.writeable = False  # shared: nobody writes into returned arrays
        # False -> FAILED (2), True -> SUCCEEDED (1)
        return np.subtract(2, ok.view(np.uint8), dtype=I8), zeros[: len(ok)]

    return condition


def _values_array(flat: list[Any]) -> np.ndarray:
    if not flat:
        return np.zeros(0, I64)
    try:
        arr = np.asarray(flat)
    except ValueError:  # ragged sequences as candidates
        arr = np.zeros(0)
    if arr.ndim != 1 or len(arr) != len(flat):  # e.g. tuples as candidates: keep them as objects
        arr = np.empty(len(flat), dtype=object)
        arr[:] = flat
    return arr


def generator_caller(ref: LeafRef, node_id: str, validate: bool) -> Callable[..., Any]:
    """``(ctx, agents) -> (offsets int64[k+1], values[offsets[-1]])`` for a generator."""
    fn = ref.batched
    if fn is not None:

        def batched_generator(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            offsets, values = fn(ctx, agents)
            offsets, values = np.asarray(offsets, I64), np.asarray(values)
            if validate:
                _check_len(node_id, "generator offsets", offsets, len(agents) + 1)
                if offsets[0] != 0 or offsets[-1] != len(values) or np.any(np.diff(offsets) < 0):
                    raise XbtError(f"node {node_id}: generator returned malformed CSR offsets")
            return offsets, values

        return batched_generator
    gen = ref.fn
    assert gen is not None

    def per_agent(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lists = [list(gen(ctx.agent(a))) for a in agents.tolist()]
        offsets = np.zeros(len(lists) + 1, I64)
        offsets[1:] = np.cumsum([len(c) for c in lists], dtype=I64)
        return offsets, _values_array([x for c in lists for x in c])

    return per_agent


def key_caller(ref: LeafRef, node_id: str, validate: bool) -> Callable[..., np.ndarray]:
    """``(ctx, agents) -> int64[k]`` for a q_choice key."""
    fn = ref.batched
    if fn is not None:

        def batched_key(ctx: Any, agents: np.ndarray) -> np.ndarray:
            keys = np.asarray(fn(ctx, agents), I64)
            if validate:
                _check_len(node_id, "key", keys, len(agents))
            return keys

        return batched_key
    keyfn = ref.fn
    assert keyfn is not None

    def per_agent(ctx: Any, agents: np.ndarray) -> np.ndarray:
        return np.fromiter((int(keyfn(ctx.agent(a))) for a in agents.tolist()), I64, len(agents))

    return per_agent
