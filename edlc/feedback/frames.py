"""The frames of :class:`~edlc.feedback.metrics.RunMetrics`, built from a run's topics.

One builder per frame (episodes, swarm totals, trust, wrong edges, recovery); each reads what it
needs through :func:`topic_frames` (all topics of a schema, concatenated).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from edlc.errors import EdlcError
from edlc.feedback.measures import edge_stats, edges_wrong, recovery_rows

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.record.reader import Run

__all__ = [
    "ReportError",
    "edge_frames",
    "episode_frame",
    "recovery_frame",
    "swarm_frame",
    "swarm_labels",
    "topic_frames",
    "trust_frame",
]

_EPISODE_INTS = (
    "episode",
    "tick",
    "swarm",
    "samples",
    "failures",
    "robots",
    "deliveries",
    "plans_offered",
    "plans_accepted",
)


class ReportError(EdlcError):
    """A file cannot be analysed (e.g. it has no ``/episodes`` topic: not an edlc run)."""


def topic_frames(run: Run, schema: str, table: str | None = None) -> pd.DataFrame | None:
    """All topics of ``schema`` concatenated (``None`` when the run has no such topic)."""
    topics = run.topics_with_schema(schema)
    if not topics:
        return None
    frames = [run.frame(t, table) for t in topics]
    return frames[0] if len(frames) == 1 else pd.concat(frames, ignore_index=True)


def _teacher_order(config: dict[str, Any], episodes: pd.DataFrame) -> list[str]:
    seen = list(dict.fromkeys(str(t) for t in episodes["teacher"]))
    specs = config.get("teachers") or []
    labels: list[str] = []
    for spec in specs:  # the labels edlc.experiment.teacher_labels gives (dp, dp#2, ...)
        label, n = str(spec), 2
        while label in labels:
            label, n = f"{spec}#{n}", n + 1
        labels.append(label)
    if set(seen) <= set(labels):
        return labels
    return seen


def episode_frame(run: Run, config: dict[str, Any]) -> tuple[pd.DataFrame, list[str]]:
    """The episodes frame (``/episodes`` + failure samples from ``/samples``) and teacher order.

    Raises:
        ReportError: The run has no ``/episodes`` topic.
    """
    ep = topic_frames(run, "edlc.EpisodeSummary")
    if ep is None or ep.empty:
        if not run.complete:
            raise ReportError(
                f"{run.path}: no complete episode could be read (the file is "
                "incomplete: it was cut off before the first episode ended)"
            )
        if ep is None:
            raise ReportError(f"{run.path}: no /episodes topic (not an edlc run recording?)")
        raise ReportError(f"{run.path}: the /episodes topic has no message (no episode ended)")
    ep = ep.astype({c: "int64" for c in _EPISODE_INTS if c in ep.columns})
    ep["teacher"] = ep["teacher"].astype(str)
    teachers = _teacher_order(config, ep)
    rank = {t: i for i, t in enumerate(teachers)}
    ep = ep.assign(_rank=ep["teacher"].map(rank)).sort_values(["swarm", "_rank", "episode"])
    ep = ep.drop(columns="_rank").reset_index(drop=True)
    samples = topic_frames(run, "edlc.SampleBatch")
    keys = ["swarm", "teacher", "episode"]
    if samples is not None and len(samples):
        s = pd.DataFrame(
            {
                "swarm": samples["swarm"].astype("int64"),
                "teacher": samples["teacher"].astype(str),
                "episode": samples["episode"].astype("int64"),
                "failed": samples["failed"].astype("int64"),
            }
        )
        agg = (
            s.groupby(keys)
            .agg(samples_handed=("failed", "size"), failed_samples=("failed", "sum"))
            .reset_index()
        )
        ep = ep.merge(agg, on=keys, how="left")
    else:
        ep["samples_handed"], ep["failed_samples"] = 0, 0
    ep[["samples_handed", "failed_samples"]] = (
        ep[["samples_handed", "failed_samples"]].fillna(0).astype("int64")
    )
    offered = ep["plans_offered"].where(ep["plans_offered"] > 0)
    ep["acceptance_rate"] = ep["plans_accepted"] / offered
    total = ep.groupby(["swarm", "episode"])["plans_accepted"].transform("sum")
    ep["accepted_share"] = ep["plans_accepted"] / total.where(total > 0)
    cols = [
        "swarm",
        "teacher",
        "episode",
        "tick",
        "reward",
        "epsilon",
        "model_error",
        "samples",
        "samples_handed",
        "failed_samples",
        "failures",
        "robots",
        "deliveries",
        "trust",
        "plans_offered",
        "plans_accepted",
        "acceptance_rate",
        "accepted_share",
    ]
    return ep[cols], teachers


def swarm_labels(ep: pd.DataFrame, teachers: list[str]) -> dict[int, list[str]]:
    """Swarm index -> the names of its teachers (in teacher order)."""
    out: dict[int, list[str]] = {}
    for swarm, names in ep.groupby("swarm")["teacher"]:
        present = set(names)
        out[int(swarm)] = [t for t in teachers if t in present]
    return out


def swarm_frame(
    run: Run, ep: pd.DataFrame, labels: dict[int, list[str]], teachers: list[str]
) -> tuple[pd.DataFrame, dict[tuple[int, str], float]]:
    """Swarm totals per episode and the share of robot-ticks following each teacher."""
    per = ep.groupby(["swarm", "episode"])[["deliveries", "failures"]].sum().reset_index()
    state = topic_frames(run, "edlc.SwarmState")
    follow: dict[tuple[int, str], float] = {}
    if state is not None and len(state):
        s = pd.DataFrame(
            {
                "swarm": state["swarm"].astype("int64"),
                "episode": state["episode"].astype("int64"),
                "reward": state["reward"].astype("float64"),
            }
        )
        totals = s.groupby(["swarm", "episode"])["reward"].sum().reset_index()
        per = totals.merge(per, on=["swarm", "episode"], how="outer")
        who = state["teacher"].to_numpy(np.int64)
        for swarm in np.unique(s["swarm"].to_numpy()):
            mine = who[s["swarm"].to_numpy() == swarm]
            counts = np.bincount(mine + 1, minlength=len(teachers) + 1)
            for g, name in enumerate(teachers):
                if name in labels.get(int(swarm), ()):
                    follow[(int(swarm), name)] = float(counts[g + 1] / max(mine.size, 1))
    else:  # no states recorded: the teachers' shares are all there is
        totals = ep.groupby(["swarm", "episode"])["reward"].sum().reset_index()
        per = totals.merge(per, on=["swarm", "episode"], how="outer")
    per = per.fillna({"deliveries": 0, "failures": 0})
    per = per.astype(
        {"swarm": "int64", "episode": "int64", "deliveries": "int64", "failures": "int64"}
    )
    per.insert(1, "teachers", per["swarm"].map(lambda s: "+".join(labels.get(int(s), []))))
    per = per.sort_values(["swarm", "episode"]).reset_index(drop=True)
    return per[["swarm", "teachers", "episode", "reward", "deliveries", "failures"]], follow


def trust_frame(
    ep: pd.DataFrame, follow: dict[tuple[int, str], float], teachers: list[str]
) -> pd.DataFrame:
    """Per swarm and teacher: trust, plans offered/accepted and their shares, follow share."""
    rows = []
    for (swarm, teacher), f in ep.groupby(["swarm", "teacher"], sort=False):
        f = f.sort_values("episode")
        offered, accepted = int(f["plans_offered"].sum()), int(f["plans_accepted"].sum())
        swarm_accepted = int(ep.loc[ep["swarm"] == swarm, "plans_accepted"].sum())
        rows.append(
            {
                "swarm": int(swarm),
                "teacher": teacher,
                "trust_first": float(f["trust"].iloc[0]),
                "trust_last": float(f["trust"].iloc[-1]),
                "trust_mean": float(f["trust"].mean()),
                "trust_min": float(f["trust"].min()),
                "plans_offered": offered,
                "plans_accepted": accepted,
                "acceptance_rate": accepted / offered if offered else float("nan"),
                "accepted_share": accepted / swarm_accepted if swarm_accepted else float("nan"),
                "follow_share": follow.get((int(swarm), teacher), float("nan")),
            }
        )
    cols = [
        "swarm",
        "teacher",
        "trust_first",
        "trust_last",
        "trust_mean",
        "trust_min",
        "plans_offered",
        "plans_accepted",
        "acceptance_rate",
        "accepted_share",
        "follow_share",
    ]
    return pd.DataFrame(rows, columns=cols)


def edge_frames(run: Run, teachers: list[str]) -> tuple[pd.DataFrame, dict[str, dict[str, Any]]]:
    """The wrong edges of each teacher's last model vs the last graph, and stats per teacher."""
    graph = topic_frames(run, "edlc.GraphSnapshot")
    models = topic_frames(run, "edlc.TeacherModel")
    cols = [
        "teacher",
        "model_tick",
        "model_episode",
        "src",
        "dst",
        "kind",
        "true_cost",
        "model_cost",
        "error",
        "abs_error",
    ]
    if graph is None or models is None or graph.empty or models.empty:
        return pd.DataFrame(columns=cols), {}
    truth = graph[graph["tick"] == graph["tick"].max()]
    parts, stats = [], {}
    names = models["teacher"].astype(str)
    present = set(names.unique())  # once: a set of every model row per teacher took 0.66 s
    for name in [t for t in teachers if t in present] + sorted(present - set(teachers)):
        m = models[names == name]
        m = m[m["tick"] == m["tick"].max()]
        wrong = edges_wrong(m, truth)
        tick, episode = int(m["tick"].iloc[0]), int(m["episode"].iloc[0])
        wrong.insert(0, "model_episode", episode)
        wrong.insert(0, "model_tick", tick)
        wrong.insert(0, "teacher", name)
        parts.append(wrong)
        stats[name] = {"model_episode": episode, **edge_stats(m, truth)}
    return pd.concat(parts, ignore_index=True)[cols], stats


