"""A run's parts, built once from its config: the world, the teachers and one bundle per swarm.

:func:`build_parts` draws everything from the run's seed tree (:class:`~edlc.experiment.seeds.
RunSeeds`): the world graph and the teachers' map, then per swarm its world, school, robots and XBT
engine. :class:`Swarm` is what the loop steps and the recorder reads, :class:`Step` what one
step produced; :class:`TickTracer` is the
tracer an engine reports to when the run records ``/xbt/trace``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edlc.experiment.config import RunConfig, decision_node_ids, teacher_labels
from edlc.experiment.seeds import RunSeeds
from edlc.sim.graph import NavGraph
from edlc.sim.rescue import RescueSwarm, leaf_registry
from edlc.sim.rescue.compiled import rescue_engine
from edlc.sim.worlds.base import Terrain, World
from edlc.sim.worlds.graph import GraphWorld
from edlc.teachers.base import Teacher, TeacherSource
from edlc.teachers.channel import Channel
from edlc.teachers.factory import build_teacher
from edlc.teachers.school import School
from edlc.xbt.check import check
from edlc.xbt.engines import Engine
from edlc.xbt.errors import XbtError
from edlc.xbt.leaves import LeafRegistry
from edlc.xbt.nodes import Status, node_ids

__all__ = ["RESCUE_AUTO_THRESHOLD", "RunParts", "Step", "Swarm", "TickTracer", "build_parts"]

RESCUE_AUTO_THRESHOLD = 32
"""Swarm size from which ``engine="auto"`` ticks the rescue tree with the batched evaluator.

The rescue leaves' reference forms (``edlc/sim/rescue/reference.py``) are plain Python on one robot
(~60-100 us per robot-tick, the whole tick included); the batched evaluator costs ~2-3 ms per tick
at small sizes whatever the count. Measured (graph world, ``small`` scenario, a DP teacher, CPU
time per tick, best of 5): 4 robots 0.60 ms reference vs 1.90 ms batched, 16: 1.60 vs 2.94,
24: 2.29 vs 2.48, 32: 2.94 vs 2.91, 48: 3.90 vs 3.09; so the batched evaluator is faster from
about 32 robots on."""


class TickTracer:
    """Collects one tick of batched trace records, as arrays for ``/xbt/trace``."""

    def __init__(self, ids: list[str]) -> None:
        self.ids = ids
        self._index = {node_id: i for i, node_id in enumerate(ids)}
        self._parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []

    def record_batch(
        self, node_id: str, agents: np.ndarray, status: np.ndarray, reward: np.ndarray
    ) -> None:
        """Keep one node call."""
        self._parts.append((self._index[node_id], agents.copy(), status.copy(), reward.copy()))

    def record(self, agent: int, node_id: str, status: Status, reward: float) -> None:
        """Keep one visit (reference engine)."""
        self._parts.append(
            (self._index[node_id], np.array([agent]), np.array([int(status)]), np.array([reward]))
        )

    def take(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(node, agent, status, reward)`` of the tick, ordered by agent then visit order."""
        if not self._parts:
            empty = np.zeros(0, np.int32)
            return empty, empty, empty.astype(np.int8), np.zeros(0)
        node = np.concatenate([np.full(p[1].size, p[0], np.int32) for p in self._parts])
        agent = np.concatenate([p[1] for p in self._parts]).astype(np.int32)
        status = np.concatenate([p[2] for p in self._parts]).astype(np.int8)
        reward = np.concatenate([p[3] for p in self._parts]).astype(np.float64)
        self._parts.clear()
        order = np.argsort(agent, kind="stable")
        return node[order], agent[order], status[order], reward[order]


class Swarm:
    """One swarm: its robots, its world, its school, its XBT engine, its episode counters.

    Args:
        index: The swarm's number (``swarm`` on every per-swarm topic).
        robots: The rescue swarm (arrays and leaves).
        world: The swarm's own world (the run's graph world, or a physics world).
        school: The teachers at the swarm's home.
        ticker: The XBT engine (``tick(robots)``).
        global_teacher: Local teacher index shifted by one -> the run's teacher index (``-1``
            last: robots without a teacher).
        tracer: The trace collector, when the run records ``/xbt/trace``.
    """

    def __init__(
        self,
        index: int,
        robots: RescueSwarm,
        world: World,
        school: School,
        ticker: Engine,
        global_teacher: np.ndarray,
        tracer: TickTracer | None,
    ) -> None:
        self.index = index
        self.robots = robots
        self.world = world
        self.school = school
        self.ticker = ticker
        self.global_teacher = global_teacher
        self.tracer = tracer
        n_t = len(global_teacher) - 1
        self.ep_reward = np.zeros(n_t + 1)
        self.ep_deliveries = np.zeros(n_t + 1, np.int64)
        self.ep_failures = np.zeros(n_t + 1, np.int64)
        self.tally_scratch = np.zeros(n_t + 1)  # the tick's reward per deciding teacher

    def reset_episode(self) -> None:
        """Zero the episode counters."""
        self.ep_reward.fill(0.0)
        self.ep_deliveries.fill(0)
        self.ep_failures.fill(0)


