"""Offline retraining: rebuild a teacher's model from the samples recorded in runs.

Every sample a student handed to a teacher is on the run's ``/samples`` topic, with the tick and
episode of the hand-in. Online, a DP teacher folds the samples handed in during episode ``e`` at
the start of episode ``e + 1`` (:meth:`~edlc.teachers.dp.DPTeacher.begin_episode`). Retraining
replays exactly that: for each run in the order given, the update at the start of its first
episode (nothing handed in yet), then for each episode in order the samples of that episode (in
recorded order, possibly none) are handed to the teacher and folded with the same update rules
(running-mean costs, discovered edges added, failed edges deleted, the epsilon schedule, which
squares epsilon after an episode without samples); the samples of the last episode, which the run
never folded, are folded at the end. Retraining the teacher a run started with on that run's
samples therefore reproduces the run's final model and epsilon and goes one step further.

The starting point (the *parent*) is a registry version (``--from``), else the registry version
the run used, else the teacher as the first run started it (rebuilt from the attached artifact).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from edlc.errors import EdlcError
from edlc.record import file_sha256 as _sha256
from edlc.teachers.artifacts import teacher_from_artifact, teacher_to_artifact
from edlc.teachers.attached import AttachedTeachers

if TYPE_CHECKING:
    from edlc.record.reader import Run
    from edlc.sim.graph import NavGraph
    from edlc.sim.rescue.samples import Samples
    from edlc.teachers.base import Teacher

__all__ = ["RetrainError", "RetrainResult", "TrainingRun", "retrain"]


class RetrainError(EdlcError):
    """Retraining cannot proceed (no samples for the teacher, a teacher that does not learn...)."""


@dataclass(frozen=True)
class TrainingRun:
    """One run used for training: path, content digest and the tick range of its samples.

    ``tick_range`` is ``(first, last)``, both inclusive as in the registry's ``RunRef``: from the
    first sample's tick to the last hand-in.
    """

    path: str
    sha256: str
    tick_range: tuple[int, int]
    samples: int

    def to_dict(self) -> dict[str, Any]:
        """The lineage entry stored in the registry manifest."""
        return {"path": self.path, "sha256": self.sha256, "tick_range": list(self.tick_range)}


@dataclass
class RetrainResult:
    """The retrained teacher and what changed."""

    teacher: Teacher
    parent: Teacher
    parent_version: str | None
    runs: list[TrainingRun]
    samples: int
    episodes_folded: int
    changes: dict[str, Any] = field(default_factory=dict)
    evaluation: dict[str, Any] = field(default_factory=dict)


def _copy(teacher: Teacher) -> Teacher:
    return teacher_from_artifact(teacher_to_artifact(teacher)[0])


def _parent_from_run(run: Run, name: str) -> tuple[Teacher, str | None]:
    """The teacher ``name`` as the run started it, and its registry version if it had one."""
    specs = list(run.info.config.get("teachers", []))
    attached = AttachedTeachers(run.attachments)
    for spec in specs:
        if spec in attached.specs():
            teacher = attached.load_teacher(spec)
            if teacher.name == name:
                version = run.info.teacher_versions.get(name)
                return teacher, (version if version and version != "builtin" else None)
    known = ", ".join(specs) or "none"
    raise RetrainError(f"{run.path}: no teacher named {name!r} in the run (teachers: {known})")


def _changes(parent: Teacher, new: Teacher) -> dict[str, Any]:
    old_model, new_model = parent.model, new.model
    old_keys, new_keys = old_model.keys, new_model.keys
    common, ia, ib = np.intersect1d(old_keys, new_keys, assume_unique=True, return_indices=True)
    diff = np.abs(old_model.cost[ia] - new_model.cost[ib]) if common.size else np.zeros(0)
    return {
        "edges_before": int(old_model.n_edges),
        "edges_after": int(new_model.n_edges),
        "edges_added": int(np.setdiff1d(new_keys, old_keys, assume_unique=True).size),
        "edges_removed": int(np.setdiff1d(old_keys, new_keys, assume_unique=True).size),
        "mean_cost_change": float(diff.mean()) if diff.size else 0.0,
        "expected_reward_before": float(parent.plan().expected_reward),
        "expected_reward_after": float(new.plan().expected_reward),
        "epsilon_before": float(parent.epsilon),
        "epsilon_after": float(new.epsilon),
    }


def _evaluation(
    parent: Teacher, new: Teacher, samples: Samples, world: NavGraph | None
) -> dict[str, Any]:
    from edlc.teachers.dp import prediction_error

    moves = samples.select(~samples.failed)
    out: dict[str, Any] = {
        "samples": len(samples),
        "moves": len(moves),
        "prediction_error_before": float(prediction_error(parent.model, moves)),
        "prediction_error_after": float(prediction_error(new.model, moves)),
    }
    if len(moves):
        for label, model in (("before", parent.model), ("after", new.model)):
            predicted = model.edge_cost(moves.src, moves.dst)
            known = np.isfinite(predicted)
            err = np.abs(predicted[known] - moves.cost[known])
            out[f"cost_mae_{label}"] = float(err.mean()) if err.size else float("nan")
            out[f"unknown_moves_{label}"] = int((~known).sum())
    if world is not None:
        for label, model in (("before", parent.model), ("after", new.model)):
            out[f"wrong_edges_{label}"] = int(
                np.setxor1d(model.keys, world.keys, assume_unique=True).size
            )
    return out


def _episodes(run: Run) -> int:
    """The last episode a run completed (its last ``/episodes`` summary; 0 without any)."""
    if "/episodes" not in run.topics or not run.topics["/episodes"].count:
        return 0
    return int(run.frame("/episodes")["episode"].max())


def _true_world_at_end(run: Run) -> NavGraph | None:
    """The real graph at the end of a run (its last ``/world/graph`` snapshot)."""
    from edlc.sim.graph import NavGraph

    msgs = run.messages("/world/graph")
    if not msgs:
        return None
    last = msgs[-1]
    coords = np.column_stack([np.asarray(last.node_x), np.asarray(last.node_y)])
    return NavGraph.from_edges(
        np.asarray(last.edge_src),
        np.asarray(last.edge_dst),
        np.asarray(last.edge_cost),
        coords,
        home=int(last.home),
        sites=np.asarray(last.victim_sites),
    )


def retrain(
    paths: list[str | Path],
    teacher: str,
    *,
    parent: Teacher | None = None,
    parent_version: str | None = None,
) -> RetrainResult:
    """Retrain teacher ``teacher`` from the samples recorded in ``paths``.

    Args:
        paths: Recorded runs, folded in this order.
        teacher: The teacher's name in the runs (``/samples`` ``teacher`` column).
        parent: The teacher to start from (default: as the first run started it).
        parent_version: The parent's registry version (for lineage), if it has one.

    Raises:
        RetrainError: No runs, no samples for the teacher, or a teacher that does not learn.
    """
    from edlc.record import read_run
    from edlc.sim.rescue.samples import Samples

    if not paths:
        raise RetrainError("no runs given to retrain from")
    runs = [
        read_run(p, topics=["/samples", "/world/graph", "/episodes"], warn=False) for p in paths
    ]
    if parent is None:
        parent, parent_version = _parent_from_run(runs[0], teacher)
    if parent.state_dict().get("kind") in ("oracle", "braggart"):
        raise RetrainError(f"teacher {teacher!r} ({parent.state_dict()['kind']}) does not learn")
    new = _copy(parent)
    training: list[TrainingRun] = []
    batches: list[Samples] = []
    folded = 0
    for path, run in zip(paths, runs, strict=True):
        if "/samples" not in run.topics:
            frame = None
        else:
            frame = run.frame("/samples")
            frame = frame[frame["teacher"] == teacher]
        if frame is None or frame.empty:
            training.append(TrainingRun(str(path), _sha256(Path(path)), (0, 0), 0))
            by_episode: dict[int, Any] = {}
        else:
            training.append(
                TrainingRun(
                    str(path),
                    _sha256(Path(path)),
                    (int(frame["sample_tick"].min()), int(frame["tick"].max())),
                    len(frame),
                )
            )
            by_episode = {int(e): g for e, g in frame.groupby("episode", sort=True)}
        if not by_episode:
            continue
        # As online: an update at the start of episode 1 (nothing handed in yet), then at the
        # start of each next episode the samples of the one before (an empty one squares epsilon).
        new.begin_episode(1)
        for episode in range(1, max(_episodes(run), *by_episode) + 1):
            group = by_episode.get(episode)
            if group is not None:
                batch = Samples.build(
                    group["src"].to_numpy(),
                    group["dst"].to_numpy(),
                    group["cost"].to_numpy(),
                    group["failed"].to_numpy(),
                    group["robot"].to_numpy(),
                    group["sample_tick"].to_numpy(),
                )
                batches.append(batch)
                new.learn(batch)
            new.begin_episode(episode + 1)
            folded += 1
    total = sum(len(b) for b in batches)
    if total == 0:
        raise RetrainError(f"no samples for teacher {teacher!r} in {', '.join(map(str, paths))}")
    all_samples = Samples.concat(batches)
    world = _true_world_at_end(runs[-1])
    return RetrainResult(
        teacher=new,
        parent=parent,
        parent_version=parent_version,
        runs=training,
        samples=total,
        episodes_folded=folded,
        changes=_changes(parent, new),
        evaluation=_evaluation(parent, new, all_samples, world),
    )
