"""The batched kernels of external_choice and q_choice.

Agents that are not running the node generate their candidates (CSR ``offsets``/``values``). Then
candidates are tried for all agents at once: each round ticks the template leaf once for every
agent still failing, with its next candidate, until every agent succeeded, is RUNNING or ran out.
The generated values are appended to a pool (:class:`_Pool`); agents that need their list after
round 0 (RUNNING, or failing on) keep a start, a count and a position into it.

q_choice orders each agent's candidates by ``-Q`` (stable: ties in generator order) with one
``np.lexsort``; an exploring agent's random candidate is put first by a leading sort key.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from edlc.xbt.batched.base import FAILED, I64, RUNNING, SUCCEEDED, Builder, Kernel
from edlc.xbt.batched.leaves import generator_caller, key_caller
from edlc.xbt.errors import XbtError
from edlc.xbt.nodes import QChoice

__all__ = ["external_choice", "q_choice"]


class _Pool:
    """Append-only storage of candidate lists, compacted when full.

    Every call appends its freshly generated CSR values (a contiguous copy); an agent that needs
    its list later (RUNNING, or failing on to its next candidate) just records where its list
    starts (``base``) and how long it is (``count`` of the kernel). When the pool is full, the
    lists of the agents still active are moved to the front of a second buffer and the two are
    swapped (both are reused, so their memory pages stay mapped); capacity grows when needed.
    """

    def __init__(self, n_agents: int, capacity: int = 64) -> None:
        self.data = np.zeros(capacity, I64)
        self.spare = np.zeros(capacity, I64)
        self.head = 0
        self.base = np.zeros(n_agents, I64)

    def append(self, flat: np.ndarray, active: np.ndarray, count: np.ndarray) -> int:
        """Store ``flat`` and return its offset in the pool."""
        m = len(flat)
        if flat.dtype != self.data.dtype:
            dtype = np.result_type(self.data.dtype, flat.dtype)
            self.data, self.spare = self.data.astype(dtype), self.spare.astype(dtype)
        if self.head + m > len(self.data):
            self._compact(active, count, m)
        self.data[self.head : self.head + m] = flat
        self.head += m
        return self.head - m

    def _compact(self, active: np.ndarray, count: np.ndarray, extra: int) -> None:
        live = active.nonzero()[0]
        counts = count[live]
        total = int(counts.sum())
        if 2 * (total + extra) > len(self.spare):  # keep at least half free after compaction
            size = 4 * (total + extra)
            self.spare = np.zeros(size, self.data.dtype)
            spare_next = np.zeros(size, self.data.dtype)
        else:
            spare_next = None
        if total:
            starts = np.cumsum(counts) - counts
            seg = np.arange(len(live)).repeat(counts)
            within = np.arange(total) - starts[seg]
            self.spare[:total] = self.data[self.base[live][seg] + within]
            self.base[live] = starts
        self.data, self.spare = self.spare, self.data if spare_next is None else spare_next
        self.head = total

    def at(self, agents: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Candidate ``positions[j]`` of each agent's stored list."""
        found: np.ndarray = self.data[self.base[agents] + positions]
        return found


class _Lists:
    """The candidate lists of one external/q choice (at one depth), per agent.

    Attributes:
        active: Whether the agent is running the node (a bank array: halts reset it).
        count: The length of the agent's stored list (meaningful while active).
        pos: The position of the agent's current candidate in its list (while active).
        pool: Where the lists are stored (``pool.base[agent]``: where the agent's list starts).
    """

    __slots__ = ("active", "count", "pool", "pos")

    def __init__(self, active: np.ndarray, n_agents: int) -> None:
        self.active = active
        self.count = np.zeros(n_agents, I64)
        self.pos = np.zeros(n_agents, I64)
        self.pool = _Pool(n_agents)

    def store_needed(self, fresh: tuple[np.ndarray, ...], st: np.ndarray) -> None:
        """Keep (and activate) the lists of the new agents that did not succeed in round 0."""
        new_pos, new, starts, counts = fresh
        need = st[new_pos] != SUCCEEDED  # RUNNING, or FAILED with candidates left
        need &= counts > 0
        if not need.any():
            return
        idx = need.nonzero()[0]
        agents = new[idx]
        self.pool.base[agents], self.count[agents] = starts[idx], counts[idx]
        self.pos[agents], self.active[agents] = 0, True


