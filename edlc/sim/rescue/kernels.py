"""The graph world's compiled kernels: the rescue trees as one loop over robots, school aside.

:func:`rescue_tick` is the bundled rescue XBT (``edlc/data/xbt/rescue.json``) and
:func:`rescue_q_tick` the bundled RL(Q) design (``edlc/data/xbt/rescue-q.json``), for every robot,
in robot order::

    choice
      when at_home: home_visit (the school's: done before the kernel); when carrying: drop_off
      when victim_located: pick_up
      when carrying: target_home; move (external choice over candidate_edges, go)
      target_victim; move

The leaves are the helpers of :mod:`~edlc.sim.rescue.kernel_leaves` (inlined), so each step does
exactly what its batched form in :mod:`~edlc.sim.rescue.leaves` does (and its reference form in
:mod:`~edlc.sim.rescue.reference`), with the same arithmetic in the same order: the arrays, the
reward events and the samples are bit for bit those of the other engines. The RL(Q) design's two
``move`` nodes are ``q_choice`` nodes (:func:`rescue_q_tick`):

* the q_choice reads its Q-values ``q[b, robot, key, column]`` (key ``node * K + target``,
  :meth:`~edlc.sim.rescue.leaves.RescueSwarm.node_target`; the candidate's column at its node,
  :func:`register_candidates`: a node has a few candidates, not ``n``), explores with the tick's
  XBT draws ``xu[slot, 0/1, robot]`` (with probability epsilon the candidate ``int(u1 * m)`` goes
  first) and otherwise tries the candidates by decreasing Q, ties in the generator's order (a
  stable sort);
* ``go_learn`` is ``go`` with the reward ``-cost + d(node) - d(next)`` (``d``: the plan's cost to
  the target, 0 where unknown), ``-failure_penalty`` for a failed hop, and every tried candidate
  updates its Q-value at once: ``Q <- Q + alpha * (reward - Q)``;
* the XBT reward of each robot is summed as the composites sum it (the choice over its branches,
  each sequence over its children, the q_choice over its tries), so it has the batched bits,
  ``-0.0`` included.

The state comes in the structs of :mod:`~edlc.sim.rescue.structs`. Reward events and samples are
written into preallocated arrays; the caller sizes them (:func:`max_events_per_robot`).
"""

from __future__ import annotations

import numpy as np

from edlc._jit import njit, prange
from edlc.sim.rescue import structs as S
from edlc.sim.rescue.kernel_leaves import (
    FAIL,
    OK,
    candidate_edges,
    drop_off,
    edge_of,
    go,
    pick_up,
    potential,
    set_target,
)

__all__ = [
    "BLOCK",
    "SEEN_ANY",
    "SEEN_CAND",
    "SEEN_KEY",
    "blocks_for",
    "max_events_per_robot",
    "register_candidates",
    "rescue_q_tick",
    "rescue_tick",
    "rescue_tick_blocks",
]

SEEN_KEY, SEEN_CAND, SEEN_ANY = 0, 1, 2
"""Columns of ``QLearner.seen``: the largest key and candidate a q_choice met this tick, and
whether any robot had a candidate (what the batched Q-table's growth depends on)."""


def max_events_per_robot(max_degree: int) -> int:
    """Bound on one robot's reward events (and samples) in one tick of the graph world's kernels.

    A pick-up, then at most two moves (a failed return move leads to the explore move). A move
    tries candidates until one moves, and in the graph world only one can fail: the planned hop
    when it is not a real edge (``cand_edge`` -1, :func:`~edlc.sim.rescue.kernel_leaves.
    candidate_edges`; ``go`` over a real edge always arrives). So a move writes at most
    ``min(max_degree + 1, 2)`` samples and events, whatever the degree: 5 in all. (The bound
    sizes the event buffers and the room checks; ``tests/test_threads.py`` counts the largest
    per tick on worlds with phantom edges, damage and exploration.)
    """
    return 1 + 2 * min(max_degree + 1, 2)


