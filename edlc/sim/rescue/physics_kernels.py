"""The rescue tree below the home branch in the physics world, as one compiled loop over robots.

:func:`physics_rescue_tick` is the bundled rescue XBT (``edlc/data/xbt/rescue.json``) with its
leaves inlined, as :func:`~edlc.sim.rescue.kernels.rescue_tick` is for the graph world, but with
the physics world's ``go`` (:meth:`~edlc.sim.worlds.physics.world.PhysicsWorld.go`): a move stays
RUNNING over several ticks while the body drives the corridor. So the kernel also keeps the XBT's
memory of a RUNNING move, exactly as the batched evaluator does (``edlc/xbt/batched/``):

* ``branch[i]``: the root choice's RUNNING child, ``RETURN`` (``when carrying``) or ``EXPLORE``,
  or ``IDLE``. A running robot's tick resumes there: the home branch, the pick-up and the target
  leaves before the move are not ticked again (so nothing is drawn or written for them);
* ``lists[i, :count[i]]`` and ``pos[i]``: the running ``move`` external choice's candidate list
  (generated when the move started, exploration swap included) and the RUNNING candidate. A
  resumed candidate that fails goes on with the next ones of that list, in the same tick; when the
  list is exhausted the return branch fails on to the explore branch (fresh target and list), and
  the explore branch fails the tree.

``go`` itself is the world's, element for element: resume the drive (the world's driving arrays
say which), report the arrival (move reward, move sample), fail (missing or blocked edge,
timeout: failure event and sample) or start a new drive. Starting a drive lays out the corridor's
lane, which takes a square root: the kernel only lists the drives to start and
:meth:`~edlc.sim.worlds.physics.world.PhysicsWorld.start_drives` starts them after the kernel
(a robot whose drive starts is RUNNING, so its tick is over: nothing reads the drive before).

Only ``+``, ``-``, ``*``, comparisons and truncation are used (:mod:`edlc._jit`). The state comes
in tuples of arrays (see :func:`physics_rescue_tick`).
"""

from __future__ import annotations

from edlc._jit import njit
from edlc.codes import Activity, RewardKind
from edlc.sim.rescue.arrays import RECENT

__all__ = ["EXPLORE", "IDLE", "RETURN", "max_events_per_robot", "physics_rescue_tick"]

_OK, _FAIL, _RUN = 1, 2, 3  # Status.SUCCEEDED, Status.FAILED, Status.RUNNING
IDLE, RETURN, EXPLORE = -1, 0, 1
"""``branch`` values: no RUNNING move; the return branch's move; the explore branch's move."""
_RESCUE, _RETURN, _EXPLORE = int(Activity.RESCUE), int(Activity.RETURN), int(Activity.EXPLORE)
_MOVE, _PICKUP, _FAILURE = int(RewardKind.MOVE), int(RewardKind.PICKUP), int(RewardKind.FAILURE)
_LOCATE, _RETARGET, _RETARGET_PICK, _EXPLORE_U, _EXPLORE_PICK = 0, 1, 2, 3, 4
"""Rows of the per-tick draws (:attr:`~edlc.sim.rescue.arrays.TickRandom.PURPOSES`)."""
_NODE, _TARGET, _CARRYING, _TEACHER, _PLAN, _ACTIVITY, _REWARD, _DELIVERED, _DAMAGE, _RECENT = (
    range(10)
)
"""Entries of the ``robots`` tuple (the fields of :class:`~edlc.sim.rescue.arrays.SwarmArrays`)."""
_SITE_MASK, _TARGETS, _INDPTR, _INDICES = range(4)
"""Entries of the ``graph`` tuple."""
_BRANCH, _LISTS, _COUNT, _POS = range(4)
"""Entries of the ``memory`` tuple."""


def max_events_per_robot(width: int) -> int:
    """Bound on one robot's reward events (and samples) in one tick of the kernel.

    A pick-up or a resumed move, then at most two candidate lists of at most ``width`` entries
    each (the resumed or the return move's, then the explore move's), one ``go`` per candidate.
    """
    return 1 + 2 * width


@njit
def _has_edge(indptr, indices, src, dst):
    """Whether the graph has the edge ``src -> dst``."""
    for e in range(indptr[src], indptr[src + 1]):  # noqa: SIM110 (numba: no generators)
        if indices[e] == dst:
            return True
    return False