class _QLearner:
    """What a q_choice adds to an external choice: ordering by Q, exploration, Q updates.

    Args:
        b: The evaluator.
        i: The q_choice's node index.
        depth: The depth built (exploration only at depth 0, the real tick).
    """

    def __init__(self, b: Builder, i: int, depth: int) -> None:
        node = b.indexed.nodes[i]
        assert isinstance(node, QChoice)
        self.node_id = b.indexed.ids[i]
        self.keyfn = key_caller(b.leaves[i]["key"], self.node_id, b.validate)
        self.table = b.q_tables[i]
        self.keys, self.run_reward = np.zeros(b.n_agents, I64), np.zeros(b.n_agents)
        self.eps, self.alpha = node.epsilon, node.alpha
        self.slot = b.indexed.explore_slot.get(i) if depth == 0 else None
        self.uniforms = b.uniforms

    def order(
        self, ctx: Any, new: np.ndarray, offsets: np.ndarray, counts: np.ndarray, flat: np.ndarray
    ) -> np.ndarray:
        """Reorder the new agents' candidates (greedy by Q, exploration first); start their runs."""
        flat = self._ordered(ctx, new, offsets, counts, flat)
        self.run_reward[new] = 0.0
        return flat

    def _ordered(
        self, ctx: Any, new: np.ndarray, offsets: np.ndarray, counts: np.ndarray, flat: np.ndarray
    ) -> np.ndarray:
        node_id = self.node_id
        new_keys = self.keyfn(ctx, new)
        self.keys[new] = new_keys
        ex = None
        if self.slot is not None:  # every activation uses (and so draws) its two uniforms
            u0, u1 = self.uniforms(self.slot, new)
            ex = (u0 < self.eps) & (counts > 0)
        if not len(flat):
            return flat
        if flat.dtype.kind not in "iu":
            raise XbtError(f"node {node_id}: batched q_choice candidates must be integers")
        seg = np.repeat(np.arange(len(new)), counts)
        table = self.table
        table.ensure(node_id, new_keys, flat)
        values = table.values[new[seg], new_keys[seg], flat]
        within = np.arange(len(flat)) - offsets[seg]
        if ex is not None and ex.any():
            lead = np.ones(len(flat), np.int8)
            pick = np.minimum((u1[ex] * counts[ex]).astype(I64), counts[ex] - 1)
            lead[offsets[:-1][ex] + pick] = 0
            perm = np.lexsort((within, -values, lead, seg))
        else:
            perm = np.lexsort((within, -values, seg))
        return flat[perm]

    def learn(self, ac: np.ndarray, args: np.ndarray, cs: np.ndarray, cr: np.ndarray) -> None:
        """Q update for every candidate that finished: its whole run's reward."""
        run_reward = self.run_reward
        total = run_reward[ac] + cr
        done = cs != RUNNING
        if done.any():
            dp = done.nonzero()[0]
            da, dc = ac[dp], args[dp]
            dk = self.keys[da]
            values = self.table.values
            old_q = values[da, dk, dc]
            values[da, dk, dc] = old_q + self.alpha * (total[dp] - old_q)
        run_reward[ac] = np.where(done, 0.0, total)