@njit(refcounts=False)
def _rescue_robots(lo, hi, robots, tick, world, plans, rules, samples, events, scratch, at):  # noqa: D417
    """The rescue tree of robots ``lo .. hi - 1`` (see :func:`_rescue_tick`), in robot order.

    Args:
        lo, hi: The robots.
        robots, tick, world, plans, rules, samples, events, scratch: As for :func:`_rescue_tick`
            (of ``scratch``, ``cand`` and ``cand_edge`` are this call's own).
        at: ``(n_ev, n_dropped)``: where the robots' reward events and deliveries are written
            (they are appended from there).

    Returns:
        ``(n_ev, n_dropped)`` after the robots' events and deliveries.
    """
    n_ev, n_dropped = at
    n_sites = world.targets.shape[0] - 1
    status, cand, cand_edge = scratch.status, scratch.cand, scratch.cand_edge
    node, carrying, dropped, home = robots.node, robots.carrying, scratch.dropped, world.home
    for i in range(lo, hi):
        # when at_home: home_visit (done); when carrying: drop_off. A robot at home that carries
        # nothing fails the branch (`when carrying` fails) and goes on to the next ones.
        if node[i] == home and carrying[i]:
            n_ev = drop_off(i, robots, rules, events, n_ev)
            dropped[n_dropped] = i
            n_dropped += 1
            status[i] = OK
            continue
        picked, n_ev = pick_up(i, robots, tick, world, rules, events, n_ev)
        if picked:
            status[i] = OK
            continue
        # Branch 0 (when carrying: target_home; move), then, if it fails or does not apply,
        # branch 1 (target_victim; move).
        branch = 0 if carrying[i] else 1
        while branch < 2:
            set_target(i, branch, robots, tick, n_sites, rules.retarget_p)
            m = candidate_edges(i, robots, tick, world, plans, rules, cand, cand_edge)
            moved = False
            for c in range(m):  # go, candidate by candidate, until one moves
                moved, _, n_ev = go(
                    i, cand[c], cand_edge[c], robots, tick, world, rules, samples, events, n_ev
                )
                if moved:
                    break
            if moved:
                status[i] = OK
                break
            if branch == 1:
                status[i] = FAIL
            branch += 1
    return n_ev, n_dropped


@njit(refcounts=False)
def _rescue_tick(robots, tick, world, plans, rules, samples, events, scratch):
    """Tick the rescue tree of every robot, its home visit done (by the school, before the call).

    A robot at home is in the home branch: its visit is done, so only the drop-off is left
    (``when carrying: drop_off``; the school judges its teachers after the call: the robots in
    ``scratch.dropped``); one that carries nothing goes on.

    Args:
        robots: The swarm's arrays, updated in place.
        tick: The tick number and its draws.
        world: Home, the victim sites, the targets and the true graph.
        plans: The plan book's tables and the teachers' live exploration rates.
        rules: The swarm's rules and the students' options.
        samples: The sample buffer (sized by the caller).
        events: Output: the reward events, in robot order.
        scratch: Output ``status`` and ``dropped``; scratch ``cand``, ``cand_edge``.

    Returns:
        ``(events, deliveries)``: how many reward events and entries of ``dropped`` were written.
    """
    n = robots.node.shape[0]
    zero = np.int64(0)  # (not a literal 0: the blocks call the same compiled code with int64s)
    return _rescue_robots(
        zero, n, robots, tick, world, plans, rules, samples, events, scratch, (zero, zero)
    )


BLOCK = 256
"""Robots per block of :func:`rescue_tick_blocks` (fixed: the results never depend on the
threads)."""


