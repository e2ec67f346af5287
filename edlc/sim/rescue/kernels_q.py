"""The RL(Q) rescue tree below the home branch as one compiled loop over robots.

:func:`rescue_q_tick` is the bundled RL(Q) design (``edlc/data/xbt/rescue-q.json``) with its leaves
and its two ``q_choice`` nodes inlined, for every robot whose tree did not finish at home this
tick, in robot order::

    choice
      when at_home: home_visit; when carrying: drop_off      <- done by the engine before the kernel
      when victim_located: pick_up
      when carrying: target_home; move (q_choice 0 over candidate_edges, go_learn)
      target_victim; move (q_choice 1)

Each step does what its batched form does (:mod:`~edlc.sim.rescue.leaves`,
:mod:`edlc.xbt.batched.choice`), with the same arithmetic in the same order:

* ``candidate_edges``, ``go`` and the targets are those of :func:`~edlc.sim.rescue.kernels.
  rescue_tick` (written out again here: a kernel calling helpers with array arguments pays numba's
  reference counting on every call, three times the cost of the whole move);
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

Only ``+``, ``-``, ``*``, comparisons and truncation are used (:mod:`edlc._jit`: the same bits on
every CPU). Reward events and samples go into preallocated arrays; the caller sizes them.
"""

from __future__ import annotations

from edlc._jit import njit
from edlc.codes import Activity, RewardKind
from edlc.sim.rescue.arrays import RECENT

__all__ = ["SEEN_ANY", "SEEN_CAND", "SEEN_KEY", "register_candidates", "rescue_q_tick"]

_OK, _FAIL = 1, 2  # Status.SUCCEEDED, Status.FAILED
_RESCUE, _RETURN, _EXPLORE = int(Activity.RESCUE), int(Activity.RETURN), int(Activity.EXPLORE)
_MOVE, _PICKUP, _FAILURE = int(RewardKind.MOVE), int(RewardKind.PICKUP), int(RewardKind.FAILURE)
_LOCATE, _RETARGET, _RETARGET_PICK, _EXPLORE_U, _EXPLORE_PICK = 0, 1, 2, 3, 4
"""Rows of the per-tick draws (:attr:`~edlc.sim.rescue.arrays.TickRandom.PURPOSES`)."""

SEEN_KEY, SEEN_CAND, SEEN_ANY = 0, 1, 2
"""Columns of ``seen``: the largest key and candidate a q_choice met this tick, and whether any
robot had a candidate (what the batched Q-table's growth depends on)."""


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


