"""The batched kernels of sequence, choice, parallel and plan.

A kernel is ``run(ctx, agents) -> (status int8[k], reward float64[k])``. Local arrays are indexed
by *position* in ``agents`` (``cur`` holds the positions still going); memory arrays by agent id.
Each kernel mirrors the closure of the same node in :mod:`edlc.xbt.reference`, agent by
agent: same children ticked in the same order, rewards summed in the same order.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from edlc.xbt.batched.base import FAILED, I64, INACTIVE, RUNNING, SUCCEEDED, Builder, Kernel
from edlc.xbt.nodes import Choice, Parallel, Sequence

__all__ = ["choice", "parallel", "plan", "sequence"]


def sequence(b: Builder, i: int, depth: int) -> Kernel:
    """Sequence: continue while children succeed; resume at the RUNNING child."""
    return _ordered(b, i, depth, go_on=SUCCEEDED)


def choice(b: Builder, i: int, depth: int) -> Kernel:
    """Choice: continue while children fail; resume at the RUNNING child."""
    return _ordered(b, i, depth, go_on=FAILED)


def _reactive(b: Builder, i: int, depth: int, go_on: int) -> Kernel:
    """Memoryless sequence/choice: from the first child every tick; halt a child left behind."""
    child_ids = b.indexed.children[i]
    kids = [b.build(c, depth) for c in child_ids]
    halts = [b.halter(c, depth, traced=True) for c in child_ids]
    n = len(kids)
    running = b.bank(depth).array(i, I64, 0)  # the child RUNNING on the last tick (0 when idle)
    st_buf, rw_buf = b.buffers()
    positions = b.arange

    def reactive(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = len(agents)
        st, rw = st_buf[:k], rw_buf[:k]
        st.fill(go_on)
        rw.fill(0.0)
        before = running[agents]  # (a copy)
        cur = positions[:k]
        acc = np.zeros(k)
        for j in range(n):
            if not len(cur):
                break
            sub = agents if len(cur) == k else agents[cur]
            cs, cr = kids[j](ctx, sub)
            acc = acc + cr
            stop = (cs != go_on).nonzero()[0]
            if not len(stop):
                continue
            stop_pos, stop_agents, stopped = cur[stop], sub[stop], cs[stop]
            st[stop_pos] = stopped
            rw[stop_pos] = acc[stop]
            left = before[stop_pos]
            behind = left > j  # the child that ran is not reached this tick: halt it
            if behind.any():
                for c in np.unique(left[behind]).tolist():
                    halts[c](stop_agents[left == c])
            running[stop_agents] = (stopped == RUNNING) * j
            keep = (cs == go_on).nonzero()[0]
            cur, acc = cur[keep], acc[keep]
        if len(cur):
            rw[cur] = acc
            running[agents[cur]] = 0
        return st, rw

    return reactive


def _ordered(b: Builder, i: int, depth: int, go_on: int) -> Kernel:
    node = b.indexed.nodes[i]
    assert isinstance(node, Sequence | Choice)
    if not node.memory:
        return _reactive(b, i, depth, go_on)
    kids = [b.build(c, depth) for c in b.indexed.children[i]]
    n = len(kids)
    resume = b.bank(depth).array(i, I64, 0)  # index of the RUNNING child (0 when idle)
    st_buf, rw_buf = b.buffers()
    positions = b.arange

    def ordered(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = len(agents)
        st, rw = st_buf[:k], rw_buf[:k]
        st.fill(go_on)
        if not n:
            rw.fill(0.0)
            return st, rw
        resumed = False
        if n > 1:
            start = resume[agents]
            resumed = bool(np.count_nonzero(start))
        cur = (start == 0).nonzero()[0] if resumed else positions[:k]
        acc = None  # reward so far of the agents in cur (aligned with cur)
        for j in range(n):
            if resumed and j:  # agents resuming at child j join here
                joining = start == j
                if joining.any():
                    joined = np.zeros(k)
                    if acc is not None:
                        joined[cur] = acc
                    joining[cur] = True
                    cur = joining.nonzero()[0]
                    acc = joined[cur]
            m = len(cur)
            if not m:
                continue
            sub = agents if m == k else agents[cur]
            cs, cr = kids[j](ctx, sub)
            acc = cr if acc is None else acc + cr
            cont = cs == go_on
            n_cont = np.count_nonzero(cont)
            if n_cont == m:
                continue
            if n_cont:
                stop = (~cont).nonzero()[0]
                stopped, stop_pos, stop_agents = cs[stop], cur[stop], sub[stop]
                rw[stop_pos] = acc[stop]
                keep = cont.nonzero()[0]
                cur, acc = cur[keep], acc[keep]
            else:
                stopped, stop_pos, stop_agents = cs, cur, sub
                rw[stop_pos] = acc
                cur, acc = cur[:0], None
            st[stop_pos] = stopped
            if resumed:  # resume at j if RUNNING, else back to 0
                resume[stop_agents] = (stopped == RUNNING) * j
            elif j:  # (idle agents have resume index 0 already)
                run = (stopped == RUNNING).nonzero()[0]
                if len(run):
                    resume[stop_agents[run]] = j
        if len(cur):
            rw[cur] = acc
            if resumed:
                resume[agents[cur]] = 0
        return st, rw

    return ordered


def parallel(b: Builder, i: int, depth: int) -> Kernel:
    """Parallel: tick the children (unfinished ones if synchronised), decide; halt RUNNING ones."""
    child_ids = b.indexed.children[i]
    kids = [b.build(c, depth) for c in child_ids]
    bank = b.bank(depth)
    halts = [bank.halter(c, b.indexed.end[c]) for c in child_ids]
    node = b.indexed.nodes[i]
    assert isinstance(node, Parallel)
    n, policy = len(kids), node.policy
    keep = policy == "any" or (policy == "all" and node.synchronise)  # as the reference
    statuses = bank.array(i, np.int8, INACTIVE, (n,))
    unfinished = np.array([True, False, False, True])  # by status value
    st_buf, rw_buf = b.buffers()

    def run(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = len(agents)
        st, rw = st_buf[:k], rw_buf[:k]
        rw.fill(0.0)
        sub = statuses[agents] if keep else np.zeros((k, n), np.int8)  # (k, n) copy
        for j in range(n):
            todo = (unfinished[sub[:, j]]).nonzero()[0]
            if not len(todo):
                continue
            cs, cr = kids[j](ctx, agents[todo])
            sub[todo, j] = cs
            rw[todo] += cr
        if policy == "any":
            succeeded = (sub == SUCCEEDED).any(axis=1)
            failed = (sub == FAILED).all(axis=1) & ~succeeded
        else:
            failed = (sub == FAILED).any(axis=1)
            if policy == "all":
                succeeded = (sub == SUCCEEDED).all(axis=1) & ~failed
            else:  # success_on_one
                succeeded = ((sub == SUCCEEDED).any(axis=1) | (n == 0)) & ~failed
        st.fill(RUNNING)
        st[succeeded] = SUCCEEDED
        st[failed] = FAILED
        decided = succeeded | failed
        if decided.any():
            for j in range(n):
                halt = decided & (sub[:, j] == RUNNING)
                if halt.any():
                    halts[j](agents[halt])
            sub[decided] = INACTIVE
        if keep:
            statuses[agents] = sub
        return st, rw

    return run


def plan(b: Builder, i: int, depth: int) -> Kernel:
    """Plan: rank children by one virtual tick each (scratch bank ``depth + 1``), then a choice."""
    child_ids = b.indexed.children[i]
    kids = [b.build(c, depth) for c in child_ids]
    ranking = [b.build(c, depth + 1) for c in child_ids]
    scratch = b.bank(depth + 1)
    fresh = [scratch.halter(c, b.indexed.end[c]) for c in child_ids]
    n = len(kids)
    bank = b.bank(depth)
    active = bank.array(i, bool, False)
    pos = np.zeros(b.n_agents, I64)  # step in the ranking (meaningful while active)
    order = np.zeros((b.n_agents, n), I64)  # ranking (meaningful while active)
    st_buf, rw_buf = b.buffers()
    positions = b.arange

    def run(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = len(agents)
        st, rw = st_buf[:k], rw_buf[:k]
        st.fill(FAILED)
        rw.fill(0.0)
        idle = ~active[agents]
        if idle.any():
            new = agents[idle]
            scores = np.empty((len(new), n))
            for c in range(n):
                fresh[c](new)
                scores[:, c] = ranking[c](ctx.virtual(), new)[1]
            order[new] = np.argsort(-scores, axis=1, kind="stable")
            pos[new] = 0
            active[new] = True
        cur = positions[:k]
        steps = pos[agents]
        ranks = order[agents]
        while len(cur):
            at = steps[cur]
            over = at >= n
            if over.any():  # every child failed (only when n == 0 here)
                active[agents[cur[over]]] = False
                cur, at = cur[~over], at[~over]
                if not len(cur):
                    break
            which = ranks[cur, at]
            failing = []
            for c in np.unique(which).tolist():
                g = cur[which == c]
                ga = agents[g]
                cs, cr = kids[c](ctx, ga)
                rw[g] += cr
                fail = cs == FAILED
                if not fail.all():
                    stop = ~fail
                    st[g[stop]] = cs[stop]
                    running = cs == RUNNING
                    pos[ga[running]] = steps[g[running]]
                    active[ga[cs == SUCCEEDED]] = False
                failing.append(g[fail])
            cur = failing[0] if len(failing) == 1 else np.sort(np.concatenate(failing))
            steps[cur] += 1
            exhausted = steps[cur] >= n
            if exhausted.any():
                active[agents[cur[exhausted]]] = False
                cur = cur[~exhausted]
        return st, rw

    return run
