"""The rescue leaves as kernel helpers, written once for every compiled engine.

Each helper is one leaf (or one phase of a leaf) of the rescue XBT for one robot ``i``, named like
the reference leaf it compiles (:mod:`~edlc.sim.rescue.reference`) and doing exactly what its
batched form does (:mod:`~edlc.sim.rescue.leaves`), with the same arithmetic in the same order.
They are ``@njit``: numba pastes them into the kernel that calls them (the graph
world's :func:`~edlc.sim.rescue.kernels.rescue_tick` and
:func:`~edlc.sim.rescue.kernels.rescue_q_tick`, the physics world's
:func:`~edlc.sim.rescue.physics_kernels.physics_rescue_tick`), so a helper costs no call and no
reference counting of its array arguments.

The state comes in the structs of :mod:`~edlc.sim.rescue.structs`. Helpers that write reward
events take and return ``n_ev``, the number written so far. Only ``+``, ``-``, ``*``,
comparisons and truncation are used (:mod:`edlc._jit`: the same bits on every CPU).
"""

from __future__ import annotations

from edlc._jit import njit
from edlc.codes import Activity, RewardKind
from edlc.sim.rescue.arrays import RECENT

__all__ = [
    "FAIL",
    "OK",
    "RUN",
    "arrive",
    "candidate_edges",
    "drop_off",
    "edge_of",
    "fail",
    "go",
    "guarded_hop",
    "pick_up",
    "potential",
    "set_target",
]

OK, FAIL, RUN = 1, 2, 3
"""``Status.SUCCEEDED``, ``Status.FAILED``, ``Status.RUNNING``."""
_RESCUE, _RETURN, _EXPLORE = int(Activity.RESCUE), int(Activity.RETURN), int(Activity.EXPLORE)
_MOVE, _PICKUP, _FAILURE = int(RewardKind.MOVE), int(RewardKind.PICKUP), int(RewardKind.FAILURE)
_DROPOFF = int(RewardKind.DROPOFF)
_LOCATE, _RETARGET, _RETARGET_PICK, _EXPLORE_U, _EXPLORE_PICK = 0, 1, 2, 3, 4
"""Rows of the per-tick draws (:attr:`~edlc.sim.rescue.arrays.TickRandom.PURPOSES`)."""


@njit(inline="always", refcounts=False)
def _event(i, kind, value, events, n_ev):
    """Reward event ``n_ev`` of robot ``i``; -> the events written."""
    robot, kinds, values = events.robot, events.kind, events.value
    robot[n_ev] = i
    kinds[n_ev] = kind
    values[n_ev] = value
    return n_ev + 1


@njit(inline="always", refcounts=False)
def _sample(i, src, dst, cost, failed, tick, robots, samples):
    """A move sample of robot ``i`` for the teacher whose decision it followed."""
    filled, teacher, target = samples.filled, robots.teacher, robots.target
    s_tick, s_src, s_dst = samples.tick, samples.src, samples.dst
    s_cost, s_failed, s_teacher = samples.cost, samples.failed, samples.teacher
    s = filled[i]
    s_tick[i, s] = tick
    s_src[i, s] = src
    s_dst[i, s] = dst
    s_cost[i, s] = cost
    s_failed[i, s] = failed
    s_teacher[i, s] = teacher[i, 1 if target[i] > 0 else 0]
    filled[i] = s + 1


@njit(inline="always", refcounts=False)
def drop_off(i, robots, rules, events, n_ev):
    """``drop_off`` at home (the robot carries a victim); -> the events written."""
    carrying, reward, delivered = robots.carrying, robots.reward, robots.delivered
    value = rules.dropoff_reward
    carrying[i] = False
    reward[i] += value
    n_ev = _event(i, _DROPOFF, value, events, n_ev)
    delivered[i] += value
    return n_ev


@njit(inline="always", refcounts=False)
def pick_up(i, robots, tick, world, rules, events, n_ev):
    """``when victim_located: pick_up``: ``(whether it SUCCEEDED, events written)``.

    A located victim makes the branch a rescue; a robot that already carries one fails it.
    """
    node, carrying, activity = robots.node, robots.carrying, robots.activity
    reward, delivered, site_mask, u = robots.reward, robots.delivered, world.site_mask, tick.u
    if not (site_mask[node[i]] and u[_LOCATE, i] < rules.locate_p):
        return False, n_ev
    activity[i] = _RESCUE
    if carrying[i]:
        return False, n_ev
    value = rules.pickup_reward
    carrying[i] = True
    reward[i] += value
    n_ev = _event(i, _PICKUP, value, events, n_ev)
    delivered[i] += value
    return True, n_ev


@njit(inline="always", refcounts=False)
def set_target(i, branch, robots, tick, n_sites, retarget_p):
    """``target_home`` (``branch`` 0) or ``target_victim`` (1); a new target forgets the recent."""
    target, activity, recent, u = robots.target, robots.activity, robots.recent, tick.u
    if branch == 0:
        new = 0
        activity[i] = _RETURN
    else:
        new = target[i]
        if target[i] < 1 or u[_RETARGET, i] < retarget_p:
            pick = int(u[_RETARGET_PICK, i] * n_sites)
            new = 1 + (pick if pick < n_sites - 1 else n_sites - 1)
        activity[i] = _EXPLORE
    if target[i] != new:
        for k in range(recent.shape[1]):
            recent[i, k] = -1
        target[i] = new