def recovery_frame(
    ep: pd.DataFrame, swarms: pd.DataFrame, labels: dict[int, list[str]], damage: pd.DataFrame
) -> pd.DataFrame:
    """Recovery per teacher series (and per mixed swarm total) and damage event."""
    series = [
        ({"scope": "teacher", "swarm": int(s), "teacher": t}, f.set_index("episode")["reward"])
        for (s, t), f in ep.groupby(["swarm", "teacher"], sort=False)
    ]
    series += [
        (
            {"scope": "swarm", "swarm": int(s), "teacher": "+".join(labels[int(s)])},
            f.set_index("episode")["reward"],
        )
        for s, f in swarms.groupby("swarm")
        if len(labels.get(int(s), ())) > 1
    ]
    cols = [
        "scope",
        "swarm",
        "teacher",
        "damage",
        "after_episode",
        "kind",
        "pre_level",
        "threshold",
        "first_after",
        "worst_after",
        "recovered_episode",
        "episodes_to_recover",
    ]
    frame = pd.DataFrame(recovery_rows(series, damage), columns=cols)
    return frame.astype(
        {
            "recovered_episode": "Int64",
            "episodes_to_recover": "Int64",
            "swarm": "int64",
            "damage": "int64",
            "after_episode": "int64",
        }
    )
