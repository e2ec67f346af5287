"""The rescue tree below the home branch in the physics world, as one compiled loop over robots.

:func:`physics_rescue_tick` is the bundled rescue XBT (``edlc/data/xbt/rescue.json``) with its
leaves inlined, as :func:`~edlc.sim.rescue.kernels.rescue_tick` is for the graph world, but with
the physics world's ``go`` (:meth:`~edlc.sim.worlds.physics.world.PhysicsWorld.go`): a move stays
RUNNING over several ticks while the body drives the corridor. So the kernel also keeps the XBT's
memory of a RUNNING move, exactly as the batched evaluator does (``edlc/xbt/batched/``):

* ``branch[i]``: the root choice's RUNNING child, ``RETURN`` (``when carrying``) or ``EXPLORE``,
  or ``IDLE``. A running robot's tick resumes there: the home branch, the pick-up and the target
  leaves before the move are not ticked again (so nothing is drawn or written for them);
* ``lists[i, :listed[i]]`` and ``pos[i]``: the running ``move`` external choice's candidate list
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

The leaves are the helpers of :mod:`~edlc.sim.rescue.kernel_leaves` (inlined), the graph world's
too; only ``go`` and the RUNNING memory are this world's. Only ``+``, ``-``, ``*``, comparisons
and truncation are used (:mod:`edlc._jit`). The state comes in the structs of
:mod:`~edlc.sim.rescue.structs`.
"""

from __future__ import annotations

from edlc._jit import njit
from edlc.sim.rescue import structs as S
from edlc.sim.rescue.kernel_leaves import (
    FAIL,
    OK,
    RUN,
    arrive,
    candidate_edges,
    edge_of,
    fail,
    pick_up,
    set_target,
)

__all__ = ["EXPLORE", "IDLE", "RETURN", "max_events_per_robot", "physics_rescue_tick"]

IDLE, RETURN, EXPLORE = -1, 0, 1
"""``branch`` values: no RUNNING move; the return branch's move; the explore branch's move."""


def max_events_per_robot(width: int) -> int:
    """Bound on one robot's reward events (and samples) in one tick of the kernel.

    A pick-up or a resumed move, then at most two candidate lists of at most ``width`` entries
    each (the resumed or the return move's, then the explore move's), one ``go`` per candidate.
    """
    return 1 + 2 * width


@njit(inline="always", refcounts=False)
def _go(i, dst, robots, tick, world, rules, samples, events, drives):
    """The physics world's ``go(dst)`` for robot ``i``: its status (RUNNING while driving)."""
    d = drives
    now = tick.tick
    counts = d.counts
    src = robots.node[i]
    resume = d.active[i] and d.dst[i] == dst and d.src[i] == src and d.last_tick[i] >= now - 1
    if resume and d.arrived[i]:  # the body got there: the move counts now
        d.active[i] = False
        cost = d.steps[i] * d.step_distance
        counts[0] = arrive(i, src, dst, cost, robots, tick, samples, events, counts[0])
        return OK
    if edge_of(world, src, dst) < 0 or (
        resume and (d.blocked[i] or now - d.start_tick[i] >= d.timeout_ticks)
    ):
        d.active[i] = False
        counts[0] = fail(i, src, dst, robots, tick, rules, samples, events, counts[0])
        return FAIL
    if not resume:  # a new drive: started by the engine after the kernel
        k = counts[1]
        d.start_robot[k] = i
        d.start_src[k] = src
        d.start_dst[k] = dst
        counts[1] = k + 1
    d.last_tick[i] = now
    return RUN


@njit(inline="always", refcounts=False)
def _attempt(i, first, robots, tick, world, rules, samples, events, drives):
    """``go`` with robot ``i``'s candidates from ``first`` on, until one does not fail.

    Returns ``(status, position)``: FAILED (and the list's length) when the list is exhausted.
    """
    for c in range(first, drives.listed[i]):
        status = _go(i, drives.lists[i, c], robots, tick, world, rules, samples, events, drives)
        if status != FAIL:
            return status, c
    return FAIL, drives.listed[i]


@njit(refcounts=False)
def _physics_rescue_tick(  # noqa: D417 (the shared arguments described as a group)
    robots, tick, world, plans, rules, samples, events, scratch, drives
):
    """Tick the rescue tree below the home branch for every robot not ``done``, in robot order.

    Args:
        robots, tick, world, plans, rules, samples, events: As for the graph world's
            :func:`~edlc.sim.rescue.kernels.rescue_tick`.
        scratch: Input ``done`` (robots whose tree already SUCCEEDED at home this tick: left
            alone); output ``status`` (not written for them); scratch ``cand_edge``.
        drives: The world's drives and the XBT's memory (see the module); output: the drives to
            start and ``counts`` ``[n_events, n_starts]`` (zero on entry).
    """
    n_sites = world.targets.shape[0] - 1
    branch, pos, status = drives.branch, drives.pos, scratch.status
    for i in range(robots.node.shape[0]):
        if scratch.done[i]:
            continue
        nxt = RETURN
        running = branch[i]
        if running != IDLE:  # the root choice resumes its RUNNING branch at its move
            branch[i] = IDLE
            result = FAIL
            if running == EXPLORE or robots.carrying[i]:  # (else `when carrying` fails: halted)
                result, at = _attempt(
                    i, pos[i], robots, tick, world, rules, samples, events, drives
                )
                if result == RUN:
                    branch[i] = running
                    pos[i] = at
            if result != FAIL or running == EXPLORE:
                status[i] = result
                continue
            nxt = EXPLORE  # the return branch failed: the choice goes on with explore
        else:
            picked, drives.counts[0] = pick_up(
                i, robots, tick, world, rules, events, drives.counts[0]
            )
            if picked:
                status[i] = OK
                continue
            if not robots.carrying[i]:
                nxt = EXPLORE
        result = FAIL
        while nxt <= EXPLORE:  # (when carrying:) target_home; move, else target_victim; move
            set_target(i, nxt, robots, tick, n_sites, rules.retarget_p)
            drives.listed[i] = candidate_edges(
                i, robots, tick, world, plans, rules, drives.lists[i], scratch.cand_edge
            )
            result, at = _attempt(i, 0, robots, tick, world, rules, samples, events, drives)
            if result == RUN:
                branch[i] = nxt
                pos[i] = at
            if result != FAIL:
                break
            nxt += 1
        status[i] = result


@njit(refcounts=False)
def physics_rescue_tick(robots, tick, world, plans, rules, samples, events, scratch, drives):
    """:func:`_physics_rescue_tick` on its structs given as plain tuples.

    As :func:`~edlc.sim.rescue.kernels.rescue_tick`: the structs are rebuilt in compiled code.
    """
    _physics_rescue_tick(
        S.Robots(*robots), S.Tick(*tick), S.WorldGraph(*world), S.Plans(*plans), S.Rules(*rules),
        S.SampleLog(*samples), S.Events(*events), S.Scratch(*scratch), S.Drives(*drives),
    )  # fmt: skip