@njit
def _record(i, src, dst, cost, failed, kind, value, robots, tick, samples, events, n_ev):
    """One sample of robot ``i`` (for its deciding teacher) and one reward event; -> ``n_ev``."""
    target, teacher = robots[_TARGET], robots[_TEACHER]
    s_count, s_tick, s_src, s_dst, s_cost, s_failed, s_teacher = samples
    ev_robot, ev_kind, ev_value = events
    s = s_count[i]
    s_tick[i, s] = tick
    s_src[i, s] = src
    s_dst[i, s] = dst
    s_cost[i, s] = cost
    s_failed[i, s] = failed
    s_teacher[i, s] = teacher[i, 1 if target[i] > 0 else 0]
    s_count[i] = s + 1
    ev_robot[n_ev] = i
    ev_kind[n_ev] = kind
    ev_value[n_ev] = value
    return n_ev + 1


@njit
def _go(i, dst, robots, graph, drives, params, samples, events, counts, starts):
    """The physics world's ``go(dst)`` for robot ``i``: its status (RUNNING while driving).

    ``counts`` holds ``[n_events, n_starts]``, advanced here.
    """
    node, reward, damage, recent = robots[_NODE], robots[_REWARD], robots[_DAMAGE], robots[_RECENT]
    active, arrived, blocked, d_src, d_dst, start_tick, last_tick, steps = drives
    tick, timeout_ticks, step_distance, failure_penalty = params
    src = node[i]
    resume = active[i] and d_dst[i] == dst and d_src[i] == src and last_tick[i] >= tick - 1
    if resume and arrived[i]:  # the body got there: the move counts now
        active[i] = False
        cost = steps[i] * step_distance
        recent[i, tick % RECENT] = src
        node[i] = dst
        damage[i] += cost
        reward[i] += -cost
        counts[0] = _record(
            i, src, dst, cost, False, _MOVE, -cost, robots, tick, samples, events, counts[0]
        )
        return _OK
    indptr, indices = graph[_INDPTR], graph[_INDICES]
    if not _has_edge(indptr, indices, src, dst) or (
        resume and (blocked[i] or tick - start_tick[i] >= timeout_ticks)
    ):
        active[i] = False
        counts[0] = _record(
            i, src, dst, failure_penalty, True, _FAILURE, 0.0, robots, tick, samples, events,
            counts[0],
        )  # fmt: skip
        return _FAIL
    if not resume:  # a new drive: started by the engine after the kernel
        k = counts[1]
        starts[0][k] = i
        starts[1][k] = src
        starts[2][k] = dst
        counts[1] = k + 1
    last_tick[i] = tick
    return _RUN


@njit
def _attempt(i, first, memory, robots, graph, drives, params, samples, events, counts, starts):
    """``go`` with robot ``i``'s candidates from ``first`` on, until one does not fail.

    Returns ``(status, position)``: FAILED (and the list's length) when the list is exhausted.
    """
    lists, count = memory[_LISTS], memory[_COUNT]
    for c in range(first, count[i]):
        status = _go(i, lists[i, c], robots, graph, drives, params, samples, events, counts, starts)
        if status != _FAIL:
            return status, c
    return _FAIL, count[i]


@njit
def _set_target(i, branch, robots, u, n_sites, retarget_p):
    """``target_home`` (``RETURN``) or ``target_victim`` (``EXPLORE``) for robot ``i``."""
    target, activity, recent = robots[_TARGET], robots[_ACTIVITY], robots[_RECENT]
    if branch == RETURN:
        new = 0
        activity[i] = _RETURN
    else:
        new = target[i]
        if target[i] < 1 or u[_RETARGET, i] < retarget_p:
            pick = int(u[_RETARGET_PICK, i] * n_sites)
            new = 1 + (pick if pick < n_sites - 1 else n_sites - 1)
        activity[i] = _EXPLORE
    if target[i] != new:  # a new target forgets the recent nodes
        for k in range(recent.shape[1]):
            recent[i, k] = -1
        target[i] = new


@njit
def _candidates(i, robots, u, graph, tables, live_epsilon, flags, memory):
    """``candidate_edges`` of robot ``i`` into its list row (``memory``); sets its count."""
    node, target, teacher = robots[_NODE], robots[_TARGET], robots[_TEACHER]
    plan, recent = robots[_PLAN], robots[_RECENT]
    targets, indptr, indices = graph[_TARGETS], graph[_INDPTR], graph[_INDICES]
    explore, random_fallback, loop_guard = flags
    lists, count = memory[_LISTS], memory[_COUNT]
    here = node[i]
    goal_index = target[i]
    group = 1 if goal_index > 0 else 0
    slot = plan[i, group]
    hop = -1  # the plan's next hop, distrusted when it leads back into the recent nodes
    if slot >= 0 and goal_index >= 0:
        hop = tables[slot, goal_index, here]
    loop = False
    if loop_guard and hop >= 0:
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
    start, end = indptr[here], indptr[here + 1]  # the hop first, then the other real edges
    m = 0
    fake = False
    if hop >= 0:
        lists[i, 0] = hop
        m = 1
        found = False
        for e in range(start, end):
            v = indices[e]
            if v == hop:
                found = True
            else:
                lists[i, m] = v
                m += 1
        fake = not found
    else:
        for e in range(start, end):
            lists[i, m] = indices[e]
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
        swap = lists[i, a]
        lists[i, a] = lists[i, b]
        lists[i, b] = swap
    count[i] = m


