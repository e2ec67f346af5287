"""The tick loop of :func:`edlc.experiment.run`: playing a run's episodes and ticks.

Per episode: damage (if due), the schools' and teachers' episode start, then the ticks, then one
summary per teacher. Per tick and swarm, :func:`_step` draws the random numbers, ticks the XBT for
all robots (one call), lets the world move them and tallies the rewards; the recorder
(:class:`~edlc.experiment.recording.RunRecorder`) then writes what the step produced. ``_step`` is
the one function a compiled kernel replaces; the loop around it stays as it is.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from edlc.experiment.config import EpisodeResult, RunConfig, RunResult
from edlc.experiment.parts import Step, Swarm, build_parts
from edlc.experiment.recording import RunRecorder
from edlc.experiment.segments import TickSegments, play_ticks, segments_for
from edlc.experiment.tally import tally_tick
from edlc.sim.rescue.arrays import group_of
from edlc.teachers.base import TeacherSource

if TYPE_CHECKING:
    from pathlib import Path

    from edlc.record import Recorder

__all__ = ["SNAPSHOTS_PER_RUN", "Simulation"]

SNAPSHOTS_PER_RUN = 12
"""A run records a snapshot every ``episodes // 12`` episodes (at least every episode): a fork
restores the nearest one and re-simulates at most that many episodes (a 100-episode paper run:
13 snapshots, every 8 episodes, about 7% of the file)."""


def _deciding(swarm: Swarm) -> np.ndarray:
    """Each robot's deciding teacher (local index, ``-1``: none): the plan of its target group."""
    arrays = swarm.robots.arrays
    return arrays.teacher[np.arange(arrays.node.size), group_of(arrays.target)]


def _step(swarm: Swarm, tick: int) -> Step:
    """One tick of one swarm: begin, XBT, world, tallies."""
    robots = swarm.robots
    robots.begin_tick(tick)
    swarm.ticker.tick(robots)
    reward = robots.arrays.reward  # the real reward (an RL(Q) tree's own reward is shaped)
    swarm.world.after_tick(robots)
    robot, kind, value = robots.events.arrays()
    arrays = robots.arrays
    deciding = tally_tick(
        arrays.teacher, arrays.target, reward, robot, kind, swarm.ep_reward,
        swarm.ep_deliveries, swarm.ep_failures, swarm.tally_scratch,
    )  # fmt: skip
    return Step(reward, deciding, swarm.global_teacher[deciding], robot, kind, value)


