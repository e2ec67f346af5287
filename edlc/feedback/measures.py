"""Pure measures on recorded frames: damage events, recovery, wrong edges, failing XBT nodes.

Every function here takes and returns pandas objects and knows nothing about files, so each can
be checked on a constructed case. :func:`edlc.feedback.metrics.run_metrics` applies them to a run.

Definitions:
    * **Damage event**: a ``/world/events`` row; it fires at the start of its ``episode``, i.e.
      after episode ``after_episode = episode - 1`` is complete (the scenario's ``after_episode``).
    * **Pre-damage level**: the mean reward of the ``window`` (5) episodes up to and including
      ``after_episode`` (fewer when the run has fewer before the damage).
    * **Recovery**: the first episode after the damage whose reward reaches
      ``fraction`` (90 %) of that level, searched up to the next damage event (a later episode
      is a recovery from the later damage, not this one). The threshold is
      ``level - (1 - fraction) * |level|``: exactly ``0.9 * level`` for a positive level, and
      "within 10 % of the level" for a negative one (where ``0.9 * level`` would ask for more
      than the level itself). ``episodes_to_recover = recovered_episode - after_episode``
      (1: the first episode after the damage is already back); ``None`` if never.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

__all__ = [
    "DAMAGE_COLUMNS",
    "EDGE_COLUMNS",
    "XBT_COLUMNS",
    "damage_events",
    "edge_stats",
    "edges_wrong",
    "recovery",
    "recovery_rows",
    "xbt_failures",
]

DAMAGE_COLUMNS = [
    "damage",
    "after_episode",
    "episode",
    "tick",
    "kind",
    "edges_removed",
    "edges_added",
    "cost_noise",
]
EDGE_COLUMNS = ["src", "dst", "kind", "true_cost", "model_cost", "error", "abs_error"]
XBT_COLUMNS = ["node", "visits", "failed", "succeeded", "running", "failed_share"]

_KIND_ORDER = {"missing": 0, "phantom": 1, "cost": 2}


def damage_events(
    events: pd.DataFrame | None, scenario: Mapping[str, Any] | None = None
) -> pd.DataFrame:
    """The damage events of a run, one row each (columns :data:`DAMAGE_COLUMNS`).

    Args:
        events: The ``/world/events`` frame (``tick, episode, kind, edges_removed, ...``), or
            ``None`` when the recording has no such topic.
        scenario: The recorded scenario dict; used only when ``events`` is ``None``: its damage
            schedule (``after_episode`` / ``every``) gives the events without tick or counts.

    Returns:
        The events sorted by episode; ``damage`` numbers them from 0.
    """
    rows: list[dict[str, Any]] = []
    if events is not None:
        for e in events.sort_values(["episode", "tick"], kind="stable").itertuples(index=False):
            after = int(e.episode) - 1
            if after < 1:  # no episode before it: nothing to recover from
                continue
            rows.append(
                {
                    "after_episode": after,
                    "episode": int(e.episode),
                    "tick": int(e.tick),
                    "kind": str(e.kind),
                    "edges_removed": int(e.edges_removed),
                    "edges_added": int(e.edges_added),
                    "cost_noise": float(e.cost_noise),
                }
            )
    elif scenario:
        episodes = int(scenario.get("episodes") or 0)
        for event in scenario.get("damage") or ():
            afters: Sequence[int]
            if event.get("every"):
                afters = range(int(event["every"]), episodes, int(event["every"]))
                kind = "periodic"
            else:
                afters = [int(event["after_episode"])] if event.get("after_episode") else []
                kind = "catastrophic"
            for after in afters:
                if 1 <= after < episodes:
                    rows.append(
                        {
                            "after_episode": after,
                            "episode": after + 1,
                            "tick": -1,
                            "kind": kind,
                            "edges_removed": -1,
                            "edges_added": -1,
                            "cost_noise": float(event.get("cost_noise") or 0.0),
                        }
                    )
        rows.sort(key=lambda r: r["after_episode"])
    frame = pd.DataFrame(rows, columns=DAMAGE_COLUMNS[1:])
    frame.insert(0, "damage", np.arange(len(frame), dtype=np.int64))
    return frame.astype(
        {
            "after_episode": "int64",
            "episode": "int64",
            "tick": "int64",
            "edges_removed": "int64",
            "edges_added": "int64",
            "cost_noise": "float64",
        }
    )


def recovery(
    rewards: pd.Series,
    after_episode: int,
    *,
    until: int | None = None,
    window: int = 5,
    fraction: float = 0.9,
) -> dict[str, Any]:
    """Recovery of one reward series from one damage event (see the module docstring).

    Args:
        rewards: Reward per episode, indexed by episode number.
        after_episode: The damage came after this episode.
        until: Last episode to search for the recovery (inclusive; ``None``: to the end), e.g.
            the episode after which the next damage comes.
        window: Episodes before the damage that make the pre-damage level.
        fraction: Share of the level that counts as recovered.

    Returns:
        ``pre_level``, ``threshold`` (NaN without episodes before the damage), ``first_after``
        (reward of the first episode after the damage, NaN if none), ``worst_after`` (lowest
        reward until recovery or ``until``), ``recovered_episode`` and ``episodes_to_recover``
        (``None`` when it never recovers in the searched range).
    """
    r = rewards.dropna().sort_index()
    idx = r.index.to_numpy()
    pre = r[(idx > after_episode - window) & (idx <= after_episode)]
    post_mask = idx > after_episode
    if until is not None:
        post_mask &= idx <= until
    post = r[post_mask]
    out: dict[str, Any] = {
        "pre_level": float("nan"),
        "threshold": float("nan"),
        "first_after": float(post.iloc[0]) if len(post) else float("nan"),
        "worst_after": float("nan"),
        "recovered_episode": None,
        "episodes_to_recover": None,
    }
    if not len(pre):
        return out
    level = float(pre.mean())
    threshold = level - (1.0 - fraction) * abs(level)
    out["pre_level"], out["threshold"] = level, threshold
    reached = post[post.to_numpy() >= threshold]
    if len(reached):
        episode = int(reached.index[0])
        out["recovered_episode"] = episode
        out["episodes_to_recover"] = episode - int(after_episode)
        span = post[post.index <= episode]
    else:
        span = post
    out["worst_after"] = float(span.min()) if len(span) else float("nan")
    return out


def recovery_rows(
    series: Iterable[tuple[dict[str, Any], pd.Series]],
    damage: pd.DataFrame,
    *,
    window: int = 5,
    fraction: float = 0.9,
) -> list[dict[str, Any]]:
    """:func:`recovery` for every (labelled series, damage event) pair.

    Args:
        series: ``(labels, rewards)`` pairs; the labels (e.g. ``swarm``, ``teacher``) start
            each row.
        damage: The :func:`damage_events` frame.
        window: See :func:`recovery`.
        fraction: See :func:`recovery`.

    Returns:
        One dict per pair: the labels, ``damage``, ``after_episode``, ``kind`` and the
        :func:`recovery` result.
    """
    afters = [int(a) for a in damage["after_episode"]]
    kinds = [str(k) for k in damage["kind"]]
    rows: list[dict[str, Any]] = []
    for labels, rewards in series:
        for i, (after, kind) in enumerate(zip(afters, kinds, strict=True)):
            later = [a for a in afters[i + 1 :] if a > after]
            until = later[0] if later else None
            rows.append(
                {
                    **labels,
                    "damage": i,
                    "after_episode": after,
                    "kind": kind,
                    **recovery(rewards, after, until=until, window=window, fraction=fraction),
                }
            )
    return rows


def _edge_costs(frame: pd.DataFrame) -> pd.Series:
    """Cost per directed edge ``(src, dst)`` of a frame with ``edge_src, edge_dst, edge_cost``."""
    f = frame.drop_duplicates(["edge_src", "edge_dst"], keep="last")
    index = pd.MultiIndex.from_arrays(
        [f["edge_src"].to_numpy(np.int64), f["edge_dst"].to_numpy(np.int64)], names=["src", "dst"]
    )
    return pd.Series(f["edge_cost"].to_numpy(np.float64), index=index)


def edges_wrong(model: pd.DataFrame, truth: pd.DataFrame, *, tol: float = 1e-9) -> pd.DataFrame:
    """The edges a teacher's model gets wrong, compared with the true graph.

    Args:
        model: The teacher's model snapshot (columns ``edge_src, edge_dst, edge_cost``).
        truth: The real graph snapshot (same columns).
        tol: Cost differences up to this (absolute) are not errors.

    Returns:
        Columns :data:`EDGE_COLUMNS`: ``kind`` is ``missing`` (a real edge the model lacks),
        ``phantom`` (a model edge that does not exist) or ``cost`` (both have it, costs differ);
        ``error = model_cost - true_cost``. Sorted missing, phantom, then by ``abs_error``
        descending (the worst cost errors first).
    """
    m, t = _edge_costs(model), _edge_costs(truth)
    both = pd.concat({"true_cost": t, "model_cost": m}, axis=1)
    both.index.names = ["src", "dst"]
    both = both.reset_index()
    has_t, has_m = both["true_cost"].notna(), both["model_cost"].notna()
    error = both["model_cost"] - both["true_cost"]
    kind = np.select([has_t & ~has_m, has_m & ~has_t], ["missing", "phantom"], "cost")
    both["kind"] = kind
    both["error"] = error
    both["abs_error"] = error.abs()
    wrong = both[(both["kind"] != "cost") | (both["abs_error"] > tol)].copy()
    wrong["_order"] = wrong["kind"].map(_KIND_ORDER)
    wrong = wrong.sort_values(
        ["_order", "abs_error", "src", "dst"], ascending=[True, False, True, True], kind="stable"
    )
    wrong = wrong[EDGE_COLUMNS].reset_index(drop=True)
    return wrong.astype({"src": "int64", "dst": "int64", "kind": "str"})


def edge_stats(model: pd.DataFrame, truth: pd.DataFrame) -> dict[str, Any]:
    """Counts and cost errors of a model against the true graph.

    Args:
        model: The teacher's model snapshot (``edge_src, edge_dst, edge_cost``).
        truth: The real graph snapshot.

    Returns:
        ``true_edges``, ``model_edges``, ``missing_edges``, ``phantom_edges``, ``common_edges``,
        ``cost_mae`` (mean absolute cost error over common edges) and ``cost_max_error``.
    """
    m, t = _edge_costs(model), _edge_costs(truth)
    common = m.index.intersection(t.index)
    err = (m.reindex(common) - t.reindex(common)).abs()
    return {
        "true_edges": len(t),
        "model_edges": len(m),
        "missing_edges": len(t.index.difference(m.index)),
        "phantom_edges": len(m.index.difference(t.index)),
        "common_edges": len(common),
        "cost_mae": float(err.mean()) if len(err) else float("nan"),
        "cost_max_error": float(err.max()) if len(err) else float("nan"),
    }


def xbt_failures(trace: pd.DataFrame, by: Sequence[str] = ()) -> pd.DataFrame:
    """Visits and FAILED results per XBT node id, the most failing first.

    Args:
        trace: The ``/xbt/trace`` frame (``node`` id, ``status``, ...).
        by: Extra grouping columns before ``node`` (e.g. ``("swarm",)``).

    Returns:
        Columns ``*by`` + :data:`XBT_COLUMNS` (``failed_share = failed / visits``), sorted by
        ``by``, then ``failed`` descending, then node id.
    """
    keys = [*by, "node"]
    if trace.empty:
        return pd.DataFrame({c: pd.Series(dtype="object") for c in [*by, *XBT_COLUMNS]})
    status = trace["status"].astype(str)
    f = pd.DataFrame({k: trace[k].astype(str) if k == "node" else trace[k] for k in keys})
    for s in ("failed", "succeeded", "running"):
        f[s] = (status == s).to_numpy(np.int64)
    f["visits"] = 1
    g = f.groupby(keys, sort=True, observed=True)[["visits", "failed", "succeeded", "running"]]
    out = g.sum().reset_index()
    out["failed_share"] = out["failed"] / out["visits"]
    out = out.sort_values(
        [*by, "failed", "node"], ascending=[True] * len(by) + [False, True], kind="stable"
    ).reset_index(drop=True)
    return out[[*by, *XBT_COLUMNS]]
