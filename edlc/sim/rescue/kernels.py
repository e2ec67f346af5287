"""The rescue tree as one compiled loop over robots (the compiled engine), the school's part aside.

:func:`rescue_tick` is the bundled rescue XBT (``edlc/data/xbt/rescue.json``) with its leaves
inlined, for every robot, in robot order::

    choice
      when at_home: home_visit (the school's: done before the kernel); when carrying: drop_off
      when victim_located: pick_up
      when carrying: target_home; move (external choice over candidate_edges, go)
      target_victim; move

Each step does exactly what its batched form in :mod:`~edlc.sim.rescue.leaves` does (and its
reference form in :mod:`~edlc.sim.rescue.reference`), with the same arithmetic in the same order,
so the arrays, the reward events and the samples are bit for bit those of the other engines. Only
``+``, ``-``, ``*``, comparisons and truncation are used (:mod:`edlc._jit`: the same bits on every
CPU). Reward events and samples are written into preallocated arrays; the caller sizes them.
"""

from __future__ import annotations

from edlc._jit import njit
from edlc.codes import Activity, RewardKind
from edlc.sim.rescue.arrays import RECENT

__all__ = ["max_events_per_robot", "rescue_tick"]

_OK, _FAIL = 1, 2  # Status.SUCCEEDED, Status.FAILED
_RESCUE, _RETURN, _EXPLORE = int(Activity.RESCUE), int(Activity.RETURN), int(Activity.EXPLORE)
_MOVE, _PICKUP, _FAILURE = int(RewardKind.MOVE), int(RewardKind.PICKUP), int(RewardKind.FAILURE)
_DROPOFF = int(RewardKind.DROPOFF)
_LOCATE, _RETARGET, _RETARGET_PICK, _EXPLORE_U, _EXPLORE_PICK = 0, 1, 2, 3, 4
"""Rows of the per-tick draws (:attr:`~edlc.sim.rescue.arrays.TickRandom.PURPOSES`)."""


def max_events_per_robot(max_degree: int) -> int:
    """Bound on one robot's reward events (and samples) in one tick of :func:`rescue_tick`.

    A pick-up, then at most two moves (a failed return move leads to the explore move), each
    trying at most ``max_degree + 1`` candidates (the real out-edges and a planned hop that is not
    one).
    """
    return 1 + 2 * (max_degree + 1)


@njit
def rescue_tick(  # noqa: D417 (arguments described in groups)
    home,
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
    live_epsilon,
    locate_p,
    pickup_reward,
    dropoff_reward,
    retarget_p,
    failure_penalty,
    explore,
    random_fallback,
    loop_guard,
    tick,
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
    cand,
    cand_edge,
    dropped,
):
    """Tick the rescue tree of every robot, its home visit done (by the school, before the call).

    Args:
        home: The home node. A robot there is in the home branch: its visit is done, so only the
            drop-off is left (``when carrying: drop_off``; the school judges its teachers after
            the call: the robots in ``dropped``); one that carries nothing goes on.
        node, target, carrying, teacher, plan, activity, reward, delivered, damage, recent: The
            swarm's arrays (:class:`~edlc.sim.rescue.arrays.SwarmArrays`), updated in place.
        u: The tick's draws, ``(5, N)`` in the rows of ``TickRandom.PURPOSES``.
        site_mask, targets: The world's victim-site mask and target nodes (home first).
        indptr, indices, cost: The true graph in CSR form.
        tables: ``(P, K, n)`` next-hop tables of the plan book.
        live_epsilon: Each teacher's current exploration rate (last entry: no teacher).
        locate_p, pickup_reward, dropoff_reward, retarget_p, failure_penalty: The swarm's rules.
        explore, random_fallback, loop_guard: The students' options.
        tick: The tick number.
        s_count, s_tick, s_src, s_dst, s_cost, s_failed, s_teacher: The sample buffer.
        ev_robot, ev_kind, ev_value: Output: the reward events, in robot order.
        status: Output: each robot's tree status.
        cand, cand_edge: Scratch, at least ``max_degree + 1`` entries each.
        dropped: Output: the robots that delivered a victim, in order.

    Returns:
        ``(events, deliveries)``: how many reward events and entries of ``dropped`` were written.
    """
    n_ev = 0
    n_dropped = 0
    n_sites = targets.shape[0] - 1
    slots = recent.shape[1]
    for i in range(node.shape[0]):
        # when at_home: home_visit (done); when carrying: drop_off. A robot at home that carries
        # nothing fails the branch (`when carrying` fails) and goes on to the next ones.
        if node[i] == home and carrying[i]:
            carrying[i] = False
            reward[i] += dropoff_reward
            ev_robot[n_ev] = i
            ev_kind[n_ev] = _DROPOFF
            ev_value[n_ev] = dropoff_reward
            n_ev += 1
            delivered[i] += dropoff_reward
            dropped[n_dropped] = i
            n_dropped += 1
            status[i] = _OK
            continue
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
                continue
        # Branch 0 (when carrying: target_home; move), then, if it fails or does not apply,
        # branch 1 (target_victim; move). The move is written once, for both.
        branch = 0 if carrying[i] else 1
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
            # -- move: candidate_edges, then go until one succeeds -------------------------
            here = node[i]
            goal_index = target[i]
            group = 1 if goal_index > 0 else 0
            slot = plan[i, group]
            # _guarded_hop: the plan's next hop, distrusted when it leads back into the
            # recent nodes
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
            # candidate_edges: the hop first, then the other real out-neighbours in table order
            start, end = indptr[here], indptr[here + 1]
            m = 0
            fake = False
            # (cand_edge: each candidate's edge out of `here`, -1 for a hop that is not one)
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
            forced = (loop or fake) if random_fallback else loop
            who = teacher[i, group]
            epsilon = 0.0
            if explore:
                epsilon = live_epsilon[who] if who >= 0 else live_epsilon[live_epsilon.shape[0] - 1]
            if (u[_EXPLORE_U, i] < epsilon or forced) and real > 1:
                other = int(u[_EXPLORE_PICK, i] * real)
                a = 1 if fake else 0
                b = a + (other if other < real - 1 else real - 1)
                swap, swap_edge = cand[a], cand_edge[a]
                cand[a], cand_edge[a] = cand[b], cand_edge[b]
                cand[b], cand_edge[b] = swap, swap_edge
            # go, candidate by candidate: cross the edge if it exists, else a failure sample
            moved = False
            for c in range(m):
                dst = cand[c]
                src = here  # the robot is still there: a move ends the loop
                edge = cand_edge[c]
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
                    continue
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
                moved = True
                break
            if moved:
                status[i] = _OK
                break
            if branch == 1:
                status[i] = _FAIL
            branch += 1
    return n_ev, n_dropped
