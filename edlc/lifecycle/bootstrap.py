"""Initial teacher versions: a teacher built for a scenario exactly as a run builds it.

:func:`initial_teacher` draws the scenario's world and the teachers' imperfect map from the
scenario's seed tree (:class:`edlc.experiment.seeds.RunSeeds`) as a run does, and builds the
teacher with :func:`edlc.teachers.factory.build_teacher`; :func:`init_teacher` registers it as
version 1 of a name (and deploys it), so that ``simulate --teacher NAME@deployed`` has a teacher
to load.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from edlc.experiment.config import DEFAULT_DESIGN, decision_node_ids
from edlc.experiment.seeds import RunSeeds
from edlc.lifecycle.registry import Registry
from edlc.lifecycle.registry.model import (
    AliasMove,
    RegistryError,
    VersionInfo,
    check_name,
    format_versions,
)
from edlc.sim.graph import NavGraph
from edlc.sim.scenario import Scenario
from edlc.teachers.artifacts import teacher_from_artifact, write_state
from edlc.teachers.base import Teacher
from edlc.teachers.factory import TEACHER_KINDS, build_teacher
from edlc.xbt.io import load

__all__ = ["init_teacher", "initial_teacher", "map_metrics"]


def _default_decisions() -> list[str]:
    return decision_node_ids(load(DEFAULT_DESIGN))


def initial_teacher(
    kind: str,
    scenario: Scenario,
    *,
    name: str | None = None,
    decision_ids: Sequence[str] | None = None,
) -> tuple[Teacher, NavGraph]:
    """A teacher of a built-in kind for a scenario, as a run with that scenario starts it.

    Args:
        kind: A built-in teacher kind (``dp``, ``oracle``, ``dp-black``, ...; see
            :data:`edlc.teachers.factory.TEACHER_KINDS`).
        scenario: The scenario (its ``seed`` fixes the world and the map).
        name: The teacher's own name (default: the kind).
        decision_ids: XBT node ids for the plan's next-hop table (default: the bundled design's).

    Returns:
        ``(teacher, world)``: the teacher and the true world graph it was built for.
    """
    if kind not in TEACHER_KINDS:
        raise RegistryError(f"unknown teacher kind {kind!r} (known: {', '.join(TEACHER_KINDS)})")
    seeds = RunSeeds.of(scenario)
    world = scenario.generate_graph(np.random.default_rng(seeds.world_graph))
    teacher_map = scenario.teacher_map.apply(world, np.random.default_rng(seeds.teacher_map))
    teacher = build_teacher(
        kind,
        true_graph=world,
        teacher_map=teacher_map,
        pickup_reward=scenario.victims.pickup_reward,
        dropoff_reward=scenario.victims.dropoff_reward,
        decision_ids=_default_decisions() if decision_ids is None else decision_ids,
    )
    if name is not None and name != teacher.name:
        state = teacher.state_dict()
        state["name"] = name
        teacher = teacher_from_artifact(write_state(state))
    return teacher, world


def map_metrics(model: NavGraph, world: NavGraph) -> dict[str, Any]:
    """How a teacher's map differs from the world: edge counts and mean cost error."""
    shared = np.intersect1d(model.keys, world.keys)
    missing = np.setdiff1d(world.keys, model.keys).size
    extra = np.setdiff1d(model.keys, world.keys).size
    n = world.n_nodes
    if shared.size:
        u, v = shared // n, shared % n
        err = float(np.mean(np.abs(model.edge_cost(u, v) - world.edge_cost(u, v))))
    else:
        err = 0.0
    return {
        "world_nodes": int(n),
        "world_edges": int(world.n_edges),
        "model_edges": int(model.n_edges),
        "missing_edges": int(missing),
        "extra_edges": int(extra),
        "mean_abs_cost_error": err,
    }


def init_teacher(
    registry: Registry,
    name: str,
    kind: str,
    scenario: Scenario,
    *,
    deploy: bool = True,
    created_by: str | None = None,
) -> tuple[VersionInfo, AliasMove | None]:
    """Register a new teacher's initial model for a scenario as version 1 (and deploy it).

    Args:
        registry: Where to register.
        name: The new teacher name (must not exist yet).
        kind: Built-in kind (see :func:`initial_teacher`).
        scenario: The scenario the teacher is built for.
        deploy: Point the ``deployed`` alias at the new version.
        created_by: Recorded in the manifest.

    Returns:
        ``(version, deploy_move)`` (``deploy_move`` is ``None`` without ``deploy``).

    Raises:
        RegistryError: If the name exists already or the kind is unknown.
    """
    check_name(name)
    with registry.lock():
        if name in registry.names():
            versions = format_versions(registry.version_numbers(name))
            raise RegistryError(
                f"teacher {name!r} already exists in {registry.root} (versions: {versions}); "
                "init-teacher only makes version 1 of a new name"
            )
        teacher, world = initial_teacher(kind, scenario, name=name)
        trainer = {
            "method": "initial",
            "kind": kind,
            "scenario": scenario.name,
            "scenario_digest": scenario.digest(),
            "seed": scenario.seed,
            "teacher_map": scenario.teacher_map.model_dump(mode="json"),
            "world_digest": world.digest(),
        }
        info = registry.register(
            name,
            teacher,
            trainer=trainer,
            metrics=map_metrics(teacher.model, world),
            created_by=created_by,
        )
        move = registry.deploy(name, info.version) if deploy else None
    return info, move
