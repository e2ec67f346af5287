"""A rescue swarm on a hand-made graph, driven tick by tick through the bundled rescue XBT.

Everything is the real thing: :class:`GraphWorld`, :class:`RescueSwarm`, :class:`School`, a real
teacher, the tree ``edlc/data/xbt/rescue.json`` and ``rescue_engine`` (compiled, batched or
reference).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from edlc.experiment.config import DEFAULT_DESIGN, DEFAULT_Q_DESIGN, decision_node_ids
from edlc.sim.graph import NavGraph
from edlc.sim.rescue import RescueSwarm, leaf_registry
from edlc.sim.rescue.compiled import rescue_engine
from edlc.sim.worlds.graph import GraphWorld
from edlc.teachers.dp import DPTeacher, EpsilonSchedule
from edlc.teachers.oracle import OracleTeacher
from edlc.teachers.school import School
from edlc.xbt.io import load

DESIGN = load(DEFAULT_DESIGN)
Q_DESIGN = load(DEFAULT_Q_DESIGN)  # the RL(Q) design: the same decision node ids
DECISIONS = tuple(decision_node_ids(DESIGN))
ENGINES = ("compiled", "batched", "reference")

# The tiny world:      2 ---15--- 0 (home) ---10--- 3
#   home 0,             \                          |
#   sites 1 and 2        16                        10
#                         \                        |
#                          `------- 4 ------------'
#                                   |
#                                  10
#                                   |
#                                   1
# out-neighbours: 0: [2, 3]  1: [4]  2: [0, 4]  3: [0, 4]  4: [1, 2, 3]
TINY_EDGES = ((0, 3, 10.0), (3, 4, 10.0), (4, 1, 10.0), (0, 2, 15.0), (2, 4, 16.0))
TINY_COORDS = np.array([[0.0, 0.0], [2.0, -2.0], [-1.0, 0.0], [1.0, 0.0], [1.0, -1.0]])


def symmetric_graph(edges, coords, home=0, sites=(1, 2)) -> NavGraph:
    src = [u for u, v, _ in edges] + [v for u, v, _ in edges]
    dst = [v for u, v, _ in edges] + [u for u, v, _ in edges]
    cost = [c for *_, c in edges] * 2
    return NavGraph.from_edges(src, dst, cost, coords, home=home, sites=sites)


def tiny_graph() -> NavGraph:
    return symmetric_graph(TINY_EDGES, TINY_COORDS)


def tunnel_map() -> NavGraph:
    """The teacher's map: the tiny world plus a cheap tunnel 3 <-> 1 that does not exist."""
    return symmetric_graph((*TINY_EDGES, (3, 1, 1.0)), TINY_COORDS)


def fixed_schedule(epsilon: float) -> EpsilonSchedule:
    """A schedule that starts at ``epsilon`` (and only moves when the teacher folds samples)."""
    return EpsilonSchedule(initial=epsilon, floor=0.0, pin_at_floor=False)


def make_teacher(kind: str, model: NavGraph, epsilon: float | None = 0.0):
    """An oracle, or a DP teacher starting at ``epsilon`` (``None``: the original schedule)."""
    if kind == "oracle":
        return OracleTeacher(model, decision_ids=DECISIONS)
    schedule = None if epsilon is None else fixed_schedule(epsilon)
    return DPTeacher(model, schedule=schedule, decision_ids=DECISIONS)


@dataclass
class Step:
    """What one tick gave: the ticker's outputs and the reward events (robot, kind, value)."""

    status: np.ndarray
    reward: np.ndarray
    robot: np.ndarray
    kind: np.ndarray
    value: np.ndarray
    before: np.ndarray  # nodes before the tick

    def events_of(self, r: int) -> list[tuple[int, float]]:
        sel = self.robot == r
        return list(zip(self.kind[sel].tolist(), self.value[sel].tolist(), strict=True))


class Rig:
    """One swarm on ``graph`` with one teacher, ticked through the rescue XBT (or ``design``)."""

    def __init__(
        self,
        engine: str,
        n_robots: int,
        *,
        graph: NavGraph | None = None,
        teacher=None,
        seed: int = 0,
        design=None,
        **swarm_options,
    ) -> None:
        self.graph = graph if graph is not None else tiny_graph()
        self.world = GraphWorld(self.graph)
        self.teacher = teacher if teacher is not None else make_teacher("oracle", self.graph)
        seeds = np.random.SeedSequence(seed).spawn(3)
        self.school = School(
            [self.teacher],
            n_robots,
            np.random.default_rng(seeds[0]),
            group_nodes=(DECISIONS[0], DECISIONS[-1]),
        )
        self.swarm = RescueSwarm(
            self.world, n_robots, self.school, np.random.default_rng(seeds[1]), **swarm_options
        )
        tree = (design if design is not None else DESIGN).root
        self.xbt_rng = np.random.default_rng(seeds[2])  # the XBT's own draws (RL(Q) exploration)
        self.ticker = rescue_engine(tree, leaf_registry(), n_robots, self.xbt_rng, mode=engine)
        assert self.ticker.mode == engine
        self.tick = 0
        self.episode = 0

    @property
    def arrays(self):
        return self.swarm.arrays

    def begin_episode(self) -> None:
        self.episode += 1
        self.school.begin_episode(self.episode, self.swarm)

    def step(self) -> Step:
        before = self.arrays.node.copy()
        self.swarm.begin_tick(self.tick)
        status, reward = self.ticker.tick(self.swarm)
        robot, kind, value = self.swarm.events.arrays()
        self.tick += 1
        return Step(status.copy(), reward.copy(), robot, kind, value, before)

    def start(self) -> Step:
        """Episode 1 and one tick from home: every robot takes the teacher's plan."""
        self.begin_episode()
        step = self.step()
        assert (self.arrays.plan >= 0).all()
        return step

    def place(
        self,
        node: int,
        *,
        target: int | None = None,
        carrying: bool | None = None,
        robots: np.ndarray | slice = slice(None),
    ) -> None:
        """Put robots somewhere (the state a run could reach), keeping their plans."""
        self.arrays.node[robots] = node
        if target is not None:
            self.arrays.target[robots] = target
        if carrying is not None:
            self.arrays.carrying[robots] = carrying


def binomial_band(n: int, p: float, z: float = 4.5) -> tuple[float, float]:
    """``n * p`` +- ``z`` standard deviations (a false alarm is ~1e-5 per check)."""
    sd = float(np.sqrt(n * p * (1 - p)))
    return n * p - z * sd, n * p + z * sd


@st.composite
def worlds(draw):
    """A random small directed world (dead ends allowed) and a teacher map that differs from it."""
    n = draw(st.integers(3, 7))
    pairs = [(u, v) for u in range(n) for v in range(n) if u != v]
    real = draw(st.lists(st.sampled_from(pairs), unique=True, min_size=1, max_size=len(pairs)))
    extra = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=4))
    missing = draw(st.lists(st.sampled_from(real), unique=True, max_size=3))
    believed = sorted((set(real) | set(extra)) - set(missing))
    coords = np.array([[float(i), float(i % 3)] for i in range(n)])
    n_sites = draw(st.integers(1, n - 1))

    def graph(edges):
        costs = [float(1 + (7 * u + 3 * v) % 11) for u, v in edges]
        return NavGraph.from_edges(
            [u for u, _ in edges],
            [v for _, v in edges],
            costs,
            coords,
            home=0,
            sites=range(1, n_sites + 1),
        )

    return graph(sorted(real)), graph(believed)
