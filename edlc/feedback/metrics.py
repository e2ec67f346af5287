"""Per-run metrics from a recorded run: :func:`run_metrics` -> :class:`RunMetrics`.

Everything is computed from the recorded frames (``/episodes``, ``/swarm/state``, ``/samples``,
``/world/events``, ``/world/graph``, ``/teachers/<name>/model``, ``/xbt/trace``); nothing is
re-simulated. The definitions of damage, recovery and wrong edges are those of
:mod:`edlc.feedback.measures`. Teachers are keyed by their recorded name (``dp``, ``dp#2``);
swarms by their index. Other commands (``edlc cycle``, sweeps) use :attr:`RunMetrics.summary`
or :meth:`RunMetrics.reward_mean` to compare runs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from edlc.feedback.frames import (
    ReportError,
    edge_frames,
    episode_frame,
    recovery_frame,
    swarm_frame,
    swarm_labels,
    topic_frames,
    trust_frame,
)
from edlc.feedback.measures import damage_events, xbt_failures
from edlc.feedback.summary import build_summary, metrics_long, summary_table

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.record.reader import Run

__all__ = [
    "METRIC_SCHEMAS",
    "ReportError",
    "RunMetrics",
    "load_run",
    "metrics_long",
    "run_metrics",
    "summary_table",
]

METRIC_SCHEMAS = (
    "edlc.EpisodeSummary",
    "edlc.SwarmState",
    "edlc.SampleBatch",
    "edlc.TeacherModel",
    "edlc.GraphSnapshot",
    "edlc.WorldEvent",
    "edlc.XbtTrace",
)
"""Schemas of the topics the metrics are computed from (the others are not read)."""


@dataclass
class RunMetrics:
    """The metrics of one recorded run.

    Attributes:
        name: Short name of the run (the file stem).
        path: The run file (``None`` for a run object without a path).
        config: The recorded run configuration (``scenario``, ``teachers``, ``mix``, ...).
        teachers: Teacher names in recorded order.
        damage: The damage events (``damage, after_episode, episode, tick, kind, ...``).
        episodes: One row per swarm, teacher and episode: ``reward`` (the teacher's share of
            its swarm's reward), ``epsilon``, ``model_error``, ``samples``, ``failures``,
            ``samples_handed``, ``failed_samples``, ``robots``, ``deliveries``, ``trust``,
            ``plans_offered``, ``plans_accepted``, ``acceptance_rate``, ``accepted_share``.
        swarm_episodes: One row per swarm and episode: the swarm's total ``reward`` (all robots:
            the paper's metric), ``deliveries``, ``failures``.
        recovery: One row per reward series and damage event (``scope`` ``teacher``, or
            ``swarm`` for the total of a swarm with several teachers): ``pre_level``,
            ``threshold``, ``first_after``, ``worst_after``, ``recovered_episode``,
            ``episodes_to_recover``.
        trust: One row per swarm and teacher: trust first/last/mean/min, plans offered and
            accepted, ``acceptance_rate``, ``accepted_share`` (of the swarm's accepted plans),
            ``follow_share`` (of the swarm's robot-ticks following that teacher's plan).
        edges_wrong: The edges each teacher's last recorded model gets wrong against the last
            real graph (``teacher, model_tick, src, dst, kind, true_cost, model_cost, error,
            abs_error``).
        xbt_failures: Visits and FAILED results per swarm and XBT node id (empty when the run
            was not traced).
        summary: JSON-ready dict: ``run``, ``path``, ``scenario``, ``episodes``,
            ``damage_after``, ``traced``, ``teachers`` (name -> figures) and ``swarms``
            (index as a string -> figures); non-finite values (e.g. an infinite model error)
            are ``None``. The figures: ``reward_mean``, ``reward_first``,
            ``reward_last``, ``reward_best``, ``reward_worst``, ``recovery_episodes`` (one entry
            per damage event, ``None`` if never), ``deliveries_total``, ``failures_total``, and
            for teachers also samples, epsilon, model error, trust, acceptance and edge errors.
        traced: The run has an XBT trace.
        warnings: What the reader reported (e.g. an incomplete file).
    """

    name: str
    path: Path | None
    config: dict[str, Any]
    teachers: list[str]
    damage: pd.DataFrame
    episodes: pd.DataFrame
    swarm_episodes: pd.DataFrame
    recovery: pd.DataFrame
    trust: pd.DataFrame
    edges_wrong: pd.DataFrame
    xbt_failures: pd.DataFrame
    summary: dict[str, Any]
    traced: bool = False
    warnings: list[str] = field(default_factory=list)

    def tables(self) -> dict[str, pd.DataFrame]:
        """The frames by name (the report's CSV/Parquet file names)."""
        return {
            "episodes": self.episodes,
            "swarm_episodes": self.swarm_episodes,
            "recovery": self.recovery,
            "trust": self.trust,
            "damage": self.damage,
            "edges_wrong": self.edges_wrong,
            "xbt_failures": self.xbt_failures,
        }

    def reward_series(self, teacher: str | None = None, swarm: int | None = None) -> pd.Series:
        """Reward per episode (indexed by episode) of a teacher, or of a swarm's total.

        Args:
            teacher: A teacher name; ``None``: a swarm total.
            swarm: The swarm for a total (default 0).

        Raises:
            KeyError: No such teacher.
        """
        if teacher is None:
            f = self.swarm_episodes[self.swarm_episodes["swarm"] == (swarm or 0)]
        else:
            if teacher not in self.teachers:
                raise KeyError(
                    f"no teacher {teacher!r} in run {self.name} "
                    f"(teachers: {', '.join(self.teachers)})"
                )
            f = self.episodes[self.episodes["teacher"] == teacher]
        return f.set_index("episode")["reward"].sort_index()

    def reward_mean(
        self,
        teacher: str | None = None,
        first: int | None = None,
        last: int | None = None,
        swarm: int | None = None,
    ) -> float:
        """Mean reward over episodes ``first..last`` (inclusive; ``None``: open end).

        Args:
            teacher: A teacher name; ``None``: the total of ``swarm``.
            first: First episode of the window.
            last: Last episode of the window.
            swarm: The swarm for a total (default 0).

        Returns:
            The mean, NaN when the window holds no episode.
        """
        r = self.reward_series(teacher, swarm)
        idx = r.index.to_numpy()
        keep = np.ones(len(r), bool)
        if first is not None:
            keep &= idx >= first
        if last is not None:
            keep &= idx <= last
        return float(r[keep].mean()) if keep.any() else float("nan")


def load_run(path: str | os.PathLike[str], *, warn: bool = True) -> Run:
    """Read only the topics the metrics need (:data:`METRIC_SCHEMAS`) of a run file.

    Raises:
        NotMcapError: Not an MCAP file.
        OSError: The file cannot be read.
    """
    from edlc.record import read_run

    probe = read_run(path, topics=(), warn=False)
    topics = [t for t, info in probe.topics.items() if info.schema in METRIC_SCHEMAS]
    return read_run(path, topics=topics, warn=warn)


def run_metrics(
    path_or_run: str | os.PathLike[str] | Run, *, name: str | None = None, warn: bool = True
) -> RunMetrics:
    """Compute the metrics of a recorded run.

    Args:
        path_or_run: A run file (only the needed topics are read), or a
            :class:`~edlc.record.Run` already read (it must contain those topics).
        name: Name of the run in reports (default: the file stem).
        warn: Issue the reader's warning for an incomplete file (the text is also in
            :attr:`RunMetrics.warnings`).

    Returns:
        The :class:`RunMetrics`.

    Raises:
        ReportError: The run has no ``/episodes`` topic or no episode in it.
        NotMcapError: The file is not an MCAP file.
        OSError: The file cannot be read.
    """
    run = (
        load_run(path_or_run, warn=warn)
        if isinstance(path_or_run, str | os.PathLike)
        else path_or_run
    )
    path = Path(run.path) if run.path else None
    config = dict(run.info.config)
    ep, teachers = episode_frame(run, config)
    labels = swarm_labels(ep, teachers)
    swarms, follow = swarm_frame(run, ep, labels, teachers)
    events = topic_frames(run, "edlc.WorldEvent")
    damage = damage_events(events, config.get("scenario"))
    if events is None:  # from the schedule: only what can have happened before the last episode
        damage = damage[damage["after_episode"] < int(ep["episode"].max())].reset_index(drop=True)
    edges, edge = edge_frames(run, teachers)
    trace = topic_frames(run, "edlc.XbtTrace")
    traced = trace is not None and len(trace) > 0
    xbt = (
        xbt_failures(trace, by=("swarm",))
        if traced
        else xbt_failures(pd.DataFrame(), by=("swarm",))
    )
    if traced:
        xbt.insert(1, "teachers", xbt["swarm"].map(lambda s: "+".join(labels.get(int(s), []))))
    m = RunMetrics(
        name=name or (path.stem if path else "run"),
        path=path,
        config=config,
        teachers=[t for t in teachers if t in set(ep["teacher"])],
        damage=damage,
        episodes=ep,
        swarm_episodes=swarms,
        recovery=recovery_frame(ep, swarms, labels, damage),
        trust=trust_frame(ep, follow, teachers),
        edges_wrong=edges,
        xbt_failures=xbt,
        summary={},
        traced=traced,
        warnings=list(run.warnings),
    )
    m.summary = build_summary(m, edge)
    return m
