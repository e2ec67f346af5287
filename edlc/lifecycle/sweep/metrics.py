"""The metrics of one sweep point, computed where it ran and cached next to its recording.

:func:`metrics_of` takes a run's topics (reward mean, first, last and best per teacher from
``/episodes``, and per swarm total for a swarm with several teachers) and adds the figures of
:func:`edlc.feedback.metrics.run_metrics` (recovery after damage, deliveries, trust, model
errors, ...) when that module is available. It is given them two ways, with the same result (the
same JSON, to the bit):

* :func:`tapped_metrics`: right after a point's run, on the worker, from what the run recorded,
  kept in memory while the file was written (:class:`~edlc.lifecycle.sweep.tap.RunTap`): the file
  is not read back. The per-tick topics the figures need (``/swarm/state``'s teacher and reward
  per robot, ``/samples``' failures, ``/xbt/trace``'s statuses) are kept as columns too; of the
  graph and the teachers' models only the last snapshots.
* :func:`point_metrics`: from the recording (a point recorded by an earlier sweep whose cache is
  gone or stale, or whose metrics could not be computed on its worker).

The sweep caches the metrics in ``<output>/.metrics/<name>.json``, keyed by the recording's size
and modification time, so a resumed sweep does not read every old recording again; the recording
stays the record.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from edlc.record.output import atomic_path

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.lifecycle.sweep.tap import RunTap

__all__ = [
    "CACHE_FOLDER",
    "cached_metrics",
    "drop_cached",
    "metrics_of",
    "point_metrics",
    "store_metrics",
    "tapped_metrics",
]

CACHE_FOLDER = ".metrics"
"""Sub-folder of a sweep's output folder holding the cached metrics of its points."""

PointMetrics = dict[str, Any]
"""``{"teachers": {teacher: {metric: value}}, "episodes": [[teacher, episode, reward], ...]}``."""


def point_metrics(path: str | os.PathLike[str]) -> PointMetrics:
    """The metrics and the episode rewards of one recording, read back from the file.

    For points recorded earlier (their cache gone or stale) and runs whose metrics could not be
    computed where they ran; ``edlc report`` reads files the same way (``run_metrics``).
    """
    return metrics_of(_read(path))


def tapped_metrics(tap: RunTap, path: str | os.PathLike[str] | None = None) -> PointMetrics:
    """The metrics of the run ``tap`` recorded, from what it kept in memory (:func:`metrics_of`).

    Equal to :func:`point_metrics` of the recording it wrote, without reading it.

    Args:
        tap: The :class:`~edlc.lifecycle.sweep.tap.RunTap` whose recorder the run used.
        path: The recording (the metrics do not depend on it).

    Raises:
        TapError: Not everything the metrics read was kept (use :func:`point_metrics`).
    """
    return metrics_of(tap.run(path))


def metrics_of(run: Any) -> PointMetrics:
    """The metrics and the episode rewards of a run's topics (JSON-ready).

    Args:
        run: A :class:`~edlc.record.Run` read from a recording, or a
            :class:`~edlc.lifecycle.sweep.tap.TappedRun` (the same topics, kept in memory).

    Rows are keyed by teacher label (``dp``, ``oracle``); a swarm of several teachers (``mix``)
    also has a row for its total, keyed ``oracle+dp``. Figures are ``episodes``,
    ``reward_mean``, ``reward_first``, ``reward_last``, ``reward_best`` and, from
    ``run_metrics``, every numeric figure of its summary (``recovery_<k>``: episodes to recover
    after damage event ``k``, ``nan`` if never; ``recovery_never``: events never recovered).
    """
    frame = run.frame("/episodes")
    series: list[tuple[str, Any]] = []
    for (_, teacher), group in frame.groupby(["swarm", "teacher"], sort=False):  # recorded order
        series.append((str(teacher), group.set_index("episode")["reward"].sort_index()))
    for _, group in frame.groupby("swarm", sort=False):
        names = list(dict.fromkeys(str(t) for t in group["teacher"]))
        if len(names) > 1:
            series.append(("+".join(names), group.groupby("episode")["reward"].sum()))
    teachers: dict[str, dict[str, float]] = {}
    episodes: list[list[Any]] = []
    for label, rewards in series:
        values = rewards.to_numpy(dtype=float)
        teachers[label] = {
            "episodes": float(len(values)),
            "reward_mean": float(values.mean()),
            "reward_first": float(values[0]),
            "reward_last": float(values[-1]),
            "reward_best": float(values.max()),
        }
        episodes.extend([label, int(e), float(r)] for e, r in rewards.items())
    for label, extra in _feedback_metrics(run).items():
        if label in teachers:
            teachers[label].update({k: v for k, v in extra.items() if k not in teachers[label]})
    return {"teachers": teachers, "episodes": episodes}


