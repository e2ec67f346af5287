"""Snapshots of a running simulation: everything a continuation needs, as plain arrays.

A run records a snapshot at the start of every ``every``-th episode (before that episode's damage)
as an attachment ``snapshots/episode-NNNNN.npz.zst`` (log time: the episode's first tick). It is
a flat ``.npz`` of plain arrays (no pickles: :func:`~edlc.teachers.artifacts.write_state`,
deterministic bytes), zstd-compressed, with these keys:

* ``meta``: JSON (format, tick, episode, the random generators' states, the episodes so far,
  which teacher models the recorder has written);
* ``world.*``: the world graph as it is then (damage replaces it);
* ``teacher<g>.*``: each teacher's own ``state_dict`` (model, epsilon, pending samples, ...);
* ``swarm<s>.robots.*``: the robots' arrays; ``swarm<s>.samples.*`` their sample buffers: each
  robot's count, and each field's held samples, robot by robot in time order (one flat array);
* ``swarm<s>.school.*``: trust, promises, deliveries, the plan book (every plan's tables).

:func:`restore` puts a snapshot into a freshly built :class:`~edlc.experiment.loop.Simulation`
of the same config, after which playing on from that episode gives the run's own bytes (the fork
tests check it message by message). Only runs of the bundled rescue design in the graph world are
snapshotted (their engines keep no state between ticks); :func:`can_snapshot` says so.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np

from edlc.errors import EdlcError
from edlc.experiment.config import EpisodeResult
from edlc.sim.graph import NavGraph
from edlc.teachers.artifacts import read_state, write_state
from edlc.teachers.plan import Plan

if TYPE_CHECKING:
    from edlc.experiment.loop import Simulation

__all__ = [
    "SNAPSHOT_PREFIX",
    "SnapshotError",
    "can_snapshot",
    "capture",
    "capture_npz",
    "compress",
    "restore",
    "snapshot_name",
]

SNAPSHOT_PREFIX = "snapshots/episode-"
_FORMAT = 2
"""Format 2 keeps a robot's held samples only (its filled slots, robot by robot); format 1 kept
every robot's slots up to the longest buffer, stale ones included."""
_FORMATS_READ = (1, 2)
_SMALL_SNAPSHOT = 16 << 20
"""Snapshots up to this many bytes are compressed at zstd level 9, larger ones at level 3."""
_SCHOOL_ARRAYS = (
    "current",
    "source",
    "live_epsilon",
    "trust",
    "used",
    "baseline",
    "promised",
    "last_delivery",
    "offered",
    "accepted",
    "_u",
)
_SAMPLE_FIELDS = ("tick", "src", "dst", "cost", "failed", "teacher")


class SnapshotError(EdlcError):
    """A snapshot that does not fit the run (damaged, or of another format or run)."""


def snapshot_name(episode: int) -> str:
    """The attachment name of the snapshot taken at the start of ``episode``."""
    return f"{SNAPSHOT_PREFIX}{episode:05d}.npz.zst"


def can_snapshot(sim: Simulation) -> bool:
    """Whether a snapshot holds the whole state: the bundled rescue design in the graph world.

    Its engines keep no state between ticks there (no node stays RUNNING), whichever engine
    ticks it, so the snapshot (and the file) does not depend on the engine.
    """
    from edlc.sim.rescue.compiled import rescue_design

    tree = sim.config.tree  # (not the RL(Q) design: its Q-values are not in a snapshot)
    return all(swarm.world is sim.world for swarm in sim.swarms) and tree.root == rescue_design()


def _rng_state(rng: np.random.Generator) -> dict[str, Any]:
    return dict(rng.bit_generator.state)


def _set_rng(rng: np.random.Generator, state: dict[str, Any]) -> None:
    rng.bit_generator.state = state


def capture(sim: Simulation, episode: int, recorded_models: list[bool]) -> bytes:
    """The simulation's state at the start of ``episode`` as compressed ``.npz`` bytes.

    ``compress(capture_npz(...))``: a recorder compresses in the background.

    Args:
        sim: The simulation, between episodes.
        episode: The episode about to start.
        recorded_models: Per teacher, whether the recorder has written its current model.
    """
    return compress(capture_npz(sim, episode, recorded_models))


def compress(npz: bytes) -> bytes:
    """The attachment's bytes of a snapshot's ``.npz`` (zstd: level 9, level 3 above 16 MB).

    A large swarm's snapshot is hundreds of MB (at 10,000 robots about 300 MB: the samples the
    robots hold and two plans' tables), where level 9 took 5.2 s a snapshot against 1.6 s at
    level 3 for 13% more bytes; a paper-size snapshot is about 100 kB, where the level costs
    nothing.
    """
    import zstandard

    level = 9 if len(npz) <= _SMALL_SNAPSHOT else 3
    return bytes(zstandard.ZstdCompressor(level=level).compress(npz))


