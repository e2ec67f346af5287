"""A summary of a recorded run (what ``edlc info`` prints), as a JSON-ready dict.

For a complete file only the summary, the metadata and the episode summaries are read (counts and
time range come from the summary's statistics); a crashed or truncated file is read by streaming
and the summary describes what could be read.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from edlc.record.errors import IncompleteRecordingWarning
from edlc.record.reader import Run, read_run
from edlc.record.scan import has_footer

__all__ = ["format_summary", "run_summary"]


def _config_summary(config: dict[str, Any], limit: int = 12) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in list(config.items())[:limit]:
        if isinstance(value, dict) and {"name", "robots", "nodes"} <= value.keys():
            out[key] = (
                f"{value['name']} ({value['robots']} robots, {value['nodes']} nodes, "
                f"{value.get('episodes', '?')} x {value.get('ticks', '?')} ticks)"
            )
        elif isinstance(value, dict):
            out[key] = f"{{{len(value)} keys}}"
        elif isinstance(value, str) and len(value) > 60:
            out[key] = f"<{len(value)} characters>"
        elif isinstance(value, list | tuple) and all(isinstance(v, str) for v in value):
            out[key] = ",".join(value)
        elif isinstance(value, list | tuple):
            out[key] = f"[{len(value)} items]"
        else:
            out[key] = value
    if len(config) > limit:
        out["..."] = f"{len(config) - limit} more keys"
    return out


def _episode_rewards(run: Run) -> list[dict[str, Any]]:
    rows = []
    for topic in run.topics_with_schema("edlc.EpisodeSummary"):
        frame = run.frame(topic)
        for (swarm, teacher), g in frame.groupby(["swarm", "teacher"], sort=True):
            g = g.sort_values("episode")
            reward = g["reward"].to_numpy()
            best = int(g["episode"].to_numpy()[int(np.argmax(reward))])
            rows.append(
                {
                    "topic": topic,
                    "swarm": int(swarm),
                    "teacher": str(teacher),
                    "episodes": len(g),
                    "first": float(reward[0]),
                    "last": float(reward[-1]),
                    "mean": float(reward.mean()),
                    "min": float(reward.min()),
                    "max": float(reward.max()),
                    "best_episode": best,
                }
            )
    return rows


def run_summary(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Summarise a run file.

    Args:
        path: The MCAP file.

    Returns:
        A JSON-serialisable dict: file, complete, warnings, dt_ns, ticks, first/last tick,
        duration, episodes, topics (count and schema), run (seed, config summary, design digest,
        versions), teachers, episode rewards, attachments, end status.

    Raises:
        NotMcapError: The file is not an MCAP file.
    """
    with warnings.catch_warnings():  # what was skipped is in the summary's "warnings"
        warnings.simplefilter("ignore", IncompleteRecordingWarning)
        return _run_summary(Path(path))


def _run_summary(p: Path) -> dict[str, Any]:
    """:func:`run_summary` (its warnings are issued as well as listed)."""
    run: Run | None = None
    head_warnings: list[str] = []
    if has_footer(p):
        head = read_run(p, topics=(), warn=False)
        head_warnings = head.warnings
        stats = head.statistics
        if head.complete and stats is not None:  # counts and times from the summary
            episode_topics = head.topics_with_schema("edlc.EpisodeSummary")
            run = read_run(p, topics=episode_topics, warn=False) if episode_topics else head
            counts = head.file_counts()
            first = stats.message_start_time // head.dt_ns if stats.message_count else None
            last = stats.message_end_time // head.dt_ns if stats.message_count else None
            ticks = None if first is None or last is None else int(last - first + 1)
    if run is None:  # no summary: read everything that can be read
        run = read_run(p, warn=False)
        counts = {t: i.count for t, i in run.topics.items()}
        first, last, ticks = (
            None if run.last_tick is None else int(run.tick_values[0]),
            run.last_tick,
            run.ticks,
        )
    info = run.info
    has_summaries = bool(run.topics_with_schema("edlc.EpisodeSummary"))
    episodes = run.episodes if has_summaries or run.statistics is None else None
    end = run.metadata.get("edlc.end", {})
    teachers = dict(info.teacher_versions)
    for row in _episode_rewards(run):
        teachers.setdefault(row["teacher"], "")
    return {
        "file": str(p),
        "size_bytes": run.size,
        "complete": run.complete,
        "warnings": list(dict.fromkeys([*head_warnings, *run.warnings])),
        "status": end.get("status", "unfinished (no edlc.end record)"),
        "error": end.get("error"),
        "dt_ns": info.dt_ns,
        "ticks": ticks,
        "first_tick": None if first is None else int(first),
        "last_tick": None if last is None else int(last),
        "duration_s": (
            0.0 if first is None or last is None else (int(last) - int(first)) * info.dt_ns / 1e9
        ),
        "episodes": episodes,
        "messages": int(sum(counts.values())),
        "topics": [
            {"topic": t, "schema": run.topics[t].schema, "count": counts.get(t, 0)}
            for t in sorted(run.topics)
        ],
        "run": {
            "seed": info.seed,
            "config": _config_summary(info.config),
            "design_digest": info.design_digest,
            "versions": info.versions,
            "format": info.format,
        },
        "teachers": teachers,
        "episode_rewards": _episode_rewards(run),
        "attachments": [
            {"name": a.name, "media_type": a.media_type, "bytes": len(a.data)}
            for a in run.attachments.values()
        ],
    }


def _table(rows: list[list[str]], indent: str = "  ") -> list[str]:
    if not rows:
        return []
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [
        indent + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
        for r in rows
    ]


def format_summary(s: dict[str, Any]) -> str:
    """The human-readable text of a :func:`run_summary`."""
    state = "complete" if s["complete"] else "INCOMPLETE"
    ticks = "none" if s["ticks"] is None else f"{s['ticks']} ({s['first_tick']}..{s['last_tick']})"
    cfg = ", ".join(f"{k}={v}" for k, v in s["run"]["config"].items()) or "-"
    teachers = ", ".join(f"{k} {v}".strip() for k, v in s["teachers"].items()) or "-"
    lines = [
        f"file      {s['file']} ({s['size_bytes']} bytes, {state}; status: {s['status']})",
        f"duration  {s['duration_s']:g} s simulated, dt {s['dt_ns'] / 1e6:g} ms",
        f"ticks     {ticks}",
        f"episodes  {'unknown' if s['episodes'] is None else s['episodes']}",
        f"messages  {s['messages']}",
        f"seed      {s['run']['seed']}",
        f"config    {cfg}",
        f"design    {s['run']['design_digest'] or '-'}",
        f"teachers  {teachers}",
        "topics",
        *_table([[t["topic"], t["schema"], str(t["count"])] for t in s["topics"]]),
    ]
    if s["episode_rewards"]:
        lines.append("episode rewards")
        lines += _table(
            [["swarm", "teacher", "episodes", "first", "last", "mean", "min", "max"]]
            + [
                [
                    str(r["swarm"]),
                    r["teacher"],
                    str(r["episodes"]),
                    *(f"{r[k]:.6g}" for k in ("first", "last", "mean", "min", "max")),
                ]
                for r in s["episode_rewards"]
            ]
        )
    if s["attachments"]:
        lines.append("attachments")
        lines += _table(
            [[a["name"], a["media_type"], f"{a['bytes']} bytes"] for a in s["attachments"]]
        )
    return "\n".join(lines)