@dataclass(frozen=True, slots=True)
class Step:
    """What one step of one swarm produced: read by the tallies and by the recorder.

    Attributes:
        reward: Each robot's real reward of the tick (an RL(Q) tree's own reward is shaped).
        deciding: Each robot's deciding teacher, as a local index (``-1``: no teacher yet).
        teacher: The same as the run's teacher index (``-1``: no teacher yet).
        robot: The tick's reward events: robot, ...
        kind: ... kind (:class:`~edlc.codes.RewardKind`) ...
        value: ... and value.
    """

    reward: np.ndarray
    deciding: np.ndarray
    teacher: np.ndarray
    robot: np.ndarray
    kind: np.ndarray
    value: np.ndarray


@dataclass
class RunParts:
    """Everything :func:`build_parts` makes for a run.

    Attributes:
        world: The run's graph world (the true graph; damage applies to it).
        damage_rng: The damage events' draws.
        teachers: The run's teachers, in config order.
        teacher_names: Their unique display names.
        node_ids: The design's node ids (``/xbt/trace``).
        swarms: One :class:`Swarm` per swarm.
        teacher_map: The map learning teachers start from (a fork builds new teachers on it).
        seeds: The run's seed tree.
    """

    world: GraphWorld
    damage_rng: np.random.Generator
    teachers: list[Teacher]
    teacher_names: list[str]
    node_ids: list[str]
    swarms: list[Swarm]
    teacher_map: NavGraph | None = None
    seeds: RunSeeds | None = None


def build_parts(config: RunConfig, source: TeacherSource | None = None) -> RunParts:
    """Build a run's world, teachers and swarms from its config and seed tree.

    Args:
        config: The run.
        source: Where ``name@version`` teacher specs come from (a registry, or a recording's
            attached teachers).
    """
    sc = config.scenario
    groups = config.swarm_teachers
    seeds = RunSeeds.of(sc, len(groups))
    world = GraphWorld(sc.generate_graph(np.random.default_rng(seeds.world_graph)))
    teacher_map = sc.teacher_map.apply(world.graph, np.random.default_rng(seeds.teacher_map))
    decisions = decision_node_ids(config.tree)
    teachers = [
        build_teacher(
            spec,
            true_graph=world.graph,
            teacher_map=teacher_map,
            pickup_reward=sc.victims.pickup_reward,
            dropoff_reward=sc.victims.dropoff_reward,
            decision_ids=decisions,
            source=source,
        )
        for spec in config.teachers
    ]
    ids = node_ids(config.tree.root)
    if sc.world == "physics":
        from edlc.sim.worlds.physics import PhysicsTerrain  # pymunk only when asked for

        terrain: Terrain = PhysicsTerrain(world, sc)
    else:
        terrain = world
    swarms = []
    for s, members in enumerate(groups):
        swarm_seeds = seeds.swarms[s]
        swarm_world = terrain.for_swarm(sc.robots, swarm_seeds.body)
        school = School(
            [teachers[i] for i in members],
            sc.robots,
            np.random.default_rng(swarm_seeds.school),
            group_nodes=(decisions[0], decisions[-1]) if decisions else ("move", "move"),
            channel=Channel(sc.channel.noise, sc.channel.bandwidth),
            base_trust=sc.students.base_trust,
            crossover=sc.students.crossover,
            report_all=sc.students.report_all,
        )
        robots = RescueSwarm(
            swarm_world,
            sc.robots,
            school,
            np.random.default_rng(swarm_seeds.robots),
            locate_p=sc.victims.locate_p,
            pickup_reward=sc.victims.pickup_reward,
            dropoff_reward=sc.victims.dropoff_reward,
            retarget_p=sc.victims.retarget_p,
            failure_penalty=sc.failure_penalty,
            explore=sc.students.explore,
            fallback=sc.students.fallback,
            loop_guard=sc.students.loop_guard,
        )
        tracer = TickTracer(ids) if config.trace_xbt else None
        leaves = leaf_registry(go=swarm_world.go_leaves())
        if s == 0:
            _check_design(config, leaves)
        ticker: Engine = rescue_engine(
            config.tree.root,
            leaves,
            sc.robots,
            np.random.default_rng(swarm_seeds.xbt),
            tracer,
            mode=config.engine,
            world_kind=swarm_world.kind,
            threshold=RESCUE_AUTO_THRESHOLD,
            design_name=config.tree.name,
        )
        global_teacher = np.array([*members, -1], dtype=np.int32)  # index -1 -> -1
        swarms.append(Swarm(s, robots, swarm_world, school, ticker, global_teacher, tracer))
    return RunParts(
        world=world,
        damage_rng=np.random.default_rng(seeds.damage),
        teachers=teachers,
        teacher_names=teacher_labels(tuple(t.name for t in teachers)),
        node_ids=ids,
        swarms=swarms,
        teacher_map=teacher_map,
        seeds=seeds,
    )


def _check_design(config: RunConfig, leaves: LeafRegistry) -> None:
    """Refuse a design the world's leaves cannot run (e.g. ``go`` outside a choice), up front.

    Raises:
        XbtError: The first problem :func:`~edlc.xbt.check.check` finds, and how many more.
    """
    problems = check(config.tree, leaves)
    if problems:
        more = f" (and {len(problems) - 1} more: edlc xbt check)" if len(problems) > 1 else ""
        raise XbtError(f"design: {problems[0]}{more}")