@njit
def rescue_q_tick(  # noqa: D417 (arguments described in groups)
    done,
    node,
    target,
    carrying,
    teacher,
    plan,
    activity,
    reward,
    delivered,
    damage,
    recent,
    u,
    site_mask,
    targets,
    indptr,
    indices,
    cost,
    tables,
    costs,
    live_epsilon,
    locate_p,
    pickup_reward,
    retarget_p,
    failure_penalty,
    explore,
    random_fallback,
    loop_guard,
    tick,
    q,
    slot_of,
    xu,
    q_slot,
    q_epsilon,
    q_alpha,
    seen,
    s_count,
    s_tick,
    s_src,
    s_dst,
    s_cost,
    s_failed,
    s_teacher,
    ev_robot,
    ev_kind,
    ev_value,
    status,
    xbt_reward,
    cand,
    values,
):
    """Tick the RL(Q) rescue tree below the home branch for every robot not ``done``.

    Args:
        done: Robots whose tree already SUCCEEDED at home this tick (they are left alone).
        node, target, carrying, teacher, plan, activity, reward, delivered, damage, recent: The
            swarm's arrays (:class:`~edlc.sim.rescue.arrays.SwarmArrays`), updated in place.
        u: The tick's draws, ``(5, N)`` in the rows of ``TickRandom.PURPOSES``.
        site_mask, targets: The world's victim-site mask and target nodes (home first).
        indptr, indices, cost: The true graph in CSR form.
        tables, costs: ``(P, K, n)`` next-hop tables and costs to the targets of the plan book.
        live_epsilon: Each teacher's current exploration rate (last entry: no teacher).
        locate_p, pickup_reward, retarget_p, failure_penalty: The swarm's rules.
        explore, random_fallback, loop_guard: The students' options.
        tick: The tick number.
        q: ``(2, N, keys, columns)`` the Q-values of the two q_choice nodes (return, explore),
            updated in place: ``q[b, robot, key, slot_of[node, candidate]]``.
        slot_of: ``(n, n)`` each candidate's column at its node (:func:`register_candidates`).
        xu: ``(n_explore, 2, N)`` the XBT's exploration draws of this tick (read only where a
            q_choice explores: ``q_slot >= 0``).
        q_slot, q_epsilon, q_alpha: Per q_choice: its row in ``xu`` (-1: it does not explore), its
            epsilon and its learning rate.
        seen: Output, ``(2, 3)`` int64 set to ``(-1, -1, 0)`` by the caller: per q_choice the
            largest key and candidate met and whether any robot had a candidate (``SEEN_*``).
        s_count, s_tick, s_src, s_dst, s_cost, s_failed, s_teacher: The sample buffer.
        ev_robot, ev_kind, ev_value: Output: the reward events, in robot order.
        status, xbt_reward: Output: each robot's tree status and XBT reward (not written for
            ``done`` robots).
        cand, values: Scratch, at least ``max_degree + 1`` entries (int64, float64).

    Returns:
        The number of reward events written.
    """
    n_ev = 0
    n_sites = targets.shape[0] - 1
    n_targets = targets.shape[0]
    slots = recent.shape[1]
    for i in range(node.shape[0]):
        if done[i]:
            continue
        # The root choice's reward so far: the home branch gave 0.0 (it failed: not at home, or
        # at home without a victim).
        total = 0.0
        # when victim_located: pick_up
        if site_mask[node[i]] and u[_LOCATE, i] < locate_p:
            activity[i] = _RESCUE
            if not carrying[i]:
                carrying[i] = True
                reward[i] += pickup_reward
                ev_robot[n_ev] = i
                ev_kind[n_ev] = _PICKUP
                ev_value[n_ev] = pickup_reward
                n_ev += 1
                delivered[i] += pickup_reward
                status[i] = _OK
                xbt_reward[i] = total + pickup_reward
                continue
        total = total + 0.0  # the rescue branch failed (no victim, or carrying one already)
        # Branch 0 (when carrying: target_home; move), then, if it fails or does not apply,
        # branch 1 (target_victim; move). The move is written once, for both; branch b's move is
        # q_choice b.
        branch = 0 if carrying[i] else 1
        if branch == 1:
            total = total + 0.0  # the return branch's guard failed
        while branch < 2:
            if branch == 0:
                new = 0
                activity[i] = _RETURN
            else:
                new = target[i]
                if target[i] < 1 or u[_RETARGET, i] < retarget_p:
                    pick = int(u[_RETARGET_PICK, i] * n_sites)
                    new = 1 + (pick if pick < n_sites - 1 else n_sites - 1)
                activity[i] = _EXPLORE
            if target[i] != new:  # _set_target: a new target forgets the recent nodes
                for k in range(slots):
                    recent[i, k] = -1
                target[i] = new
            # -- candidate_edges (as rescue_tick) ---------------------------------------------
            here = node[i]
            goal_index = target[i]
            group = 1 if goal_index > 0 else 0
            slot = plan[i, group]
            hop = -1
            if slot >= 0 and goal_index >= 0:
                hop = tables[slot, goal_index, here]
            loop = False
            if loop_guard and hop >= 0:
                goal = targets[goal_index if goal_index > 0 else 0]
                hop_recent = False
                goal_recent = False
                for k in range(slots):
                    if recent[i, k] == hop:
                        hop_recent = True
                    if recent[i, k] == goal:
                        goal_recent = True
                loop = hop_recent and here != goal and not goal_recent
                if loop:
                    hop = -1
            start, end = indptr[here], indptr[here + 1]
            m = 0
            fake = False
            if hop >= 0:
                cand[0] = hop
                m = 1
                found = False
                for e in range(start, end):
                    v = indices[e]
                    if v == hop:
                        found = True
                    else:
                        cand[m] = v
                        m += 1
                fake = not found
            else:
                for e in range(start, end):
                    cand[m] = indices[e]
                    m += 1
            real = m - 1 if fake else m
            forced = (loop or fake) if random_fallback else loop
            who = teacher[i, group]
            epsilon = 0.0
            if explore:
                epsilon = live_epsilon[who] if who >= 0 else live_epsilon[live_epsilon.shape[0] - 1]
            if (u[_EXPLORE_U, i] < epsilon or forced) and real > 1:
                other = int(u[_EXPLORE_PICK, i] * real)
                a = 1 if fake else 0
                b = a + (other if other < real - 1 else real - 1)
                swap = cand[a]
                cand[a] = cand[b]
                cand[b] = swap
            # -- q_choice: key, exploration, order by Q (stable) ---------------------------
            key = here * n_targets + (goal_index if goal_index > 0 else 0)
            if key > seen[branch, SEEN_KEY]:
                seen[branch, SEEN_KEY] = key
            lead = 0  # candidates before `lead` keep their place: the explored one
            if q_slot[branch] >= 0:
                x_slot = q_slot[branch]
                if xu[x_slot, 0, i] < q_epsilon[branch] and m > 0:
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
            alpha = q_alpha[branch]
            tries = 0.0  # the q_choice's reward: its tries' rewards, summed
            moved = False
            for c in range(m):
                dst = cand[c]
                src = node[i]
                before = 0.0  # the potential d(src): the plan's cost to the target
                if slot >= 0 and goal_index >= 0:
                    d_src = costs[slot, goal_index, src]
                    if d_src - d_src == 0.0:  # finite
                        before = d_src
                edge = -1
                for e in range(indptr[src], indptr[src + 1]):
                    if indices[e] == dst:
                        edge = e
                        break
                s = s_count[i]
                s_tick[i, s] = tick
                s_src[i, s] = src
                s_dst[i, s] = dst
                s_teacher[i, s] = who
                s_count[i] = s + 1
                ev_robot[n_ev] = i
                if edge < 0:
                    s_cost[i, s] = failure_penalty
                    s_failed[i, s] = True
                    ev_kind[n_ev] = _FAILURE
                    ev_value[n_ev] = 0.0
                    n_ev += 1
                    got = -failure_penalty
                else:
                    step = cost[edge]
                    s_cost[i, s] = step
                    s_failed[i, s] = False
                    recent[i, tick % RECENT] = src
                    node[i] = dst
                    damage[i] += step
                    reward[i] += -step
                    ev_kind[n_ev] = _MOVE
                    ev_value[n_ev] = -step
                    n_ev += 1
                    after = 0.0
                    if slot >= 0 and goal_index >= 0:
                        d_dst = costs[slot, goal_index, dst]
                        if d_dst - d_dst == 0.0:
                            after = d_dst
                    got = -step + before - after
                    moved = True
                col = slot_of[here, dst]
                old = q[branch, i, key, col]
                q[branch, i, key, col] = old + alpha * ((0.0 + got) - old)
                tries = got if c == 0 else tries + got
                if moved:
                    break
            total = total + (0.0 + tries)  # the branch's sequence: its target leaf gave 0.0
            if moved:
                status[i] = _OK
                xbt_reward[i] = total
                break
            if branch == 1:
                status[i] = _FAIL
                xbt_reward[i] = total
            branch += 1
    return n_ev
