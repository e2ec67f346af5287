"""Display tables of a report: the metrics as small frames of formatted strings.

The same tables are printed by ``edlc report`` (rich) and shown in ``index.html``, so they are
built once here. Each builder returns a :class:`Table` (title + frame of strings; an empty frame
means "nothing to show").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import pandas as pd

from edlc.feedback.metrics import RunMetrics

__all__ = [
    "Table",
    "combined_table",
    "edge_table",
    "learning_table",
    "recovery_table",
    "run_tables",
    "teacher_table",
    "worst_edges_table",
    "xbt_table",
]


@dataclass(frozen=True)
class Table:
    """A titled table of formatted strings (``right``: columns to align right)."""

    title: str
    frame: pd.DataFrame
    right: tuple[str, ...] = ()


def _missing(v: Any) -> bool:
    return v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))


def _big(v: Any) -> str:
    """A reward: thousands separators, no decimals."""
    if _missing(v):
        return "-"
    return "inf" if math.isinf(float(v)) else f"{float(v):,.0f}"


def _small(v: Any, digits: int = 3) -> str:
    if _missing(v):
        return "-"
    return "inf" if math.isinf(float(v)) else f"{float(v):.{digits}g}"


def _pct(v: Any) -> str:
    return "-" if _missing(v) else f"{100 * float(v):.0f}%"


def _int(v: Any) -> str:
    return "-" if _missing(v) else f"{int(v):,}"


def _recov(values: Sequence[Any]) -> str:
    if not values:
        return "-"
    return ", ".join("never" if v is None else str(v) for v in values)


def _table(title: str, rows: list[dict[str, str]], right: Sequence[str]) -> Table:
    return Table(title, pd.DataFrame(rows), tuple(right))


def teacher_table(m: RunMetrics) -> Table:
    """One row per teacher (and mixed-swarm total): rewards, deliveries, failures, recovery."""
    rows = []
    for name, t in m.summary["teachers"].items():
        rows.append(
            {
                "teacher": name,
                "mean": _big(t["reward_mean"]),
                "first": _big(t["reward_first"]),
                "last": _big(t["reward_last"]),
                "best": _big(t["reward_best"]),
                "delivered": _int(t["deliveries_total"]),
                "failures": _int(t["failures_total"]),
                "recovery": _recov(t["recovery_episodes"]),
            }
        )
    for swarm, s in m.summary["swarms"].items():
        if len(s["teachers"]) > 1:  # a mixed swarm: its total is the paper's figure
            rows.append(
                {
                    "teacher": f"swarm {swarm} total",
                    "mean": _big(s["reward_mean"]),
                    "first": _big(s["reward_first"]),
                    "last": _big(s["reward_last"]),
                    "best": _big(s["reward_best"]),
                    "delivered": _int(s["deliveries_total"]),
                    "failures": _int(s["failures_total"]),
                    "recovery": _recov(s["recovery_episodes"]),
                }
            )
    right = ["mean", "first", "last", "best", "delivered", "failures"]
    return _table(
        "reward per episode per teacher (first/last episode; recovery: episodes to "
        "recover after each damage)",
        rows,
        right,
    )


def learning_table(m: RunMetrics) -> Table:
    """One row per teacher: failure samples, epsilon, model error, trust, plan acceptance."""
    rows = []
    for name, t in m.summary["teachers"].items():
        rows.append(
            {
                "teacher": name,
                "samples": _int(t["samples_handed_total"]),
                "failed": _int(t["failed_samples_total"]),
                "epsilon": _small(t["epsilon_last"]),
                "model err": _small(t["model_error_last"]),
                "trust": _small(t["trust_last"]),
                "accepted": _pct(t["acceptance_rate"]),
                "share": _pct(t["accepted_share"]),
                "followed": _pct(t["follow_share"]),
            }
        )
    right = ["samples", "failed", "epsilon", "model err", "trust", "accepted", "share", "followed"]
    return _table(
        "teachers: samples handed in (failed: failure samples), last epsilon, model "
        "error and trust; accepted: plans accepted/offered; share: of the swarm's "
        "accepted plans; followed: of robot-ticks",
        rows,
        right,
    )


def recovery_table(m: RunMetrics) -> Table:
    """One row per series and damage event (empty without damage)."""
    rows = []
    for r in m.recovery.itertuples(index=False):
        who = r.teacher if r.scope == "teacher" else f"swarm {r.swarm} total"
        rows.append(
            {
                "teacher": who,
                "after": str(r.after_episode),
                "level": _big(r.pre_level),
                "threshold": _big(r.threshold),
                "first after": _big(r.first_after),
                "worst": _big(r.worst_after),
                "recovered": "never" if _missing(r.recovered_episode) else str(r.recovered_episode),
                "episodes": "-" if _missing(r.episodes_to_recover) else str(r.episodes_to_recover),
            }
        )
    right = ["after", "level", "threshold", "first after", "worst", "recovered", "episodes"]
    return _table(
        "recovery after damage (after: the damage came after that episode; level: "
        "mean reward of the 5 episodes before; threshold: 90% of it; recovered: the "
        "first episode reaching it)",
        rows,
        right,
    )


def edge_table(m: RunMetrics) -> Table:
    """Per teacher: how far its last model is from the last real graph."""
    rows = []
    for name, t in m.summary["teachers"].items():
        if t.get("missing_edges") is None:
            continue
        rows.append(
            {
                "teacher": name,
                "missing edges": _int(t["missing_edges"]),
                "phantom edges": _int(t["phantom_edges"]),
                "cost MAE": _small(t["cost_mae"]),
                "max cost error": _small(t["cost_max_error"]),
            }
        )
    return _table(
        "teacher models vs the real graph at the end",
        rows,
        ["missing edges", "phantom edges", "cost MAE", "max cost error"],
    )


def worst_edges_table(m: RunMetrics, per_kind: int = 3) -> Table:
    """Up to ``per_kind`` edges of each kind (missing, phantom, cost) per teacher."""
    rows = []
    e = m.edges_wrong
    if len(e):
        for (teacher, kind), f in e.groupby(["teacher", "kind"], sort=False):
            for r in f.head(per_kind).itertuples(index=False):
                rows.append(
                    {
                        "teacher": teacher,
                        "kind": kind,
                        "edge": f"{r.src} -> {r.dst}",
                        "true cost": _small(r.true_cost, 4),
                        "model cost": _small(r.model_cost, 4),
                        "error": _small(r.error, 3),
                    }
                )
    return _table(
        "edges the teachers' models get most wrong", rows, ["true cost", "model cost", "error"]
    )


def xbt_table(m: RunMetrics, top: int = 8) -> Table:
    """The XBT nodes with most FAILED visits, per swarm (empty when not traced)."""
    rows = []
    if m.traced:
        for swarm, f in m.xbt_failures.groupby("swarm", sort=True):
            for r in f.head(top).itertuples(index=False):
                rows.append(
                    {
                        "swarm": str(swarm),
                        "node": r.node,
                        "visits": _int(r.visits),
                        "failed": _int(r.failed),
                        "failed share": _pct(r.failed_share),
                    }
                )
    return _table(
        "XBT nodes that fail most (FAILED visits per node id)",
        rows,
        ["visits", "failed", "failed share"],
    )


def run_tables(m: RunMetrics) -> list[Table]:
    """The tables of one run, in report order (empty ones left out)."""
    tables = [
        teacher_table(m),
        learning_table(m),
        recovery_table(m),
        edge_table(m),
        worst_edges_table(m),
        xbt_table(m),
    ]
    return [t for t in tables if len(t.frame)]


def combined_table(metrics: Sequence[RunMetrics]) -> Table:
    """One row per run and teacher: the headline figures of every run."""
    rows = []
    for m in metrics:
        for name, t in m.summary["teachers"].items():
            rows.append(
                {
                    "run": m.name,
                    "teacher": name,
                    "mean": _big(t["reward_mean"]),
                    "last": _big(t["reward_last"]),
                    "best": _big(t["reward_best"]),
                    "deliveries": _int(t["deliveries_total"]),
                    "failures": _int(t["failures_total"]),
                    "recovery (episodes)": _recov(t["recovery_episodes"]),
                }
            )
    return _table(
        "all runs: reward per episode per teacher",
        rows,
        ["mean", "last", "best", "deliveries", "failures"],
    )
