"""The rescue leaves for ONE robot, in plain Python: the readable specification.

Each function here is the reference form of a rescue leaf (the rules are listed in
:mod:`edlc.sim.rescue.leaves`): it receives a :class:`RobotView` (robot ``i`` of a swarm) and
reads and writes the swarm's arrays element by element. Nothing here calls the batched leaves or
their helpers, so the engine differential tests (``tests/sim/test_rescue_engines.py``) compare two
independent forms of every rule. Speed does not matter here: the engine chooser (``auto``) runs the
batched leaves whenever they are faster.

What the two forms share is the data (:mod:`~edlc.sim.rescue.arrays`), the world (its graph) and
the teachers at home (:class:`~edlc.sim.rescue.home.Home`): a home visit and a delivery are the
school's logic, which both forms call with the index array of the robots concerned.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Protocol

import numpy as np

from edlc.codes import Activity, RewardKind
from edlc.sim.rescue.arrays import RECENT
from edlc.xbt.nodes import Result, Status

if TYPE_CHECKING:  # pragma: no cover - typing only
    from collections.abc import Callable

    from edlc.sim.rescue.arrays import SampleBuffer, SwarmArrays, TickEvents, TickRandom
    from edlc.sim.rescue.home import Home
    from edlc.sim.worlds.base import World

__all__ = ["REFERENCE_LEAVES", "RescueState", "RobotView", "go_learn_with"]


class RescueState(Protocol):
    """What the reference leaves read of a swarm (the rescue swarm satisfies it)."""

    world: World
    school: Home
    arrays: SwarmArrays
    random: TickRandom
    samples: SampleBuffer
    events: TickEvents
    tick: int
    is_virtual: bool
    explore: bool
    random_fallback: bool
    loop_guard: bool
    locate_p: float
    pickup_reward: float
    dropoff_reward: float
    retarget_p: float
    failure_penalty: float

    def virtual(self) -> RescueState:
        """A copy whose moves are simulated on copies of the arrays."""
        ...


class RobotView:
    """Robot ``i`` of a swarm: the per-agent state the reference leaves receive.

    Args:
        swarm: The swarm (its arrays are read and written in place).
        i: The robot's index.
    """

    __slots__ = ("i", "swarm")

    def __init__(self, swarm: RescueState, i: int) -> None:
        self.swarm = swarm
        self.i = i

    def virtual(self) -> RobotView:
        """The same robot in a virtual copy of the swarm."""
        return RobotView(self.swarm.virtual(), self.i)


# -- one robot's helpers ------------------------------------------------------------------------
def _group(target: int) -> int:
    """Decision group of a target: 0 for home (and no target), 1 for the victim sites."""
    return 1 if target > 0 else 0


def _deciding_teacher(s: RobotView) -> int:
    """The teacher whose decisions the robot follows toward its current target."""
    a = s.swarm.arrays
    return int(a.teacher[s.i, _group(int(a.target[s.i]))])


def _give(s: RobotView, kind: RewardKind, value: float) -> None:
    """A reward this tick: added to the robot's tick reward, and a reward event."""
    s.swarm.arrays.reward[s.i] += value
    s.swarm.events.add_one(s.i, kind, value)


def _set_target(s: RobotView, target: int) -> None:
    """Set the target; a robot whose target changes forgets its recent nodes."""
    a = s.swarm.arrays
    if int(a.target[s.i]) != target:
        a.recent[s.i, :] = -1
    a.target[s.i] = target


def _planned_hop(s: RobotView) -> tuple[int, bool]:
    """The plan's next hop toward the target, unless it is a loop: ``(hop, loop)``.

    A hop into a node the robot left since its target last changed is a loop (a mutated table
    entry): the robot distrusts it (hop -1). Not at the target, nor once the robot has left it
    (a round trip at a site passes nodes of the way in).
    """
    w, i = s.swarm, s.i
    node, target = int(w.arrays.node[i]), int(w.arrays.target[i])
    plan = int(w.arrays.plan[i, _group(target)])
    hop = w.school.next_hop_one(plan, target, node)
    if not w.loop_guard:
        return hop, False
    recent = [int(v) for v in w.arrays.recent[i]]
    goal = int(w.world.targets[max(target, 0)])
    loop = hop >= 0 and hop in recent and node != goal and goal not in recent
    return (-1 if loop else hop), loop


