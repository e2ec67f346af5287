"""The summary of a run (:attr:`RunMetrics.summary`) and the tables made from summaries.

:func:`build_summary` makes the JSON-ready dict; :func:`summary_table` (one row per run and
teacher) and :func:`metrics_long` (every figure, tidy) combine several runs.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from edlc.feedback.measures import recovery_rows

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.feedback.metrics import RunMetrics

__all__ = ["build_summary", "json_number", "metrics_long", "summary_table"]


def json_number(value: Any) -> Any:
    """A JSON-ready scalar: Python numbers, ``None`` for NaN/NA and infinities."""
    if value is None or (isinstance(value, float | np.floating) and not math.isfinite(value)):
        return None
    if value is pd.NA:
        return None
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    if isinstance(value, np.floating):
        return float(value)
    return value


def _stats(rewards: pd.Series, recov: list[Any]) -> dict[str, Any]:
    r = rewards.dropna()
    have = len(r) > 0
    return {
        "reward_mean": json_number(float(r.mean())) if have else None,
        "reward_first": json_number(float(r.iloc[0])) if have else None,
        "reward_last": json_number(float(r.iloc[-1])) if have else None,
        "reward_best": json_number(float(r.max())) if have else None,
        "reward_worst": json_number(float(r.min())) if have else None,
        "recovery_episodes": recov,
    }


def build_summary(m: RunMetrics, edge: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The JSON-ready summary of ``m`` (see :attr:`RunMetrics.summary`); ``edge``: edge stats."""
    scenario = m.config.get("scenario") or {}
    rec = m.recovery
    out: dict[str, Any] = {
        "run": m.name,
        "path": str(m.path) if m.path else None,
        "scenario": scenario.get("name"),
        "episodes": int(m.episodes["episode"].nunique()),
        "mix": bool(m.config.get("mix", False)),
        "damage_after": [int(a) for a in m.damage["after_episode"]],
        "traced": m.traced,
        "teachers": {},
        "swarms": {},
    }
    trust = m.trust.set_index("teacher") if len(m.trust) else m.trust
    for teacher in m.teachers:
        f = m.episodes[m.episodes["teacher"] == teacher].sort_values("episode")
        if f.empty:
            continue
        mine = rec[(rec["scope"] == "teacher") & (rec["teacher"] == teacher)]
        t = trust.loc[teacher]
        item = _stats(
            f.set_index("episode")["reward"], [json_number(v) for v in mine["episodes_to_recover"]]
        )
        item.update(
            {
                "swarm": int(f["swarm"].iloc[0]),
                "deliveries_total": int(f["deliveries"].sum()),
                "failures_total": int(f["failures"].sum()),
                "samples_total": int(f["samples"].sum()),
                "samples_handed_total": int(f["samples_handed"].sum()),
                "failed_samples_total": int(f["failed_samples"].sum()),
                "epsilon_last": json_number(f["epsilon"].iloc[-1]),
                "model_error_last": json_number(f["model_error"].iloc[-1]),
                "trust_last": json_number(t["trust_last"]),
                "acceptance_rate": json_number(t["acceptance_rate"]),
                "accepted_share": json_number(t["accepted_share"]),
                "follow_share": json_number(t["follow_share"]),
            }
        )
        e = edge.get(teacher, {})
        for key in ("missing_edges", "phantom_edges", "cost_mae", "cost_max_error"):
            item[key] = json_number(e.get(key))
        out["teachers"][teacher] = item
    for swarm, f in m.swarm_episodes.groupby("swarm"):
        r = recovery_rows([({}, f.set_index("episode")["reward"])], m.damage)
        item = _stats(
            f.set_index("episode")["reward"], [json_number(x["episodes_to_recover"]) for x in r]
        )
        item.update(
            {
                "teachers": [t for t in str(f["teachers"].iloc[0]).split("+") if t],
                "deliveries_total": int(f["deliveries"].sum()),
                "failures_total": int(f["failures"].sum()),
            }
        )
        if m.traced:
            x = m.xbt_failures
            item["xbt_failed_total"] = int(x.loc[x["swarm"] == swarm, "failed"].sum())
        out["swarms"][str(int(swarm))] = item
    return out


def summary_table(metrics: list[RunMetrics]) -> pd.DataFrame:
    """The combined table: one row per run and teacher with the summary figures.

    ``recovery_episodes`` is written as ``;``-separated episode counts (``never`` for a damage
    the teacher did not recover from; empty without damage).
    """
    rows = []
    for m in metrics:
        for teacher, item in m.summary["teachers"].items():
            row = {"run": m.name, "swarm": item["swarm"], "teacher": teacher}
            row.update({k: v for k, v in item.items() if k not in ("swarm", "recovery_episodes")})
            row["recovery_episodes"] = ";".join(
                "never" if v is None else str(v) for v in item["recovery_episodes"]
            )
            rows.append(row)
    return pd.DataFrame(rows)


def _long_rows(run: str, scope: str, key: str, items: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for metric, value in items.items():
        values = list(enumerate(value)) if isinstance(value, list) else [(None, value)]
        for i, v in values:
            if isinstance(v, str):
                continue
            name = metric if i is None else f"{metric}[{i}]"
            rows.append(
                {
                    "run": run,
                    "scope": scope,
                    "key": key,
                    "metric": name,
                    "value": float("nan") if v is None else float(v),
                }
            )
    return rows


def metrics_long(metrics: list[RunMetrics]) -> pd.DataFrame:
    """Every numeric summary figure of every run as one tidy table.

    Columns ``run, scope, key, metric, value``: ``scope`` is ``run`` (key ``-``), ``teacher``
    (key: its name) or ``swarm`` (key: its index); list figures get one row per entry
    (``recovery_episodes[0]``, ...); ``None`` is NaN. Handy for sweeps and regression tests.
    """
    rows: list[dict[str, Any]] = []
    for m in metrics:
        s = m.summary
        run_items = {
            "episodes": s["episodes"],
            "mix": s["mix"],
            "traced": s["traced"],
            "damage_after": s["damage_after"],
        }
        rows += _long_rows(m.name, "run", "-", run_items)
        for name, item in s["teachers"].items():
            rows += _long_rows(m.name, "teacher", name, item)
        for swarm, item in s["swarms"].items():
            rows += _long_rows(m.name, "swarm", swarm, item)
    return pd.DataFrame(rows, columns=["run", "scope", "key", "metric", "value"])