def capture_npz(sim: Simulation, episode: int, recorded_models: list[bool]) -> bytes:
    """The simulation's state at the start of ``episode`` as ``.npz`` bytes (not compressed).

    The arguments are those of :func:`capture`.
    """
    state: dict[str, Any] = {}
    meta: dict[str, Any] = {
        "format": _FORMAT,
        "episode": episode,
        "tick": sim.tick,
        "damage_rng": _rng_state(sim.damage_rng),
        "episodes": [asdict(e) for e in sim.episodes],
        "recorded_models": recorded_models,
        "swarms": [],
    }
    state.update(sim.world.graph.to_arrays("world."))
    for g, teacher in enumerate(sim.teachers):
        for key, value in teacher.state_dict().items():
            state[f"teacher{g}.{key}"] = np.asarray(value)
    for s, swarm in enumerate(sim.swarms):
        p = f"swarm{s}."
        robots, school = swarm.robots, swarm.school
        for key, value in vars(robots.arrays).items():
            state[f"{p}robots.{key}"] = value
        buf = robots.samples
        state[f"{p}samples.count"] = buf.count
        width = int(buf.count.max()) if buf.count.size else 0
        held = np.arange(width) < buf.count[:, None]  # the filled slots, robot by robot
        for name in _SAMPLE_FIELDS:
            state[f"{p}samples.{name}"] = getattr(buf, name)[:, :width][held]
        for name in _SCHOOL_ARRAYS:
            state[f"{p}school.{name}"] = getattr(school, name)
        observed = np.array(school._observed, dtype=np.float64).reshape(-1, 4)
        state[f"{p}school.observed"] = observed
        for k, plan in enumerate(school.book.plans):
            q = f"{p}plan{k}."
            state[q + "targets"] = plan.targets
            state[q + "next_hop"] = plan.next_hop
            state[q + "cost_to_target"] = plan.cost_to_target
            for node, table in plan.decisions.items():
                if table is not plan.next_hop:
                    state[f"{q}decision.{node}"] = table
        meta["swarms"].append(
            {
                "robots_rng": _rng_state(robots.random._rng),
                "school_rng": _rng_state(school._rng),
                "school_tick": school.tick,
                "robots_tick": robots.tick,
                "plans": [
                    {
                        "teacher": p_.teacher,
                        "serial": p_.serial,
                        "epsilon": p_.epsilon,
                        "expected_reward": p_.expected_reward,
                        "expected_damage": p_.expected_damage,
                        "episode": p_.episode,
                        "decisions": list(p_.decisions),
                    }
                    for p_ in school.book.plans
                ],
            }
        )
    state["meta"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    return write_state(state)


def restore(sim: Simulation, data: bytes) -> tuple[int, list[bool]]:
    """Put a snapshot into a freshly built simulation of the same config.

    Returns:
        ``(episode, recorded_models)``: the episode to play on from, and per teacher whether its
        model was already recorded (the recorder's memory).

    Raises:
        SnapshotError: The snapshot is damaged or does not fit the simulation.
    """
    import zstandard

    try:
        state = read_state(zstandard.ZstdDecompressor().decompress(data, max_output_size=2**34))
        meta = json.loads(bytes(state.pop("meta")).decode())
        if meta.get("format") not in _FORMATS_READ:
            raise SnapshotError(f"snapshot format {meta.get('format')!r} is not {_FORMAT}")
        if len(meta["swarms"]) != len(sim.swarms):
            raise SnapshotError("the snapshot is of a run with another number of swarms")
        sim.world.graph = NavGraph.from_arrays(state, "world.")
        for world in sim.worlds:
            world.graph_changed()
        _set_rng(sim.damage_rng, meta["damage_rng"])
        for g, teacher in enumerate(sim.teachers):
            prefix = f"teacher{g}."
            teacher.load_state_dict(
                {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}
            )
        for s, (swarm, info) in enumerate(zip(sim.swarms, meta["swarms"], strict=True)):
            _restore_swarm(swarm, state, info, f"swarm{s}.")
        sim.tick = int(meta["tick"])
        sim.episodes[:] = [EpisodeResult(**e) for e in meta["episodes"]]
        return int(meta["episode"]), [bool(x) for x in meta["recorded_models"]]
    except SnapshotError:
        raise
    except Exception as exc:  # damaged bytes, missing keys, wrong shapes: one clear error
        raise SnapshotError(f"snapshot does not restore: {type(exc).__name__}: {exc}") from None


def _restore_swarm(swarm: Any, state: dict[str, Any], info: dict[str, Any], p: str) -> None:
    robots, school = swarm.robots, swarm.school
    for key, value in vars(robots.arrays).items():
        saved = state[f"{p}robots.{key}"]
        if saved.shape != value.shape:
            raise SnapshotError(f"{p}robots.{key}: shape {saved.shape} is not {value.shape}")
        value[...] = saved
    buf = robots.samples
    count = state[f"{p}samples.count"]
    buf.count[...] = count
    width = int(count.max()) if count.size else 0
    if width > buf.capacity:
        buf.grow(width)
    ragged = state[f"{p}samples.tick"].ndim == 1  # (format 2; format 1 kept (N, width) rows)
    held = np.arange(width) < buf.count[:, None]
    for name in _SAMPLE_FIELDS:
        saved = state[f"{p}samples.{name}"]
        if ragged:
            getattr(buf, name)[:, :width][held] = saved
        else:
            getattr(buf, name)[:, : saved.shape[1]] = saved
    _set_rng(robots.random._rng, info["robots_rng"])
    robots.tick = int(info["robots_tick"])
    for name in _SCHOOL_ARRAYS:
        setattr(school, name, np.array(state[f"{p}school.{name}"]))
    school._observed = [
        (int(r), int(t), float(d), int(k)) for r, t, d, k in state[f"{p}school.observed"].tolist()
    ]
    _set_rng(school._rng, info["school_rng"])
    school.tick = int(info["school_tick"])
    plans = []
    for k, spec in enumerate(info["plans"]):
        q = f"{p}plan{k}."
        next_hop = state[q + "next_hop"]
        decisions = {node: state.get(f"{q}decision.{node}", next_hop) for node in spec["decisions"]}
        plans.append(
            Plan(
                teacher=spec["teacher"],
                serial=spec["serial"],
                targets=state[q + "targets"],
                next_hop=next_hop,
                cost_to_target=state[q + "cost_to_target"],
                epsilon=spec["epsilon"],
                expected_reward=spec["expected_reward"],
                expected_damage=spec["expected_damage"],
                episode=spec["episode"],
                decisions=decisions,
            )
        )
    school.book.plans = plans
    school.book._stack = school.book._costs = None