def blocks_for(n: int, width: int) -> S.Blocks:
    """:class:`~edlc.sim.rescue.structs.Blocks` for ``n`` robots, candidate rows of ``width``."""
    k = max(1, -(-n // BLOCK))
    return S.Blocks(
        np.zeros((k, 2), np.int64), np.zeros((k, width), np.int64), np.zeros((k, width), np.int64)
    )


@njit(parallel=True, refcounts=False)
def rescue_tick_blocks(robots, tick, world, plans, rules, samples, events, scratch, blocks):  # noqa: D417
    """:func:`_rescue_tick` with blocks of :data:`BLOCK` robots on numba's threads.

    Robots act independently (each writes only its own slots; the world, the plans and the rules
    are read-only in the tree), so the blocks can run at once. Block ``b`` writes its reward events
    from ``b * BLOCK * per_robot`` and its deliveries from ``b * BLOCK``; they are then moved
    together in block order, so the events, the deliveries and everything else are those of
    :func:`_rescue_tick`, bit for bit, for any number of threads.

    Args:
        robots, tick, world, plans, rules, samples, events, scratch: As for :func:`_rescue_tick`
            (``events`` holds ``per_robot`` entries per robot: :func:`max_events_per_robot`).
        blocks: Each block's counts and candidate rows (:func:`blocks_for`).

    Returns:
        As :func:`_rescue_tick`.
    """
    n = robots.node.shape[0]
    per_robot = events.robot.shape[0] // n
    # (numba 0.68 loses the writes to an array taken from a NamedTuple inside a prange loop:
    # every field is taken out before it, and the robots are ticked by a called kernel, not an
    # inlined one)
    count, cands, cand_edges = blocks.counts, blocks.cand, blocks.cand_edge
    status, done, xbt_reward, dropped, values = (
        scratch.status, scratch.done, scratch.xbt_reward, scratch.dropped, scratch.values
    )  # fmt: skip
    for b in prange(count.shape[0]):
        lo = b * BLOCK
        hi = min(lo + BLOCK, n)
        own = S.Scratch(status, done, xbt_reward, dropped, cands[b], cand_edges[b], values)
        at = (lo * per_robot, lo)
        n_ev, n_dropped = _rescue_robots(
            lo, hi, robots, tick, world, plans, rules, samples, events, own, at
        )
        count[b, 0] = n_ev - at[0]
        count[b, 1] = n_dropped - at[1]
    n_ev = 0
    n_dropped = 0
    robot, kind, value = events.robot, events.kind, events.value
    for b in range(count.shape[0]):  # (each block's rows move left, or stay: in order is safe)
        first = b * BLOCK * per_robot
        for j in range(first, first + count[b, 0]):
            robot[n_ev] = robot[j]
            kind[n_ev] = kind[j]
            value[n_ev] = value[j]
            n_ev += 1
        first = b * BLOCK
        for j in range(first, first + count[b, 1]):
            dropped[n_dropped] = dropped[j]
            n_dropped += 1
    return n_ev, n_dropped


@njit
def register_candidates(node, plan, tables, indptr, indices, slot_of, n_known):  # noqa: D417
    """Give every candidate a robot can try this tick a Q column at its node, if it has none.

    The candidates at node ``u`` are its true out-neighbours and the plan hops of the robots
    there, ``tables[plan[i, g], t, u]`` toward any target ``t`` of group ``g`` (home: group 0,
    victim sites: group 1). A new candidate of ``u`` gets column ``n_known[u]`` (then counted).

    Args:
        node, plan: The robots' nodes and plan slots (``(N, 2)``, -1: none).
        tables: ``(P, K, n)`` next-hop tables of the plan book.
        indptr, indices: The true graph in CSR form.
        slot_of: ``(n, n)`` the column of each (node, candidate), -1 for none; updated.
        n_known: ``(n,)`` columns in use per node; updated.

    Returns:
        The most columns a node uses.
    """
    for u in range(indptr.shape[0] - 1):
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            if slot_of[u, v] < 0:
                slot_of[u, v] = n_known[u]
                n_known[u] += 1
    n_targets = tables.shape[1]
    for i in range(node.shape[0]):
        u = node[i]
        for t in range(n_targets):
            p = plan[i, 1 if t > 0 else 0]
            if p < 0:
                continue
            v = tables[p, t, u]
            if v >= 0 and slot_of[u, v] < 0:
                slot_of[u, v] = n_known[u]
                n_known[u] += 1
    most = 0
    for u in range(n_known.shape[0]):
        if n_known[u] > most:
            most = n_known[u]
    return most


@njit(refcounts=False)
def _rescue_q_tick(robots, tick, world, plans, rules, samples, events, scratch, learner):  # noqa: D417
    """Tick the RL(Q) rescue tree below the home branch for every robot not ``scratch.done``.

    Args:
        robots, tick, world, plans, rules, samples, events: As for :func:`_rescue_tick` (``plans``
            with the costs to the targets: ``go_learn``'s potentials).
        scratch: Input ``done``; output ``status`` and ``xbt_reward`` (not written for ``done``
            robots); scratch ``cand``, ``cand_edge``, ``values``.
        learner: The q_choice nodes: Q-values (updated), exploration draws and parameters, and
            ``seen`` (output, set to ``(-1, -1, 0)`` by the caller).

    Returns:
        The number of reward events written.
    """
    n_ev = 0
    n_sites = world.targets.shape[0] - 1
    n_targets = world.targets.shape[0]
    cand, values = scratch.cand, scratch.values
    q, slot_of, seen, xu = learner.q, learner.slot_of, learner.seen, learner.xu
    for i in range(robots.node.shape[0]):
        if scratch.done[i]:
            continue
        # The root choice's reward so far: the home branch gave 0.0 (it failed: not at home, or
        # at home without a victim).
        total = 0.0
        picked, n_ev = pick_up(i, robots, tick, world, rules, events, n_ev)
        if picked:
            scratch.status[i] = OK
            scratch.xbt_reward[i] = total + rules.pickup_reward
            continue
        total = total + 0.0  # the rescue branch failed (no victim, or carrying one already)
        # Branch b's move is q_choice b.
        branch = 0 if robots.carrying[i] else 1
        if branch == 1:
            total = total + 0.0  # the return branch's guard failed
        while branch < 2:
            set_target(i, branch, robots, tick, n_sites, rules.retarget_p)
            m = candidate_edges(i, robots, tick, world, plans, rules, cand, scratch.cand_edge)
            here = robots.node[i]
            goal_index = robots.target[i]
            slot = robots.plan[i, 1 if goal_index > 0 else 0]
            # -- q_choice: key, exploration, order by Q (stable) ---------------------------
            key = here * n_targets + (goal_index if goal_index > 0 else 0)
            if key > seen[branch, SEEN_KEY]:
                seen[branch, SEEN_KEY] = key
            lead = 0  # candidates before `lead` keep their place: the explored one
            if learner.q_slot[branch] >= 0:
                x_slot = learner.q_slot[branch]
                if xu[x_slot, 0, i] < learner.q_epsilon[branch] and m > 0:
                    pick = int(xu[x_slot, 1, i] * m)
                    pick = pick if pick < m - 1 else m - 1
                    first = cand[pick]
                    for c in range(pick, 0, -1):
                        cand[c] = cand[c - 1]
                    cand[0] = first
                    lead = 1
            for c in range(m):
                v = cand[c]
                if v > seen[branch, SEEN_CAND]:
                    seen[branch, SEEN_CAND] = v
                col = slot_of[here, v]
                if col < 0:
                    raise ValueError(
                        "a q_choice candidate without a Q column (register_candidates)"
                    )
                values[c] = q[branch, i, key, col]
            if m > 0:
                seen[branch, SEEN_ANY] = 1
            for c in range(lead + 1, m):  # insertion sort by decreasing Q; equal Q keep order
                v, value = cand[c], values[c]
                d = c
                while d > lead and values[d - 1] < value:
                    cand[d] = cand[d - 1]
                    values[d] = values[d - 1]
                    d -= 1
                cand[d] = v
                values[d] = value
            # -- go_learn, candidate by candidate; each try updates its Q-value --------------
            alpha = learner.q_alpha[branch]
            tries = 0.0  # the q_choice's reward: its tries' rewards, summed
            moved = False
            for c in range(m):
                dst = cand[c]
                src = robots.node[i]
                before = potential(plans, slot, goal_index, src)
                edge = edge_of(world, src, dst)
                moved, step, n_ev = go(
                    i, dst, edge, robots, tick, world, rules, samples, events, n_ev
                )
                if moved:
                    got = -step + before - potential(plans, slot, goal_index, dst)
                else:
                    got = -rules.failure_penalty
                col = slot_of[here, dst]
                old = q[branch, i, key, col]
                q[branch, i, key, col] = old + alpha * ((0.0 + got) - old)
                tries = got if c == 0 else tries + got
                if moved:
                    break
            total = total + (0.0 + tries)  # the branch's sequence: its target leaf gave 0.0
            if moved:
                scratch.status[i] = OK
                scratch.xbt_reward[i] = total
                break
            if branch == 1:
                scratch.status[i] = FAIL
                scratch.xbt_reward[i] = total
            branch += 1
    return n_ev


@njit(refcounts=False)
def rescue_tick(robots, tick, world, plans, rules, samples, events, scratch):
    """:func:`_rescue_tick` on its structs given as plain tuples.

    numba dispatches plain tuples in C, a NamedTuple through Python (:data:`~edlc.sim.rescue.
    structs.Plain`); the structs are rebuilt here, in the compiled code.
    """
    return _rescue_tick(
        S.Robots(*robots), S.Tick(*tick), S.WorldGraph(*world), S.Plans(*plans), S.Rules(*rules),
        S.SampleLog(*samples), S.Events(*events), S.Scratch(*scratch),
    )  # fmt: skip


@njit(refcounts=False)
def rescue_q_tick(robots, tick, world, plans, rules, samples, events, scratch, learner):
    """:func:`_rescue_q_tick` on its structs given as plain tuples (as :func:`rescue_tick`)."""
    return _rescue_q_tick(
        S.Robots(*robots), S.Tick(*tick), S.WorldGraph(*world), S.Plans(*plans), S.Rules(*rules),
        S.SampleLog(*samples), S.Events(*events), S.Scratch(*scratch), S.QLearner(*learner),
    )  # fmt: skip
