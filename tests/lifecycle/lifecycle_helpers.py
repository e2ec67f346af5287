"""Shared helpers for the lifecycle tests: small real teachers and registry scripts."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from edlc.sim.graph import NavGraph
from edlc.sim.rescue.samples import Samples
from edlc.sim.scenario.presets import preset
from edlc.teachers.dp import DPTeacher
from edlc.teachers.oracle import OracleTeacher

HERE = Path(__file__).parent


def world_and_map(seed: int = 0, nodes: int = 30) -> tuple[NavGraph, NavGraph]:
    """The world graph and the teachers' map of the ``small`` scenario, as a run draws them."""
    sc = preset("small").with_overrides({"seed": seed, "nodes": nodes})
    seeds = np.random.SeedSequence(sc.seed).spawn(8)
    world = sc.generate_graph(np.random.default_rng(seeds[0]))
    return world, sc.teacher_map.apply(world, np.random.default_rng(seeds[1]))


def random_samples(world: NavGraph, rng: np.random.Generator, n: int) -> Samples:
    """``n`` samples on random real edges (some failed on random pairs), as students report."""
    e = rng.integers(0, world.n_edges, size=n)
    src, dst = world.src[e].copy(), world.dst[e].copy()
    cost = world.cost[e] * rng.uniform(0.5, 1.5, size=n)
    failed = rng.random(n) < 0.1
    return Samples.build(src, dst, cost, failed, robot=rng.integers(0, 5, n), tick=np.arange(n))


def dp_teacher(
    seed: int = 0, *, name: str = "dp", episodes: int = 0, pending: int = 0
) -> DPTeacher:
    """A DP teacher on the small scenario's map after ``episodes`` learning updates."""
    world, model = world_and_map(seed)
    teacher = DPTeacher(model, name=name)
    rng = np.random.default_rng(seed + 1000)
    for ep in range(1, episodes + 1):
        teacher.learn(random_samples(world, rng, 40))
        teacher.begin_episode(ep)
    if pending:
        teacher.learn(random_samples(world, rng, pending))
    return teacher


def oracle_teacher(seed: int = 0, *, name: str = "oracle") -> OracleTeacher:
    """An oracle on the small scenario's world."""
    return OracleTeacher(world_and_map(seed)[0], name=name)


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def python(code: str, *, env: dict[str, str] | None = None, **kwargs) -> subprocess.Popen:
    """Start ``python -c code`` (dedented) with this directory importable."""
    prelude = f"import sys\nsys.path.insert(0, {str(HERE)!r})\n"
    return subprocess.Popen(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        env=env,
        text=True,
        **kwargs,
    )