def _epsilon(s: RobotView) -> float:
    """The exploration rate of the robot's deciding teacher (0 with exploration off)."""
    if not s.swarm.explore:
        return 0.0
    return s.swarm.school.epsilon_one(_deciding_teacher(s))


def _edge(s: RobotView, src: int, dst: int) -> int:
    """Index of the true graph's edge ``src -> dst``, or -1 if there is none."""
    graph = s.swarm.world.graph
    for e in range(int(graph.indptr[src]), int(graph.indptr[src + 1])):
        if int(graph.indices[e]) == dst:
            return e
    return -1


def _potential(s: RobotView) -> float:
    """The plan's cost from the robot's node to its target (0 where unknown)."""
    a, i = s.swarm.arrays, s.i
    target = int(a.target[i])
    plan = int(a.plan[i, _group(target)])
    d = s.swarm.school.cost_to_target_one(plan, target, int(a.node[i]))
    return d if math.isfinite(d) else 0.0


# -- the leaves ---------------------------------------------------------------------------------
def at_home(s: RobotView) -> bool:
    """The robot stands on the home node."""
    return int(s.swarm.arrays.node[s.i]) == int(s.swarm.world.graph.home)


def carrying(s: RobotView) -> bool:
    """The robot carries a victim."""
    return bool(s.swarm.arrays.carrying[s.i])


def victim_located(s: RobotView) -> bool:
    """At a victim site, the robot locates a victim this tick (probability ``locate_p``)."""
    w = s.swarm
    at_site = bool(w.world.site_mask[int(w.arrays.node[s.i])])
    return at_site and float(w.random.locate[s.i]) < w.locate_p


def pick_up(s: RobotView) -> float | Status:
    """Pick up the located victim (+pickup reward); fails when already carrying."""
    w = s.swarm
    w.arrays.activity[s.i] = Activity.RESCUE
    if w.arrays.carrying[s.i]:
        return Status.FAILED
    w.arrays.carrying[s.i] = True
    _give(s, RewardKind.PICKUP, w.pickup_reward)
    w.arrays.delivered[s.i] += w.pickup_reward
    return w.pickup_reward


def drop_off(s: RobotView) -> float:
    """Deliver the carried victim at home (+drop-off reward); the home judges the teachers."""
    w = s.swarm
    w.arrays.carrying[s.i] = False
    _give(s, RewardKind.DROPOFF, w.dropoff_reward)
    w.arrays.delivered[s.i] += w.dropoff_reward
    if not w.is_virtual:
        w.school.delivered(np.array([s.i]), w.arrays)
    return w.dropoff_reward


def home_visit(s: RobotView) -> float:
    """Hand in the samples and take a plan from the teachers at home."""
    w = s.swarm
    w.arrays.activity[s.i] = Activity.HOME
    if not w.is_virtual:
        robots = np.array([s.i])
        samples, owner = w.samples.take(robots)
        w.school.visit(robots, samples, owner, w.arrays, w.world.graph)
    return 0.0


def target_home(s: RobotView) -> float:
    """Head for home (target 0)."""
    _set_target(s, 0)
    s.swarm.arrays.activity[s.i] = Activity.RETURN
    return 0.0


def target_victim(s: RobotView) -> float:
    """Keep the current victim site, or pick a random one (none yet, or with ``retarget_p``)."""
    w = s.swarm
    n_sites = len(w.world.targets) - 1
    if int(w.arrays.target[s.i]) < 1 or float(w.random.retarget[s.i]) < w.retarget_p:
        pick = int(float(w.random.retarget_pick[s.i]) * n_sites)
        _set_target(s, 1 + min(pick, n_sites - 1))
    w.arrays.activity[s.i] = Activity.EXPLORE
    return 0.0