def _read(path: str | os.PathLike[str]) -> Any:
    """The recording, read once: the topics the feedback metrics need (``/episodes`` among them)."""
    try:
        from edlc.feedback.metrics import load_run
    except ImportError:
        from edlc.record import read_run

        return read_run(path, topics=["/episodes"], warn=False)
    return load_run(path, warn=False)


def _feedback_metrics(run: Any) -> dict[str, dict[str, float]]:
    """Numeric figures of ``run_metrics(run).summary`` per teacher (and multi-teacher swarm)."""
    try:
        from edlc.feedback.metrics import run_metrics
    except ImportError:
        return {}
    summary = getattr(run_metrics(run, warn=False), "summary", None)
    if not isinstance(summary, Mapping):
        return {}
    out: dict[str, dict[str, float]] = {}
    for label, figures in dict(summary.get("teachers") or {}).items():
        if isinstance(figures, Mapping):
            out[str(label)] = _numbers(figures)
    for figures in dict(summary.get("swarms") or {}).values():
        names = figures.get("teachers") if isinstance(figures, Mapping) else None
        if isinstance(names, list) and len(names) > 1:
            out["+".join(str(n) for n in names)] = _numbers(figures)
    return out


def _numbers(figures: Mapping[str, Any]) -> dict[str, float]:
    out: dict[str, float] = {}
    for key, value in figures.items():
        if key in ("swarm", "teachers"):
            continue
        if key == "recovery_episodes" and isinstance(value, list):
            for k, episodes in enumerate(value, 1):
                out[f"recovery_{k}"] = math.nan if episodes is None else float(episodes)
            out["recovery_never"] = float(sum(v is None for v in value))
        elif value is None:
            out[key] = math.nan
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[key] = float(value)
    return out


def _cache_path(mcap: Path) -> Path:
    return mcap.parent / CACHE_FOLDER / (mcap.name.removesuffix(".mcap") + ".json")


def _stamp(mcap: Path) -> list[int]:
    st = mcap.stat()
    return [st.st_size, st.st_mtime_ns]


def store_metrics(mcap: Path, metrics: PointMetrics) -> None:
    """Cache the metrics of ``mcap`` (keyed by its current size and modification time)."""
    target = _cache_path(mcap)
    target.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"stamp": _stamp(mcap), "metrics": metrics})
    with atomic_path(target, fsync=False) as tmp:  # a temp name of its own: two sweeps may write
        tmp.write_text(text, encoding="utf-8")


def cached_metrics(mcap: Path) -> PointMetrics:
    """The metrics of ``mcap``: cached when the cache matches the file, else computed and cached."""
    target = _cache_path(mcap)
    try:
        cached = json.loads(target.read_text(encoding="utf-8"))
        if cached.get("stamp") == _stamp(mcap):
            return cached["metrics"]
    except (OSError, ValueError, AttributeError):
        pass
    metrics = point_metrics(mcap)
    store_metrics(mcap, metrics)
    return metrics


def drop_cached(mcap: Path) -> None:
    """Forget the cached metrics of ``mcap`` (a point that failed or is run again)."""
    _cache_path(mcap).unlink(missing_ok=True)