@njit
def _pick_up(i, robots, u, site_mask, locate_p, pickup_reward, events, counts):
    """``when victim_located: pick_up``: whether it SUCCEEDED (else the tree goes on)."""
    node, carrying, activity = robots[_NODE], robots[_CARRYING], robots[_ACTIVITY]
    reward, delivered = robots[_REWARD], robots[_DELIVERED]
    if not (site_mask[node[i]] and u[_LOCATE, i] < locate_p):
        return False
    activity[i] = _RESCUE
    if carrying[i]:
        return False
    carrying[i] = True
    reward[i] += pickup_reward
    ev_robot, ev_kind, ev_value = events
    n = counts[0]
    ev_robot[n] = i
    ev_kind[n] = _PICKUP
    ev_value[n] = pickup_reward
    counts[0] = n + 1
    delivered[i] += pickup_reward
    return True


@njit
def physics_rescue_tick(
    done,
    robots,
    u,
    graph,
    drives,
    tables,
    live_epsilon,
    rules,
    flags,
    params,
    samples,
    events,
    memory,
    starts,
    counts,
    status,
):
    """Tick the rescue tree below the home branch for every robot not ``done``, in robot order.

    Args:
        done: Robots whose tree already SUCCEEDED at home this tick (they are left alone).
        robots: The swarm's arrays ``(node, target, carrying, teacher, plan, activity, reward,
            delivered, damage, recent)`` (:class:`~edlc.sim.rescue.arrays.SwarmArrays`).
        u: The tick's draws, ``(5, N)`` in the rows of ``TickRandom.PURPOSES``.
        graph: ``(site_mask, targets, indptr, indices)``: the world's victim sites, its targets
            (home first) and the true graph in CSR form.
        drives: The world's driving arrays ``(active, arrived, blocked, src, dst, start_tick,
            last_tick, steps)`` (:class:`~edlc.sim.worlds.physics.world.PhysicsWorld`).
        tables: ``(P, K, n)`` next-hop tables of the plan book.
        live_epsilon: Each teacher's current exploration rate (last entry: no teacher).
        rules: ``(locate_p, pickup_reward, retarget_p)``.
        flags: ``(explore, random_fallback, loop_guard)``: the students' options.
        params: ``(tick, timeout_ticks, step_distance, failure_penalty)``.
        samples: The sample buffer ``(count, tick, src, dst, cost, failed, teacher)``.
        events: Output: the reward events ``(robot, kind, value)``.
        memory: The XBT's memory ``(branch, lists, count, pos)`` (see the module).
        starts: Output: the drives to start ``(robot, src, dst)``.
        counts: Output: ``[n_events, n_starts]`` (zero on entry).
        status: Output: each robot's tree status (not written for ``done`` robots).
    """
    locate_p, pickup_reward, retarget_p = rules
    site_mask, targets = graph[_SITE_MASK], graph[_TARGETS]
    branch, pos = memory[_BRANCH], memory[_POS]
    carrying = robots[_CARRYING]
    n_sites = targets.shape[0] - 1
    for i in range(done.shape[0]):
        if done[i]:
            continue
        nxt = RETURN
        running = branch[i]
        if running != IDLE:  # the root choice resumes its RUNNING branch at its move
            branch[i] = IDLE
            result = _FAIL
            if running == EXPLORE or carrying[i]:  # (else `when carrying` fails: halted)
                result, at = _attempt(
                    i, pos[i], memory, robots, graph, drives, params, samples, events, counts,
                    starts,
                )  # fmt: skip
                if result == _RUN:
                    branch[i] = running
                    pos[i] = at
            if result != _FAIL or running == EXPLORE:
                status[i] = result
                continue
            nxt = EXPLORE  # the return branch failed: the choice goes on with explore
        elif _pick_up(i, robots, u, site_mask, locate_p, pickup_reward, events, counts):
            status[i] = _OK
            continue
        elif not carrying[i]:
            nxt = EXPLORE
        result = _FAIL
        while nxt <= EXPLORE:  # (when carrying:) target_home; move, else target_victim; move
            _set_target(i, nxt, robots, u, n_sites, retarget_p)
            _candidates(i, robots, u, graph, tables, live_epsilon, flags, memory)
            result, at = _attempt(
                i, 0, memory, robots, graph, drives, params, samples, events, counts, starts
            )
            if result == _RUN:
                branch[i] = nxt
                pos[i] = at
            if result != _FAIL:
                break
            nxt += 1
        status[i] = result