class Simulation:
    """A run's world, teachers and swarms, ready to play (see :func:`edlc.experiment.run`).

    Args:
        config: The run.
        registry: Where ``name@version`` teacher specs come from (a registry, or a recording's
            attached teachers).
    """

    segments: bool = True
    """Play in compiled segments where the run can (:mod:`~edlc.experiment.segments`); ``False``
    (on a simulation or the class): always tick by tick (the same results, the same recording)."""

    def __init__(self, config: RunConfig, *, registry: TeacherSource | None = None) -> None:
        self.config = config
        self.dt_ns = config.scenario.dt_ns
        parts = build_parts(config, registry)
        self.parts = parts
        self.world = parts.world
        self.damage_rng = parts.damage_rng
        self.teachers = parts.teachers
        self.teacher_names = parts.teacher_names
        self.node_ids = parts.node_ids
        self.swarms = parts.swarms
        self.worlds = [swarm.world for swarm in self.swarms]
        self.tick = 0
        self.episodes: list[EpisodeResult] = []
        self._segment_parts: list[TickSegments] | None = None
        self._segments_recording = False

    def teacher_versions(self) -> dict[str, str]:
        """Teacher name -> version (``builtin`` for teachers not from the registry)."""
        return {
            name: str(getattr(t, "registry_version", "builtin"))
            for name, t in zip(self.teacher_names, self.teachers, strict=True)
        }

    def recorder(self, rec: Recorder) -> RunRecorder:
        """The recording side of this run, writing to ``rec`` (an open ``Recorder``)."""
        every = max(1, self.config.scenario.episodes // SNAPSHOTS_PER_RUN)
        return RunRecorder(rec, self.config, self.parts, snapshot_every=every)

    def attach(self, rec: Recorder) -> RunRecorder:
        """Write the run's attachments and the initial graph; the recorder to :meth:`play` into."""
        recorder = self.recorder(rec)
        recorder.attach()
        return recorder

    # -- playing --------------------------------------------------------------------------------
    def play(
        self,
        rec: RunRecorder | Recorder | None,
        progress: Callable[[EpisodeResult], None] | None,
        at_tick: Callable[[int], None] | None = None,
        start_episode: int = 1,
    ) -> None:
        """Play every episode.

        Args:
            rec: Where to record: a :class:`RunRecorder` (from :meth:`attach`), an open
                ``Recorder``, or ``None`` to run without recording.
            progress: Called after every episode.
            at_tick: Called with each tick number before the tick runs (at an episode's first
                tick: after the damage due then, before the teachers start the episode). It may
                change the simulation (a fork: :mod:`edlc.experiment.fork`), ``config``
                included: the episode count and the damage schedule are read again after it.
            start_episode: The first episode to play (after a snapshot's restore).
        """
        if rec is not None and not isinstance(rec, RunRecorder):
            rec = self.recorder(rec)
        episode = start_episode - 1
        while episode < self.config.scenario.episodes:
            episode += 1
            sc = self.config.scenario
            first = (episode - 1) * sc.ticks
            if rec is not None:
                rec.snapshot(self, episode)
            for event in sc.damage_after(episode - 1):
                kind = "periodic" if event.every is not None else "catastrophic"
                if episode == 1:
                    kind = "initial"
                report = self.world.apply_damage(event, self.damage_rng, kind)
                for world in self.worlds:
                    world.graph_changed()
                if rec is not None:
                    rec.damage(first, episode, kind, report)
            if at_tick is not None:  # after the damage, before the teachers start the episode
                at_tick(first)
                sc = self.config.scenario
            for swarm in self.swarms:
                swarm.school.begin_episode(episode, swarm.robots)
                swarm.reset_episode()
            if rec is not None:
                rec.teacher_models(first, episode)
            segments = self._segments(rec, at_tick)
            if segments is not None:  # the common path: many ticks a call, no Python between
                play_ticks(segments, first, first + sc.ticks, episode, rec)
                self.tick = first + sc.ticks - 1
            else:
                for tick in range(first, first + sc.ticks):
                    self.tick = tick
                    if at_tick is not None and tick != first:
                        at_tick(tick)
                    for swarm in self.swarms:
                        self._tick(swarm, tick, episode, rec)
            self._end_episode(episode, first + sc.ticks - 1, rec, progress)
        self.tick = self.config.scenario.total_ticks

    def _segments(
        self, rec: RunRecorder | None, at_tick: Callable[[int], None] | None
    ) -> list[TickSegments] | None:
        """The swarms' compiled segments, when this run can play in them (else tick by tick)."""
        if at_tick is not None or not self.segments:
            return None
        recording = rec is not None
        if self._segment_parts is None or self._segments_recording != recording:
            self._segment_parts = segments_for(self.swarms, recording=recording) or []
            self._segments_recording = recording
        return self._segment_parts or None

    def _tick(self, swarm: Swarm, tick: int, episode: int, rec: RunRecorder | None) -> None:
        step = _step(swarm, tick)
        if rec is not None:
            rec.tick(swarm, step, tick, episode)
        elif swarm.tracer is not None:
            swarm.tracer.take()

    def _end_episode(
        self,
        episode: int,
        tick: int,
        rec: RunRecorder | None,
        progress: Callable[[EpisodeResult], None] | None,
    ) -> None:
        reward: dict[str, float] = {}
        epsilon: dict[str, float] = {}
        deliveries: dict[str, int] = {}
        for swarm in self.swarms:
            swarm.school.end_episode()
            following = np.bincount(_deciding(swarm) + 1, minlength=swarm.ep_reward.size)
            trust = swarm.school.mean_trust()
            for local, g in enumerate(swarm.global_teacher[:-1]):
                name, teacher = self.teacher_names[g], self.teachers[g]
                share = float(swarm.ep_reward[local + 1])
                if len(swarm.global_teacher) == 2:  # one teacher: robots without a plan count too
                    share += float(swarm.ep_reward[0])
                reward[name] = share
                epsilon[name] = float(teacher.epsilon)
                deliveries[name] = int(swarm.ep_deliveries[local + 1])
                if rec is not None:
                    update = teacher.last_update
                    rec.episode_summary(
                        tick,
                        episode=episode,
                        teacher=name,
                        reward=share,
                        epsilon=float(teacher.epsilon),
                        model_error=float(teacher.model_error),
                        samples=int(update.n_samples) if update else 0,
                        failures=int(swarm.ep_failures[local + 1]),
                        robots=int(following[local + 1]),
                        deliveries=deliveries[name],
                        trust=float(trust[local]),
                        plans_offered=int(swarm.school.offered[local]),
                        plans_accepted=int(swarm.school.accepted[local]),
                        swarm=swarm.index,
                    )
        result = EpisodeResult(episode, reward, epsilon, deliveries)
        self.episodes.append(result)
        if rec is not None:
            rec.flush()
        if progress is not None:
            progress(result)

    def result(self, path: Path | None, wall: float) -> RunResult:
        """The :class:`~edlc.experiment.RunResult` of the played run."""
        sc = self.config.scenario
        ticks = len(self.episodes) * sc.ticks
        return RunResult(
            path,
            self.config,
            self.episodes,
            ticks,
            ticks * sc.robots * len(self.swarms),
            wall,
            self.teacher_names,
        )
