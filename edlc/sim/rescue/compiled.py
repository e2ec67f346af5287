"""The compiled engine (``engine="compiled"``): the bundled rescue tree as one numba kernel.

:class:`CompiledRescue` ticks a :class:`~edlc.sim.rescue.leaves.RescueSwarm` through the tree of
``edlc/data/xbt/rescue.json`` with the result of the batched evaluator, bit for bit (the engine
differential tests compare whole recordings), at a fraction of its cost:

1. the school's part of the home branch for the robots at home, with the batched leaf
   ``home_visit`` (samples handed in, plans taken: the teachers' logic, in one place);
2. the rest of the tree (the drop-off at home; pick-up, the way home, exploring, the ``move``
   external choice with its candidate edges and ``go``) for every robot in one call of the
   compiled :func:`~edlc.sim.rescue.kernels.rescue_tick`, in robot order;
3. the school's judgement of the teachers of the robots that delivered
   (:meth:`~edlc.sim.rescue.home.Home.delivered`, what ``drop_off`` calls).

The results are the batched evaluator's, which ticks the home branch of every robot at home
before any robot's later branches: nothing a robot does after home depends on another robot, nor
on the trust that the deliveries change (read only at the next visits).

:func:`compiled_support` says why a run cannot use it (a design other than the bundled ``rescue``
and ``rescue-q``, ``rescue-q`` in the physics world, a recorded XBT trace); ``auto`` then picks the
batched or reference engine. The physics world has its own compiled engine
(:mod:`~edlc.sim.rescue.compiled_physics`), and so has the RL(Q) design
(:mod:`~edlc.sim.rescue.compiled_q`).
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from edlc._jit import JIT, announce_compile
from edlc.sim.rescue.kernels import max_events_per_robot, rescue_tick
from edlc.sim.rescue.structs import events_for, kernel_args, scratch_for
from edlc.xbt.engines import AUTO_THRESHOLD, Engine, make_evaluator
from edlc.xbt.errors import XbtError
from edlc.xbt.io import loads

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.sim.graph import NavGraph
    from edlc.sim.rescue.leaves import RescueSwarm
    from edlc.sim.rescue.structs import Events, Scratch
    from edlc.xbt.leaves import LeafRegistry
    from edlc.xbt.nodes import Node

__all__ = [
    "RESCUE_ENGINES",
    "CompiledRescue",
    "compiled_support",
    "rescue_design",
    "rescue_engine",
]


@cache
def rescue_design() -> Node:
    """The root of the bundled rescue tree (``edlc/data/xbt/rescue.json``), the one compiled."""
    text = resources.files("edlc").joinpath("data/xbt/rescue.json").read_text()
    return loads(text, "json", filename="rescue.json").root


def compiled_support(
    tree: Node, *, world_kind: str, trace: bool, design_name: str | None = None
) -> str | None:
    """Why the compiled engine cannot run this swarm, or ``None`` if it can.

    Args:
        tree: The design's root.
        world_kind: ``"graph"`` or ``"physics"``.
        trace: Whether the run records every node visit (``/xbt/trace``).
        design_name: The design's name, for the message (default: the root's name).
    """
    from edlc.sim.rescue.compiled_q import rescue_q_design

    if tree == rescue_q_design():  # the RL(Q) design: the graph world only
        if world_kind != "graph":
            return (
                f"the compiled RL(Q) engine runs the graph world only, not the {world_kind} world"
            )
    elif tree != rescue_design():
        name = design_name or tree.name or "root"
        return f"the compiled engine runs the bundled rescue designs only, not {name!r}"
    if world_kind not in ("graph", "physics"):
        return f"the compiled engine runs the graph and physics worlds, not the {world_kind} world"
    if trace:
        return "the compiled engine does not record /xbt/trace (use --engine batched)"
    return None


class CompiledRescue:
    """The rescue tree of a swarm as a compiled kernel (an :class:`~edlc.xbt.engines.Engine`).

    Args:
        n_agents: Swarm size.
    """

    mode: ClassVar[str] = "compiled"
    jit: ClassVar[bool] = JIT
    """Whether the kernel is compiled (``False`` under ``EDLC_NO_JIT=1``: plain Python)."""

    def __init__(self, n_agents: int) -> None:
        if n_agents < 1:
            raise XbtError(f"n_agents must be >= 1, got {n_agents}")
        announce_compile(rescue_tick, "the compiled engine's tick kernel")
        self.n_agents = n_agents
        self._status = np.zeros(n_agents, np.int8)
        self._reward = np.zeros(n_agents, np.float64)
        self._graph: NavGraph | None = None
        self._per_robot = 0
        self._scratch = scratch_for(n_agents, 0, status=self._status)
        self._events = events_for(0)
        self._buffers = (tuple(self._events), tuple(self._scratch))  # as the kernel takes them

    def _fit(self, graph: NavGraph) -> None:
        """Size the scratch and event buffers for the graph's largest out-degree."""
        self._graph = graph
        degree = int(graph.out_degree().max()) if graph.n_nodes else 0
        self._per_robot = max_events_per_robot(degree)
        self._scratch = scratch_for(self.n_agents, degree + 1, status=self._status)
        self._events = events_for(self.n_agents * self._per_robot)
        self._buffers = (tuple(self._events), tuple(self._scratch))  # as the kernel takes them

    def buffers(self, graph: NavGraph) -> tuple[Events, Scratch, int]:
        """The kernel's event and scratch buffers for ``graph``, and the most events per robot.

        For a caller that runs the tick kernel itself (the whole-tick kernel of
        :mod:`edlc.experiment.tick_kernel`).
        """
        if graph is not self._graph:
            self._fit(graph)
        return self._events, self._scratch, self._per_robot

    def tick(self, ctx: RescueSwarm, agents: np.ndarray | None = None) -> tuple[np.ndarray, Any]:
        """Tick every robot once: ``(status int8[N], reward float64[N])`` (arrays reused)."""
        if agents is not None:
            raise XbtError("the compiled engine ticks the whole swarm (agents=None)")
        arrays, world = ctx.arrays, ctx.world
        graph = world.graph
        if graph is not self._graph:
            self._fit(graph)
        status = self._status
        home = (arrays.node == graph.home).nonzero()[0]  # (methods, not np.*: no Python call)
        if home.size:
            ctx.visit_home(home)  # the school's part of the home branch; drop-offs follow below
        samples = ctx.samples
        needed = int(np.maximum.reduce(samples.count)) + self._per_robot
        if needed > samples.capacity:
            samples.grow(needed)
        school = ctx.school
        n_events, n_dropped = rescue_tick(
            *kernel_args(ctx),
            *self._buffers,
        )
        if n_dropped and not ctx.is_virtual:  # drop_off's judgement of the teachers followed
            school.delivered(self._scratch.dropped[:n_dropped], arrays)
        if n_events:
            ev = self._events
            ctx.events.extend(
                ev.robot[:n_events].copy(), ev.kind[:n_events].copy(), ev.value[:n_events].copy()
            )
        self._reward[...] = arrays.reward
        return status, self._reward

    def reset(self, agents: np.ndarray | None = None, *, learning: bool = False) -> None:
        """Nothing to reset: the rescue tree keeps no memory between ticks in the graph world."""