def candidate_edges(s: RobotView) -> list[int]:
    """The plan's next hop, then the other real out-neighbours; exploration may swap the first.

    With the teacher's epsilon (or always, after a loop or, with the random fallback, when the
    planned hop is not a real edge) the first real candidate is swapped with a uniformly random
    real one, itself included. A planned hop that is not a real edge stays first (its failure is
    reported to the teacher).
    """
    w = s.swarm
    graph = w.world.graph
    node = int(w.arrays.node[s.i])
    hop, loop = _planned_hop(s)
    first, end = int(graph.indptr[node]), int(graph.indptr[node + 1])
    real = [int(graph.indices[e]) for e in range(first, end)]  # out-neighbours, table order
    if hop in real:
        real.remove(hop)
        real.insert(0, hop)
    fake = hop >= 0 and hop not in real
    forced = loop or (fake and w.random_fallback)
    explore = float(w.random.explore[s.i]) < _epsilon(s) or forced
    if len(real) > 1 and explore:
        other = min(int(float(w.random.explore_pick[s.i]) * len(real)), len(real) - 1)
        real[0], real[other] = real[other], real[0]
    return [hop, *real] if fake else real


def go(s: RobotView, dst: int) -> float | Status:
    """Cross edge ``node -> dst`` in one tick; fail (a failure sample) if it does not exist."""
    w, i = s.swarm, s.i
    src, dst = int(w.arrays.node[i]), int(dst)
    edge = _edge(s, src, dst)
    teacher = _deciding_teacher(s)
    if edge < 0:
        w.events.add_one(i, RewardKind.FAILURE, 0.0)
        w.samples.append_one(i, w.tick, src, dst, w.failure_penalty, True, teacher)
        return Status.FAILED
    cost = float(w.world.graph.cost[edge])
    w.arrays.recent[i, w.tick % RECENT] = src
    w.arrays.node[i] = dst
    w.arrays.damage[i] += cost
    _give(s, RewardKind.MOVE, -cost)
    w.samples.append_one(i, w.tick, src, dst, cost, False, teacher)
    return -cost


def go_learn_with(go_one: Callable[[RobotView, int], float | Status]) -> Callable[..., Result]:
    """The ``go_learn`` leaf over a world's reference ``go``: the same move, a shaped reward.

    The XBT reward is ``-cost + d(node) - d(next)`` with ``d`` the plan's cost to the target; a
    failed hop gets ``-failure_penalty``; the recorded reward is the move's, as for ``go``.
    """

    def go_learn(s: RobotView, dst: int) -> Result:
        before = _potential(s)
        outcome = go_one(s, dst)
        after = _potential(s)
        if outcome is Status.FAILED:
            return Result(Status.FAILED, -s.swarm.failure_penalty)
        if isinstance(outcome, Status):  # RUNNING: a world whose moves take several ticks
            return Result(outcome, 0.0 + before - after)
        return Result(Status.SUCCEEDED, outcome + before - after)

    go_learn.__doc__ = go_learn_with.__doc__
    return go_learn


def node_target(s: RobotView) -> int:
    """Q-table key of the RL(Q) move node: ``node * K + target``."""
    a = s.swarm.arrays
    k = len(s.swarm.world.targets)
    return int(a.node[s.i]) * k + max(int(a.target[s.i]), 0)


def current_node(s: RobotView) -> int:
    """The robot's current node (Q-table key of the q_choice move)."""
    return int(s.swarm.arrays.node[s.i])


REFERENCE_LEAVES: dict[tuple[str, str], Callable[..., object]] = {
    ("condition", "at_home"): at_home,
    ("condition", "carrying"): carrying,
    ("condition", "victim_located"): victim_located,
    ("action", "pick_up"): pick_up,
    ("action", "drop_off"): drop_off,
    ("action", "home_visit"): home_visit,
    ("action", "target_home"): target_home,
    ("action", "target_victim"): target_victim,
    ("action", "go"): go,
    ("action", "go_learn"): go_learn_with(go),
    ("generator", "candidate_edges"): candidate_edges,
    ("key", "node_target"): node_target,
    ("key", "current_node"): current_node,
}
"""``(kind, name)`` -> the reference form of every rescue leaf of the graph world."""
