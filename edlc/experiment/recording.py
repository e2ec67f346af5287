"""Every recorder call of a run, in one place: what the loop hands to MCAP and when.

:class:`RunRecorder` wraps a :class:`~edlc.record.Recorder` for one run. Per run: the attachments
and the initial graph (:meth:`~RunRecorder.attach`). Per damage event: the new graph and the world
event. Per episode: the teachers' models that changed, then one summary per teacher. Per tick and
swarm (:meth:`~RunRecorder.tick`): the swarm state, poses, reward events, messages, samples and
(optionally) the XBT trace - one message per topic, arrays over robots, each array built once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from edlc.codes import MessageKind
from edlc.experiment.config import RunConfig
from edlc.experiment.parts import RunParts, Step, Swarm
from edlc.sim.rescue.samples import Samples
from edlc.teachers.artifacts import teacher_to_artifact

if TYPE_CHECKING:
    from edlc.record import Recorder
    from edlc.sim.graph import NavGraph
    from edlc.sim.worlds.graph import DamageReport

__all__ = ["RunRecorder"]

_PLAN = int(MessageKind.PLAN)  # a plain int: an IntEnum member lookup costs Python calls


class RunRecorder:
    """The recording side of a run.

    Args:
        rec: The open recorder (:class:`edlc.record.Recorder`).
        config: The run.
        parts: The run's parts (world, teachers, names).
    """

    def __init__(
        self,
        rec: Recorder,
        config: RunConfig,
        parts: RunParts,
        snapshot_every: int | None = None,
    ) -> None:
        self.rec = rec
        self.config = config
        self.parts = parts
        self.snapshot_every = snapshot_every
        self._serials: dict[int, NavGraph] = {}
        self._targets: np.ndarray | None = None  # the world's targets that _target_table is of
        self._target_table = np.full(1, -1, np.int32)
        self._robot_addresses: list[str] = []

    def attach(self) -> None:
        """Write the run's attachments (scenario, design, teacher artifacts) and the first graph."""
        rec, config = self.rec, self.config
        rec.add_attachment("scenario.toml", config.scenario.to_toml().encode(), "application/toml")
        rec.add_attachment(
            "xbt/design.json", config.to_dict()["design"].encode(), "application/json"
        )
        for spec, teacher in zip(config.teachers, self.parts.teachers, strict=True):
            data, meta = teacher_to_artifact(teacher)
            rec.add_attachment(f"teachers/{spec}.npz", data, meta["media_type"])
        self.graph(0, 1, "initial")

    def graph(self, tick: int, episode: int, reason: str) -> None:
        """``/world/graph``: the run's graph as it is now."""
        g = self.parts.world.graph
        self.rec.graph(
            tick,
            episode=episode,
            reason=reason,
            node_x=g.coords[:, 0],
            node_y=g.coords[:, 1],
            edge_src=g.src,
            edge_dst=g.indices,
            edge_cost=g.cost,
            home=int(g.home),
            victim_sites=g.sites,
        )

    def damage(self, tick: int, episode: int, kind: str, report: DamageReport) -> None:
        """The damaged graph on ``/world/graph``, then the event on ``/world/events``."""
        self.graph(tick, episode, "damage")
        self.rec.world_event(
            tick,
            episode=episode,
            kind=kind,
            edges_removed=report.edges_removed,
            edges_added=report.edges_added,
            cost_noise=report.cost_noise,
            text=f"{kind} damage after episode {episode - 1}: "
            f"{report.edges_before} -> {report.edges_after} edges",
        )

    def teacher_models(self, tick: int, episode: int) -> None:
        """``/teachers/<name>/model`` for every teacher whose model changed since last time."""
        parts = self.parts
        for i, (name, teacher) in enumerate(zip(parts.teacher_names, parts.teachers, strict=True)):
            model = teacher.model
            if self._serials.get(i) is model:
                continue
            self._serials[i] = model
            self.rec.teacher_model(
                tick,
                episode=episode,
                teacher=name,
                version=str(teacher.plan().serial),
                epsilon=float(teacher.epsilon),
                edge_src=model.src,
                edge_dst=model.indices,
                edge_cost=model.cost,
                model_error=float(teacher.model_error),
            )

    def target_nodes(self, target: np.ndarray) -> np.ndarray:
        """The node of each robot's target (``-1``: none), by one lookup.

        The table is the world's targets and a last entry ``-1``, which target ``-1`` finds.
        """
        targets = self.parts.world.targets
        if self._targets is not targets:
            self._targets = targets
            self._target_table = np.append(targets, -1).astype(np.int32)
        return self._target_table.take(target)

    def tick(self, swarm: Swarm, step: Step, tick: int, episode: int) -> None:
        """Every per-tick topic of one swarm, in the order of the file (its state as it is now)."""
        arrays, world = swarm.robots.arrays, swarm.world
        x, y, heading = world.positions(swarm.robots)
        self.tick_of(
            swarm, step, tick, episode,
            (arrays.node, arrays.target, arrays.carrying, arrays.activity, x, y, heading),
        )  # fmt: skip

    def tick_of(
        self, swarm: Swarm, step: Step, tick: int, episode: int, state: tuple[Any, ...]
    ) -> None:
        """:meth:`tick` of a swarm whose state at the tick is given.

        Args:
            swarm: The swarm (its school's messages and hand-ins of the tick; its tracer).
            step: What its step produced.
            tick: The tick.
            episode: The episode.
            state: ``(node, target, carrying, activity, x, y, heading)`` after the tick.
        """
        rec, s = self.rec, swarm.index
        node, target, carrying, activity, x, y, heading = state
        continuous = swarm.world is not self.parts.world
        scenario = self.config.scenario
        if tick % scenario.state_every == 0:
            rec.swarm_state(
                tick,
                episode=episode,
                node=node,
                target=self.target_nodes(target),
                carrying=carrying,
                teacher=step.teacher,
                reward=step.reward,
                activity=activity,
                swarm=s,
                x=x if continuous else None,
                y=y if continuous else None,
                heading=heading,
            )
        if tick % scenario.poses_every == 0:
            rec.poses(tick, x, y, swarm=s)
        if step.robot.size:
            rec.rewards(
                tick, episode=episode, robot=step.robot, kind=step.kind, value=step.value, swarm=s
            )
        self.tick_learning(swarm, tick, episode)
        if swarm.tracer is not None:
            node_id, agent, status, value = swarm.tracer.take()
            rec.xbt_trace(
                tick,
                episode=episode,
                node_ids=self.parts.node_ids,
                node=node_id,
                agent=agent,
                status=status,
                reward=value,
                swarm=s,
            )

    def tick_learning(self, swarm: Swarm, tick: int, episode: int) -> None:
        """The tick's ``/messages`` and ``/samples`` of one swarm (its school's, if any)."""
        if len(swarm.school.messages):
            self._messages(swarm, tick, episode)
        if swarm.school.handed:
            self._samples(swarm, tick, episode)

    def can_batch(self) -> bool:
        """Whether many ticks may be written at once (:meth:`Recorder.emit_batch`).

        Into a plain :class:`~edlc.record.Recorder`, or a subclass that says its batch methods
        do what its per-tick ones do (``batch_writes``: a sweep's tap, which keeps some of
        what it writes); another subclass may see messages only in its per-tick methods.
        """
        from edlc.record import Recorder

        return type(self.rec) is Recorder or bool(getattr(type(self.rec), "batch_writes", False))

    def _robot_address(self, robot: int) -> str:
        """``robot/<r>`` (made once per robot number)."""
        addresses = self._robot_addresses
        while len(addresses) <= robot:
            addresses.append(f"robot/{len(addresses)}")
        return addresses[robot]

    def _messages(self, swarm: Swarm, tick: int, episode: int) -> None:
        log = swarm.school.messages
        names, to_global = self.parts.teacher_names, swarm.global_teacher
        sender: list[str] = []
        receiver: list[str] = []
        for kind, r, t in zip(log.kind, log.robot, log.teacher, strict=True):
            robot, teacher = self._robot_address(r), f"teacher/{names[to_global[t]]}"
            sender.append(teacher if kind == _PLAN else robot)
            receiver.append(robot if kind == _PLAN else teacher)
        self.rec.messages(
            tick,
            episode=episode,
            kind=np.array(log.kind, np.int32),
            sender=sender,
            receiver=receiver,
            entries=log.entries,
            corrupted=log.corrupted,
            dropped=log.dropped,
            expected_reward=log.expected_reward,
            epsilon=log.epsilon,
            samples=log.samples,
            accepted=log.accepted,
            node=log.node,
            swarm=swarm.index,
        )

    def _samples(self, swarm: Swarm, tick: int, episode: int) -> None:
        # One message per teacher and tick, whatever the engine (the reference one hands samples
        # in robot by robot).
        handed: dict[int, list[Samples]] = {}
        for t, part in swarm.school.handed:
            handed.setdefault(t, []).append(part)
        names = self.parts.teacher_names
        for t in sorted(handed):
            parts = handed[t]
            batch = parts[0] if len(parts) == 1 else Samples.concat(parts)
            self.rec.samples(
                tick,
                episode=episode,
                teacher=names[swarm.global_teacher[t]],
                robot=batch.robot,
                sample_tick=batch.tick,
                src=batch.src,
                dst=batch.dst,
                cost=batch.cost,
                failed=batch.failed,
                swarm=swarm.index,
            )

    def snapshot(self, sim: Any, episode: int) -> None:
        """``snapshots/episode-NNNNN.npz.zst`` at the start of every ``snapshot_every``-th episode.

        Taken before the episode's damage, for forks (:mod:`edlc.experiment.snapshot`).
        """
        from edlc.experiment.snapshot import can_snapshot, capture_npz, compress, snapshot_name

        every = self.snapshot_every
        if not every or (episode - 1) % every or not can_snapshot(sim):
            return
        recorded = self.models_recorded()
        first = (episode - 1) * sim.config.scenario.ticks
        npz = capture_npz(sim, episode, recorded)  # now: the state changes as the run goes on
        self.rec.add_attachment_later(
            snapshot_name(episode), lambda: compress(npz), "application/zstd", tick=first
        )

    def models_recorded(self) -> list[bool]:
        """Per teacher: whether its current model is the one last recorded (a snapshot's flags)."""
        return [self._serials.get(i) is t.model for i, t in enumerate(self.parts.teachers)]

    def recorded_models(self, flags: list[bool]) -> None:
        """After a restore: the teacher models the run had recorded (not written again)."""
        for i, (flag, teacher) in enumerate(zip(flags, self.parts.teachers, strict=True)):
            if flag:
                self._serials[i] = teacher.model

    def episode_summary(self, tick: int, **fields: Any) -> None:
        """``/episodes``: one teacher's figures of the episode (``Recorder.episode_summary``)."""
        self.rec.episode_summary(tick, **fields)

    def flush(self) -> None:
        """Flush the recording (at the end of every episode: crash safety)."""
        self.rec.flush()