RESCUE_ENGINES = ("auto", "compiled", "batched", "reference")
"""The engines a rescue swarm can run on (``--engine``; identical results)."""


def rescue_engine(
    tree: Node,
    leaves: LeafRegistry,
    n_agents: int,
    rng: np.random.Generator,
    tracer: Any = None,
    *,
    mode: str = "auto",
    world_kind: str = "graph",
    threshold: int = AUTO_THRESHOLD,
    design_name: str | None = None,
) -> Engine | CompiledRescue:
    """The engine of one rescue swarm: compiled where it applies, else the XBT engines.

    Args:
        tree: The design's root.
        leaves: The world's rescue leaves (:func:`~edlc.sim.rescue.registry.leaf_registry`).
        n_agents: Swarm size.
        rng: The XBT's own draws (the batched and reference engines).
        tracer: The ``/xbt/trace`` collector, or ``None``.
        mode: One of :data:`RESCUE_ENGINES`. ``"auto"`` is the compiled engine when it applies
            (:func:`compiled_support`) and numba compiles, else the XBT engines' own choice.
        world_kind: The swarm's world (``"graph"`` or ``"physics"``).
        threshold: Swarm size from which the XBT engines' ``auto`` is the batched evaluator.
        design_name: The design's name (in the message of a refusal).

    Raises:
        XbtError: An unknown mode, or ``"compiled"`` for a swarm it cannot run (the reason).
    """
    if mode not in RESCUE_ENGINES:
        raise XbtError(f"engine must be one of {', '.join(RESCUE_ENGINES)}, not {mode!r}")
    if mode in ("auto", "compiled"):
        why = compiled_support(
            tree, world_kind=world_kind, trace=tracer is not None, design_name=design_name
        )
        if why is None and (mode == "compiled" or JIT):
            from edlc.sim.rescue.compiled_q import CompiledRescueQ, rescue_q_design

            if tree == rescue_q_design():
                return CompiledRescueQ(tree, n_agents, rng)
            if world_kind == "physics":  # (the physics world's go: moves over several ticks)
                from edlc.sim.rescue.compiled_physics import CompiledPhysicsRescue

                return CompiledPhysicsRescue(n_agents)
            return CompiledRescue(n_agents)
        if mode == "compiled":
            raise XbtError(str(why))
    return make_evaluator(tree, leaves, n_agents, rng, tracer, mode=mode, threshold=threshold)