@njit(inline="always", refcounts=False)
def guarded_hop(i, robots, world, plans, loop_guard):
    """The plan's next hop, distrusted when it leads back into the recent nodes: ``(hop, loop)``.

    ``hop`` is -1 without a plan, or when the loop guard distrusts it (``loop``).
    """
    recent, tables, node, target, plan = (
        robots.recent, plans.tables, robots.node, robots.target, robots.plan
    )  # fmt: skip
    here = node[i]
    goal_index = target[i]
    slot = plan[i, 1 if goal_index > 0 else 0]
    hop = -1
    if slot >= 0 and goal_index >= 0:
        hop = tables[slot, goal_index, here]
    loop = False
    if loop_guard and hop >= 0:
        targets = world.targets
        goal = targets[goal_index if goal_index > 0 else 0]
        hop_recent = False
        goal_recent = False
        for k in range(recent.shape[1]):
            if recent[i, k] == hop:
                hop_recent = True
            if recent[i, k] == goal:
                goal_recent = True
        loop = hop_recent and here != goal and not goal_recent
        if loop:
            hop = -1
    return hop, loop


@njit(inline="always", refcounts=False)
def candidate_edges(i, robots, tick, world, plans, rules, cand, cand_edge):
    """``candidate_edges`` of robot ``i`` into ``cand`` (and each one's edge); -> how many.

    The planned hop first (``cand_edge`` -1 when it is not a real edge: a failure when tried),
    then the other real out-neighbours in table order; with the teacher's epsilon, or forced (a
    distrusted or missing hop, with the random fallback), the first real candidate is swapped with
    a uniformly random real one, itself included.
    """
    indptr, indices, u, live = world.indptr, world.indices, tick.u, plans.live_epsilon
    node, target, teacher = robots.node, robots.target, robots.teacher
    here = node[i]
    group = 1 if target[i] > 0 else 0
    hop, loop = guarded_hop(i, robots, world, plans, rules.loop_guard)
    start, end = indptr[here], indptr[here + 1]
    m = 0
    fake = False
    if hop >= 0:
        cand[0] = hop
        cand_edge[0] = -1
        m = 1
        for e in range(start, end):
            v = indices[e]
            if v == hop:
                if cand_edge[0] < 0:  # the first such edge, as go's lookup finds it
                    cand_edge[0] = e
            else:
                cand[m] = v
                cand_edge[m] = e
                m += 1
        fake = cand_edge[0] < 0
    else:
        for e in range(start, end):
            cand[m] = indices[e]
            cand_edge[m] = e
            m += 1
    real = m - 1 if fake else m
    forced = (loop or fake) if rules.random_fallback else loop
    who = teacher[i, group]
    epsilon = 0.0
    if rules.explore:
        epsilon = live[who] if who >= 0 else live[live.shape[0] - 1]
    if (u[_EXPLORE_U, i] < epsilon or forced) and real > 1:
        other = int(u[_EXPLORE_PICK, i] * real)
        a = 1 if fake else 0
        b = a + (other if other < real - 1 else real - 1)
        swap, swap_edge = cand[a], cand_edge[a]
        cand[a], cand_edge[a] = cand[b], cand_edge[b]
        cand[b], cand_edge[b] = swap, swap_edge
    return m


@njit(inline="always", refcounts=False)
def edge_of(world, src, dst):
    """The first edge ``src -> dst`` of the true graph, -1 if there is none."""
    indptr, indices = world.indptr, world.indices
    for e in range(indptr[src], indptr[src + 1]):
        if indices[e] == dst:
            return e
    return -1


@njit(inline="always", refcounts=False)
def arrive(i, src, dst, cost, robots, tick, samples, events, n_ev):
    """A move of robot ``i`` that got to ``dst`` at ``cost``: state, sample, event."""
    recent, node, damage, reward = robots.recent, robots.node, robots.damage, robots.reward
    recent[i, tick.tick % RECENT] = src
    node[i] = dst
    damage[i] += cost
    reward[i] += -cost
    _sample(i, src, dst, cost, False, tick.tick, robots, samples)
    return _event(i, _MOVE, -cost, events, n_ev)


@njit(inline="always", refcounts=False)
def fail(i, src, dst, robots, tick, rules, samples, events, n_ev):
    """A move of robot ``i`` that failed (no such edge, blocked, timed out): sample, event."""
    _sample(i, src, dst, rules.failure_penalty, True, tick.tick, robots, samples)
    return _event(i, _FAILURE, 0.0, events, n_ev)


@njit(inline="always", refcounts=False)
def go(i, dst, edge, robots, tick, world, rules, samples, events, n_ev):
    """The graph world's ``go(dst)`` over ``edge`` (-1: none): ``(moved, cost, events written)``."""
    node, cost = robots.node, world.cost
    src = node[i]
    if edge < 0:
        return False, 0.0, fail(i, src, dst, robots, tick, rules, samples, events, n_ev)
    step = cost[edge]
    return True, step, arrive(i, src, dst, step, robots, tick, samples, events, n_ev)


@njit(inline="always", refcounts=False)
def potential(plans, slot, goal_index, node):
    """The plan's cost from ``node`` to the target (``go_learn``'s potential; 0 where unknown)."""
    costs = plans.costs
    if slot >= 0 and goal_index >= 0:
        d = costs[slot, goal_index, node]
        if d - d == 0.0:  # finite
            return d
    return 0.0
