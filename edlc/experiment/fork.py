"""Forking a recorded run: continue it from any tick with another teacher, design or scenario.

A run is a function of its config and seed, and its file holds both (and the teachers' artifacts),
so :func:`fork` re-creates the run, plays it to the fork tick exactly as recorded, then applies the
changes and plays on: *what would this teacher have done from that moment on?* The fork's file is
a complete run (the prefix re-simulated and checked against the parent message by message; a
prefix that differs is an error and nothing is written). Its ``edlc.run`` record keeps the
parent's configuration and, under ``fork``, the chain of forks (parent file and sha256, tick,
changes), so ``edlc replay FORK --verify`` re-creates the fork from its own file.

Changes (:class:`ForkChanges`): teachers (``oracle``, ``dp``, ``NAME@VERSION``, ... one per
teacher of the parent, ``=`` keeps one), a design (XBT JSON), scenario overrides (dotted keys of
what can change mid-run: rewards, damage, students, channel, ...) and more episodes. A fork with no
change is the parent, message for message.

Restoring the state at a tick: the parent's latest snapshot at or before it
(:mod:`edlc.experiment.snapshot`; a run records about 20) is restored, the messages before the
snapshot are copied from the parent, and the ticks from the snapshot to the fork tick are
re-simulated and checked. Without a usable snapshot (physics world, other designs, a damaged
one) the whole prefix is re-simulated from tick 0.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from edlc.errors import EdlcError
from edlc.experiment.config import RunConfig, decision_node_ids, teacher_labels
from edlc.experiment.loop import Simulation
from edlc.experiment.run import _output_paths, run_recorder
from edlc.experiment.snapshot import SnapshotError
from edlc.record.output import OutputLock, fsync_dir, fsync_file, make_folder, refused_writes
from edlc.teachers.base import TeacherSource

__all__ = ["FIXED_KEYS", "ForkChanges", "ForkError", "ForkResult", "fork", "replay_forks"]

FIXED_KEYS = (
    "name",
    "description",
    "nodes",
    "size",
    "robots",
    "ticks",
    "seed",
    "world_seed",
    "dt",
    "world",
    "graph",
    "teacher_map",
    "physics",
    "students.controller",
    "students.base_trust",
)
"""Scenario keys a fork cannot change: they shaped the world, the swarm or the tick before it."""


class ForkError(EdlcError):
    """A fork cannot be made (bad tick, bad change, a parent that does not re-simulate)."""


@dataclass(frozen=True)
class ForkChanges:
    """What a fork changes at its tick.

    Attributes:
        teachers: One spec per teacher of the parent (``=`` keeps it); empty: no change.
        design: The new XBT design as JSON text (``None``: no change).
        overrides: Dotted scenario keys -> values.
        more_episodes: Episodes added after the parent's last.
    """

    teachers: tuple[str, ...] = ()
    design: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    more_episodes: int = 0

    @property
    def empty(self) -> bool:
        """Whether nothing changes (the fork is the parent)."""
        return not (
            any(t != "=" for t in self.teachers)
            or self.design
            or self.overrides
            or self.more_episodes
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (stored in the fork's ``edlc.run`` record)."""
        return {
            "teachers": list(self.teachers),
            "design": self.design,
            "overrides": dict(self.overrides),
            "more_episodes": self.more_episodes,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ForkChanges:
        """Inverse of :meth:`to_dict`."""
        return cls(
            teachers=tuple(str(t) for t in data.get("teachers") or ()),
            design=data.get("design"),
            overrides=dict(data.get("overrides") or {}),
            more_episodes=int(data.get("more_episodes") or 0),
        )


@dataclass(frozen=True)
class ForkResult:
    """What :func:`fork` made."""

    path: Path
    tick: int
    parent: Path
    prefix_messages: int
    checked_messages: int
    messages: int
    changes: ForkChanges

    def describe(self) -> str:
        """One line for ``edlc replay --fork-at``."""
        what = "no change" if self.changes.empty else _describe_changes(self.changes)
        return (
            f"forked {self.parent.name} at tick {self.tick} ({what}) -> {self.path}: "
            f"{self.prefix_messages} messages before the fork ({self.checked_messages} "
            f"re-simulated and checked), {self.messages} in all"
        )


def _describe_changes(c: ForkChanges) -> str:
    parts = []
    if any(t != "=" for t in c.teachers):
        parts.append("teachers " + ",".join(c.teachers))
    if c.design:
        parts.append("a new design")
    parts += [f"{k}={v}" for k, v in c.overrides.items()]
    if c.more_episodes:
        parts.append(f"{c.more_episodes} more episodes")
    return "; ".join(parts)


def _check_changes(config: RunConfig, tick: int, changes: ForkChanges) -> None:
    """Refuse what a fork cannot do, before any work."""
    sc = config.scenario
    if not 0 <= tick < sc.total_ticks:
        raise ForkError(f"fork tick {tick}: the run has ticks 0..{sc.total_ticks - 1}")
    if changes.teachers and len(changes.teachers) != len(config.teachers):
        raise ForkError(
            f"--teacher: give one teacher per teacher of the run ({len(config.teachers)}: "
            f"{', '.join(config.teachers)}; '=' keeps one), not {len(changes.teachers)}"
        )
    for key in changes.overrides:
        if any(key == f or key.startswith(f + ".") for f in FIXED_KEYS):
            raise ForkError(
                f"--set {key}: a fork cannot change {key} (it shaped the run before the fork)"
            )
    if changes.more_episodes < 0:
        raise ForkError(f"more episodes must be >= 0, not {changes.more_episodes}")
    if changes.design and config.trace_xbt:
        raise ForkError("a fork of a run with /xbt/trace cannot change the design")
    if changes.overrides or changes.more_episodes:
        _scenario_after(config, changes)  # validates the values (one ScenarioError line)


def _scenario_after(config: RunConfig, changes: ForkChanges) -> Any:
    sc = config.scenario
    overrides = dict(changes.overrides)
    if changes.more_episodes:
        overrides["episodes"] = sc.episodes + changes.more_episodes
    labels = {k: f"--set {k}={v}" for k, v in changes.overrides.items()}
    from edlc.sim.scenario.model import apply_overrides, validate_data

    data = sc.to_dict()
    apply_overrides(data, overrides, labels)
    return validate_data(data, sc.name, {k: labels.get(k, "fork") for k in overrides})


def _apply(sim: Simulation, changes: ForkChanges, source: TeacherSource | None, rec: Any) -> None:
    """Make the changes in the running simulation (at the fork tick)."""
    config = sim.config
    if changes.overrides or changes.more_episodes:
        sc = _scenario_after(config, changes)
        config = dataclasses.replace(config, scenario=sc)
        for swarm in sim.swarms:
            robots, school = swarm.robots, swarm.school
            robots.locate_p = sc.victims.locate_p
            robots.pickup_reward = sc.victims.pickup_reward
            robots.dropoff_reward = sc.victims.dropoff_reward
            robots.retarget_p = sc.victims.retarget_p
            robots.failure_penalty = sc.failure_penalty
            robots.explore = sc.students.explore
            robots.random_fallback = sc.students.fallback == "random"
            robots.loop_guard = sc.students.loop_guard
            from edlc.teachers.channel import Channel

            school.channel = Channel(sc.channel.noise, sc.channel.bandwidth)
            school.crossover = sc.students.crossover
            school.report_all = sc.students.report_all
    if changes.design:
        from edlc.experiment.parts import _check_design
        from edlc.sim.rescue import leaf_registry
        from edlc.sim.rescue.compiled import rescue_engine
        from edlc.xbt.io import loads

        tree = loads(changes.design, "json", filename="<fork design>")
        config = dataclasses.replace(config, design=tree)
        for swarm in sim.swarms:
            leaves = leaf_registry(go=swarm.world.go_leaves())
            _check_design(config, leaves)
            swarm.ticker = rescue_engine(
                tree.root,
                leaves,
                config.scenario.robots,
                np.random.default_rng([config.scenario.seed, sim.tick, swarm.index]),
                None,
                mode=config.engine,
                world_kind=swarm.world.kind,
                design_name=tree.name,
            )
    sim.config = config
    if any(t != "=" for t in changes.teachers):
        _swap_teachers(sim, changes.teachers, source, rec)


def _swap_teachers(
    sim: Simulation, specs: tuple[str, ...], source: TeacherSource | None, rec: Any
) -> None:
    from edlc.teachers.artifacts import teacher_to_artifact
    from edlc.teachers.factory import build_teacher

    sc = sim.config.scenario
    parts = sim.parts
    old = list(sim.config.teachers)
    new_specs = [o if s == "=" else s for o, s in zip(old, specs, strict=True)]
    episode = sim.tick // sc.ticks + 1
    mid_episode = sim.tick % sc.ticks != 0
    for g, spec in enumerate(specs):
        if spec == "=":
            continue
        teacher = build_teacher(
            spec,
            true_graph=sim.world.graph,  # the world as it is now (an oracle knows the damage)
            teacher_map=parts.teacher_map or sim.world.graph,
            pickup_reward=sc.victims.pickup_reward,
            dropoff_reward=sc.victims.dropoff_reward,
            decision_ids=decision_node_ids(sim.config.tree),
            source=source,
        )
        if mid_episode:  # the others started this episode already
            teacher.begin_episode(episode)
        sim.teachers[g] = teacher
        parts.teachers[g] = teacher
        for swarm in sim.swarms:
            locals_ = np.flatnonzero(swarm.global_teacher[:-1] == g)
            for local in locals_.tolist():
                school = swarm.school
                school.teachers[local] = teacher
                school.current[local] = school.book.add(teacher.plan())
                school.live_epsilon[local] = teacher.epsilon
        if rec is not None:
            data, meta = teacher_to_artifact(teacher)
            rec.rec.add_attachment(f"teachers/{spec}.npz", data, meta["media_type"])
    names = teacher_labels(tuple(new_specs))
    sim.teacher_names[:] = names
    parts.teacher_names[:] = names
    sim.config = dataclasses.replace(sim.config, teachers=tuple(new_specs))


def replay_forks(
    config: RunConfig,
    forks: list[tuple[int, ForkChanges]],
    out: BinaryIO,
    *,
    registry: TeacherSource | None = None,
    extra: Mapping[str, Any] | None = None,
) -> Simulation:
    """Play ``config`` into ``out`` with each fork's changes made at its tick (in tick order)."""
    sim = Simulation(config, registry=registry)
    pending = sorted(forks, key=lambda f: f[0])
    with run_recorder(out, sim, extra=extra) as rec:
        recorder = sim.attach(rec)

        def at_tick(tick: int) -> None:
            while pending and pending[0][0] == tick:
                _, changes = pending.pop(0)
                _apply(sim, changes, registry, recorder)

        sim.play(recorder, None, at_tick=at_tick)
    return sim


def _nearest_snapshot(recorded: Any, at_tick: int, ticks: int) -> tuple[int, bytes] | None:
    """The parent's latest snapshot at or before ``at_tick``: ``(episode, bytes)``."""
    from edlc.experiment.snapshot import SNAPSHOT_PREFIX

    best = None
    for name, attachment in recorded.attachments.items():
        if not name.startswith(SNAPSHOT_PREFIX):
            continue
        try:
            episode = int(name[len(SNAPSHOT_PREFIX) :].split(".")[0])
        except ValueError:
            continue
        # (episode 1's snapshot is the start of the run: nothing to skip)
        late_enough = episode > 1 and (episode - 1) * ticks <= at_tick
        if late_enough and (best is None or episode > best[0]):
            best = (episode, attachment.data)
    return best


def _replay_from_snapshot(
    parent: Path,
    recorded: Any,
    config: RunConfig,
    snapshot: tuple[int, bytes],
    forks: list[tuple[int, ForkChanges]],
    out: BinaryIO,
    *,
    registry: TeacherSource | None,
    extra: Mapping[str, Any],
) -> None:
    """Like :func:`replay_forks`, from a snapshot: the parent's messages before it are copied."""
    from mcap.reader import make_reader

    from edlc.experiment.snapshot import restore
    from edlc.record import schemas as S

    episode, data = snapshot
    sim = Simulation(config, registry=registry)
    first_ns = (episode - 1) * config.scenario.ticks * sim.dt_ns
    classes = {**S.OWN_SCHEMAS, "foxglove.PointCloud": S.PointCloud, "foxglove.Log": S.Log}
    pending = sorted(forks, key=lambda f: f[0])
    with run_recorder(out, sim, extra=extra) as rec:
        with open(parent, "rb") as f:
            reader = make_reader(f)
            for a in reader.iter_attachments():
                if a.log_time < first_ns:
                    rec.add_attachment(a.name, a.data, a.media_type, tick=a.log_time // sim.dt_ns)
            for schema, channel, message in reader.iter_messages(
                ending_before=first_ns, log_time_order=False
            ):
                if message.log_time >= first_ns:
                    continue
                cls = classes.get(schema.name if schema else "")
                if cls is None:
                    raise ForkError(f"{parent}: topic {channel.topic} has no edlc schema")
                rec._emit(channel.topic, cls, message.log_time // sim.dt_ns, message.data)
        rec.flush()
        recorder = sim.recorder(rec)
        start, models = restore(sim, data)
        recorder.recorded_models(models)

        def at_tick(tick: int) -> None:
            while pending and pending[0][0] == tick:
                _, changes = pending.pop(0)
                _apply(sim, changes, registry, recorder)

        sim.play(recorder, None, at_tick=at_tick, start_episode=start)


def fork(
    parent: str | os.PathLike[str],
    at_tick: int,
    out: str | os.PathLike[str],
    changes: ForkChanges | None = None,
    *,
    registry: TeacherSource | None = None,
    progress: Callable[[str], None] | None = None,
) -> ForkResult:
    """Fork the run recorded in ``parent`` at ``at_tick`` into the new run file ``out``.

    Args:
        parent: The recorded run.
        at_tick: The first tick that runs with the changes.
        out: The fork's MCAP file (written as a partial file of its own, renamed when complete;
            refused while another run writes it, as :func:`~edlc.experiment.run` does).
        changes: What changes (default: nothing: the fork is the parent).
        registry: Where ``NAME@VERSION`` teachers of the changes come from (the parent's own
            teachers come from its attachments).
        progress: Told what is being done.

    Raises:
        ForkError: A bad tick or change, or a parent whose prefix does not re-simulate.
        EdlcError: The parent is not a complete edlc run.
    """
    from edlc.experiment.verify import (
        _artifact_registry,
        first_difference,
        iter_messages,
        recorded_config,
    )

    changes = changes or ForkChanges()
    parent = Path(parent)
    recorded, config = recorded_config(parent)
    chain = [
        (int(f["tick"]), ForkChanges.from_dict(f["changes"]))
        for f in recorded.info.extra.get("fork", {}).get("chain", [])
    ]
    if chain and at_tick < max(t for t, _ in chain):
        raise ForkError(
            f"fork tick {at_tick}: {parent.name} is itself a fork at tick "
            f"{max(t for t, _ in chain)}; fork it at or after that tick (or fork its parent)"
        )
    effective = config
    for _, earlier in chain:  # the run as it is after its own forks
        if earlier.overrides or earlier.more_episodes:
            effective = dataclasses.replace(effective, scenario=_scenario_after(effective, earlier))
        if any(t != "=" for t in earlier.teachers):
            specs = [
                o if s == "=" else s
                for o, s in zip(effective.teachers, earlier.teachers, strict=True)
            ]
            effective = dataclasses.replace(effective, teachers=tuple(specs))
    _check_changes(effective, at_tick, changes)
    final, partial = _output_paths(Path(out))
    if final.exists() and final.resolve() == parent.resolve():
        raise ForkError(f"{final}: is the parent; write the fork elsewhere")
    attached = _artifact_registry(recorded)
    source = _Sources(attached, registry)
    sha = hashlib.sha256(parent.read_bytes()).hexdigest()
    lineage = {
        "parent": parent.name,
        "parent_sha256": sha,
        "chain": [{"tick": t, "changes": c.to_dict()} for t, c in chain]
        + [{"tick": at_tick, "changes": changes.to_dict()}],
    }
    if progress:
        progress(f"re-creating {parent.name} to tick {at_tick}, then the fork")
    make_folder(final)
    snapshot = None if chain else _nearest_snapshot(recorded, at_tick, config.scenario.ticks)
    with OutputLock(final), refused_writes(final, "the fork was not written"):
        try:
            with open(partial, "xb") as f:
                forks = [*chain, (at_tick, changes)]
                restored = False
                if snapshot is not None:
                    if progress:
                        progress(f"restoring the snapshot at the start of episode {snapshot[0]}")
                    try:
                        _replay_from_snapshot(
                            parent, recorded, config, snapshot, forks, f,
                            registry=source, extra={"fork": lineage},
                        )  # fmt: skip
                        restored = True
                    except SnapshotError as exc:  # a damaged snapshot: the long way, from tick 0
                        if progress:
                            progress(f"warning: {exc}; re-simulating from tick 0 instead")
                        f.seek(0)
                        f.truncate()
                if not restored:
                    replay_forks(config, forks, f, registry=source, extra={"fork": lineage})
            dt = recorded.info.dt_ns
            end_ns = at_tick * dt
            # what was re-simulated before the fork tick must be the parent's (the part copied from
            # the parent before a restored snapshot is the parent's by construction)
            start_ns = (
                (snapshot[0] - 1) * config.scenario.ticks * dt if restored and snapshot else 0
            )
            difference, checked, _ = first_difference(
                _between(parent, start_ns, end_ns), _between(partial, start_ns, end_ns), dt
            )
            if difference is not None:
                raise ForkError(
                    f"{parent}: does not re-simulate up to the fork tick "
                    f"({difference.describe()}); nothing written"
                )
            messages, prefix = 0, 0
            for _, _, log_time, _ in iter_messages(partial):
                messages += 1
                prefix += log_time < end_ns
            fsync_file(partial)
            os.replace(partial, final)
            fsync_dir(final.parent)
        finally:
            if partial.exists():
                partial.unlink()
    return ForkResult(final, at_tick, parent, prefix, checked, messages, changes)


def _between(path: Path, start_ns: int, end_ns: int) -> bytes:
    """A copy of the file's messages logged in ``[start_ns, end_ns)`` (for the comparison)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    out = io.BytesIO()
    writer = Writer(out)
    writer.start()
    ids: dict[int, int] = {}
    schemas: dict[int, int] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(
            starting_at=start_ns, ending_before=end_ns, log_time_order=False
        ):
            if not start_ns <= message.log_time < end_ns:
                continue
            if channel.id not in ids:
                sid = 0
                if schema is not None:
                    if schema.id not in schemas:
                        schemas[schema.id] = writer.register_schema(
                            schema.name, schema.encoding, schema.data
                        )
                    sid = schemas[schema.id]
                ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, sid
                )
            writer.add_message(
                ids[channel.id], message.log_time, message.data, message.publish_time
            )
    writer.finish()
    return out.getvalue()


class _Sources:
    """Teachers from the parent's attachments first, then from a registry."""

    def __init__(self, attached: TeacherSource | None, registry: TeacherSource | None) -> None:
        self.attached, self.registry = attached, registry

    def load_teacher(self, spec: str) -> Any:
        """The teacher ``spec`` from the first source that has it."""
        errors = []
        for source in (self.attached, self.registry):
            if source is None:
                continue
            try:
                return source.load_teacher(spec)
            except EdlcError as exc:
                errors.append(str(exc))
        raise ForkError(
            f"teacher {spec!r}: " + ("; ".join(errors) or "no registry to load it from")
        )