Learn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]
Order = Callable[[Any, np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
Round = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""``(cur, ac, args, at)``: positions in ``agents``, agent ids, candidates, list positions."""


def external_choice(b: Builder, i: int, depth: int) -> Kernel:
    """external_choice: generate candidates when not running, try them in order."""
    return _choice_kernel(b, i, depth, None)


def q_choice(b: Builder, i: int, depth: int) -> Kernel:
    """q_choice: as external_choice with candidates ordered by Q, exploration and Q updates."""
    return _choice_kernel(b, i, depth, _QLearner(b, i, depth))


def _choice_kernel(b: Builder, i: int, depth: int, q: _QLearner | None) -> Kernel:
    """The kernel: round 0 (first or resumed candidates), then rounds for the failing agents."""
    node_id = b.indexed.ids[i]
    child = b.build(b.indexed.children[i][0], depth)  # the template leaf: takes args too
    generate = generator_caller(b.leaves[i]["generate"], node_id, b.validate)
    lists = _Lists(b.bank(depth).array(i, bool, False), b.n_agents)
    st_buf, rw_buf = b.buffers()
    positions = b.arange
    order = q.order if q is not None else None
    learn = q.learn if q is not None and depth == 0 else None

    def run(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = len(agents)
        st, rw = st_buf[:k], rw_buf[:k]
        act = lists.active[agents]
        n_old = int(np.count_nonzero(act))
        fresh = None
        if n_old == k:  # everyone resumes its RUNNING candidate
            at = lists.pos[agents]
            first: Round = (positions[:k], agents, lists.pool.at(agents, at), at)
        else:
            started = _start(ctx, agents, act, n_old, st, generate, order, lists, positions)
            if started is None:  # no agent has a candidate: all FAILED
                rw.fill(0.0)
                return st, rw
            first, fresh = started
        cur, ac, args, at = first
        # round 0: every agent's first (or resumed) candidate
        cs, cr = child(ctx, ac, args)
        if len(cur) == k:
            st[:], rw[:] = cs, cr
        else:
            rw.fill(0.0)
            st[cur], rw[cur] = cs, cr
        if learn is not None:
            learn(ac, args, cs, cr)
        if n_old:  # resumed agents that succeeded are done
            won = cs == SUCCEEDED
            won &= act[cur]
            if won.any():
                lists.active[ac[won.nonzero()[0]]] = False
        if fresh is not None:  # keep the lists of new agents that go on (RUNNING or FAILED)
            lists.store_needed(fresh, st)
        _later_rounds(ctx, child, lists, learn, st, rw, (cur, ac, args, at), cs == FAILED)
        return st, rw

    return run


def _start(
    ctx: Any,
    agents: np.ndarray,
    act: np.ndarray,
    n_old: int,
    st: np.ndarray,
    generate: Callable[..., Any],
    order: Order | None,
    lists: _Lists,
    positions: np.ndarray,
) -> tuple[Round, tuple[np.ndarray, ...]] | None:
    """Generate the lists of the agents not running the node; gather round 0's candidates.

    Agents without candidates get FAILED in ``st``. Returns round 0 (every agent that has a
    candidate: the new agents' first, the running agents' current one) and ``fresh`` (the new
    agents' positions, ids, list starts in the pool and counts), or ``None`` when no agent has a
    candidate.
    """
    k = len(agents)
    new_pos = positions[:k] if n_old == 0 else (~act).nonzero()[0]
    new = agents if n_old == 0 else agents[new_pos]
    offsets, flat = generate(ctx, new)
    counts = offsets[1:] - offsets[:-1]
    if order is not None:
        flat = order(ctx, new, offsets, counts, flat)
    pool = lists.pool
    flat_at = pool.append(flat, lists.active, lists.count)
    n_has = int(np.count_nonzero(counts))
    arg_k = np.empty(k, pool.data.dtype)  # (the pool's dtype covers flat's)
    at_k = np.zeros(k, I64)  # position in the list: 0 for new agents
    mask = None
    if n_has < len(new):  # agents without candidates: FAILED
        st[new_pos[(counts == 0).nonzero()[0]]] = FAILED
        with_c = counts.nonzero()[0]
        arg_k[new_pos[with_c]] = flat[offsets[with_c]]
        mask = act.copy()
        mask[new_pos[with_c]] = True
    else:
        arg_k[new_pos] = flat[offsets[:-1]]
    if n_old:
        old_pos = act.nonzero()[0]
        old = agents[old_pos]
        at_k[old_pos] = lists.pos[old]
        arg_k[old_pos] = pool.at(old, at_k[old_pos])
    fresh = (new_pos, new, offsets + flat_at, counts)
    if mask is None:
        return (positions[:k], agents, arg_k, at_k), fresh
    cur = mask.nonzero()[0]
    if not len(cur):
        return None
    return (cur, agents[cur], arg_k[cur], at_k[cur]), fresh


def _later_rounds(
    ctx: Any,
    child: Kernel,
    lists: _Lists,
    learn: Learn | None,
    st: np.ndarray,
    rw: np.ndarray,
    last: Round,
    fail: np.ndarray,
) -> None:
    """Agents whose candidate failed try their next one (all are stored), until none fails."""
    cur, ac, _, at = last
    active, count, pos, pool = lists.active, lists.count, lists.pos, lists.pool
    while fail.any():
        fp = fail.nonzero()[0]
        cur, ac, at = cur[fp], ac[fp], at[fp] + 1
        out = at >= count[ac]
        if out.any():  # no candidate left: FAILED (st holds FAILED already)
            active[ac[out.nonzero()[0]]] = False
            keep = (~out).nonzero()[0]
            cur, ac, at = cur[keep], ac[keep], at[keep]
            if not len(cur):
                break
        pos[ac] = at
        args = pool.at(ac, at)
        cs, cr = child(ctx, ac, args)
        rw[cur] += cr
        st[cur] = cs
        if learn is not None:
            learn(ac, args, cs, cr)
        won = cs == SUCCEEDED
        if won.any():
            active[ac[won.nonzero()[0]]] = False
        fail = cs == FAILED
