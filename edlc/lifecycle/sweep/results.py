"""Aggregating a sweep: the per-point table, the summary across seeds, the reward plot.

* :func:`collect` gathers the metrics of every recorded point
  (:mod:`edlc.lifecycle.sweep.metrics`) into the results table — one row per point, or one per
  teacher for a point with several teachers (``teachers = "oracle,dp"``) — and a long frame of
  episode rewards.
* :func:`summarise` groups the table by configuration (every parameter but the seed, and the
  teacher) and gives, per metric, the mean, the standard deviation and a 95 % confidence interval
  of the mean (Student t, ``scipy.stats.t.interval``) across seeds.
* :func:`plot_rewards` draws the reward per episode: the mean over seeds and the min-max band,
  one line per teacher, one panel per scenario (and other parameters).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from edlc.lifecycle.sweep.metrics import cached_metrics
from edlc.lifecycle.sweep.run import PointOutcome
from edlc.lifecycle.sweep.spec import Sweep, SweepPoint

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

__all__ = ["REWARD_METRICS", "collect", "plot_rewards", "summarise", "write_results"]

REWARD_METRICS = ("reward_mean", "reward_first", "reward_last", "reward_best")
"""Metrics computed from ``/episodes`` for every teacher of every recorded point."""

_META = ("name", "status", "error", "wall_seconds", "path", "scenario", "teachers", "mix", "seed")


def collect(
    sweep: Sweep, outcomes: Mapping[str, PointOutcome]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The results table (a row per point and teacher) and the episode rewards of a sweep.

    Args:
        sweep: The sweep.
        outcomes: Point name -> outcome (``ok``, ``failed``, ``skipped``, ``interrupted``);
            points without one are ``pending``.
    """
    import pandas as pd

    rows: list[dict[str, Any]] = []
    episodes: list[pd.DataFrame] = []
    for point in sweep.points:
        outcome = outcomes.get(point.name) or PointOutcome(point.name, "pending")
        path = sweep.path(point)
        base = _labels(point) | {
            "name": point.name,
            "status": outcome.status,
            "error": outcome.error,
            "wall_seconds": outcome.wall_seconds,
            "path": path.name,
        }
        metrics: dict[str, dict[str, float]] = {}
        if outcome.status in ("ok", "skipped"):
            try:
                found = cached_metrics(path)
            except Exception as exc:  # an unreadable file must not hide the other points
                base |= {"status": "failed", "error": f"cannot read {path.name}: {exc}"}
            else:
                metrics = found["teachers"]
                rewards = pd.DataFrame(found["episodes"], columns=["teacher", "episode", "reward"])
                episodes.append(rewards.assign(name=point.name, **_labels(point)))
        if not metrics:
            rows.append(base | {"teacher": None})
        for teacher, values in metrics.items():
            rows.append(base | {"teacher": teacher} | values)
    table = pd.DataFrame(rows)
    first = [
        c
        for c in (*_META, *_param_names(sweep.points), "teacher", "episodes", *REWARD_METRICS)
        if c in table.columns
    ]
    table = table[first + [c for c in table.columns if c not in first]]
    episode_frame = (
        pd.concat(episodes, ignore_index=True)
        if episodes
        else pd.DataFrame(
            columns=["teacher", "episode", "reward", "name", "scenario", "teachers", "mix", "seed"]
        )
    )
    return table, episode_frame


def _labels(point: SweepPoint) -> dict[str, Any]:
    labels = point.labels()
    labels["teachers"] = labels.pop("teacher")
    return labels


def _param_names(points: Sequence[SweepPoint]) -> list[str]:
    names: list[str] = []
    for point in points:
        names.extend(k for k in point.params if k not in names)
    return names


def _config_columns(table: pd.DataFrame, points: Sequence[SweepPoint]) -> list[str]:
    return [
        c
        for c in ("scenario", "teachers", "mix", *_param_names(points), "teacher")
        if c in table.columns
    ]


def summarise(table: pd.DataFrame, points: Sequence[SweepPoint]) -> pd.DataFrame:
    """Per configuration (all parameters but the seed) and teacher: statistics across seeds.

    Columns: the configuration, ``teacher``, ``n`` (recorded points), ``failed`` (failed points
    of the configuration), then for each metric ``<metric>.mean``, ``.std`` (sample),
    ``.ci_low`` and ``.ci_high`` (95 % t interval of the mean; ``nan`` with fewer than two
    seeds). A configuration without any recorded point has one row with ``n`` 0.
    """
    import pandas as pd

    config = [c for c in _config_columns(table, points) if c != "teacher"]
    metric_cols = [
        c
        for c in table.columns
        if c not in (*_META, *config, "teacher", "episodes")
        and pd.api.types.is_numeric_dtype(table[c])
    ]
    metric_cols = [c for c in (*REWARD_METRICS, *sorted(metric_cols)) if c in metric_cols]
    keyed = table.assign(**{f"_k{i}": table[c].map(_hashable) for i, c in enumerate(config)})
    rows: list[dict[str, Any]] = []
    for _, group in keyed.groupby([f"_k{i}" for i in range(len(config))], sort=False):
        head = {c: group[c].iloc[0] for c in config}
        failed = int((group["status"] == "failed").sum())
        recorded = group[group["status"].isin(["ok", "skipped"]) & group["teacher"].notna()]
        if recorded.empty:
            rows.append(
                head | {"teacher": None, "n": 0, "failed": failed} | _stats(recorded, metric_cols)
            )
            continue
        for teacher, part in recorded.groupby("teacher", sort=False):
            rows.append(
                head
                | {"teacher": teacher, "n": len(part), "failed": failed}
                | _stats(part, metric_cols)
            )
    return pd.DataFrame(rows)


def _hashable(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return repr(value)


def _stats(group: pd.DataFrame, metric_cols: Sequence[str]) -> dict[str, float]:
    import numpy as np
    from scipy import stats

    out: dict[str, float] = {}
    for col in metric_cols:
        data = group[col].dropna().to_numpy(dtype=float) if col in group else np.empty(0)
        n = len(data)
        mean = float(data.mean()) if n else math.nan
        std = float(data.std(ddof=1)) if n > 1 else math.nan
        low = high = math.nan
        if n > 1:
            sem = std / math.sqrt(n)
            if sem > 0:
                low, high = (float(x) for x in stats.t.interval(0.95, n - 1, loc=mean, scale=sem))
            else:
                low = high = mean
        out |= {
            f"{col}.mean": mean,
            f"{col}.std": std,
            f"{col}.ci_low": low,
            f"{col}.ci_high": high,
        }
    return out


_UNSET = "-"
"""The panel label of a parameter a point does not set."""


def plot_rewards(episodes: pd.DataFrame, points: Sequence[SweepPoint], path: str | Path) -> bool:
    """Reward per episode: mean over seeds and the min-max band, a line per teacher.

    One panel per scenario (and combination of the other parameters). Returns ``False`` (and
    writes nothing) when no point has been recorded.
    """
    if episodes.empty:
        return False
    import matplotlib
    import pandas as pd

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    panel_keys = [c for c in ("scenario", "mix", *_param_names(points)) if c in episodes.columns]
    frame = episodes.copy()
    for key in panel_keys:  # a parameter that only some points set is "-" for the others
        frame[key] = [_UNSET if pd.isna(v) else str(v) for v in episodes[key]]
    panels = list(frame.groupby(panel_keys, sort=False))
    if not panels:
        return False
    ncols = min(3, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 3.6 * nrows), squeeze=False)
    for ax, (values, panel) in zip(axes.flat, panels, strict=False):
        values = values if isinstance(values, tuple) else (values,)
        title = [str(values[0])] + [
            f"{k}={v}"
            for k, v in zip(panel_keys[1:], values[1:], strict=True)
            if not (k == "mix" and v == "False") and v != _UNSET
        ]
        for (teachers, teacher), line in panel.groupby(["teachers", "teacher"], sort=False):
            stat = line.groupby("episode")["reward"].agg(["mean", "min", "max", "count"])
            label = teacher if teachers == teacher else f"{teacher} (in {teachers})"
            n = int(stat["count"].max())
            (drawn,) = ax.plot(stat.index, stat["mean"], label=f"{label} (n={n})", lw=1.6)
            ax.fill_between(
                stat.index, stat["min"], stat["max"], color=drawn.get_color(), alpha=0.2, lw=0
            )
        ax.set_title(", ".join(title), fontsize=10)
        ax.set_xlabel("episode")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylabel("total reward")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    fig.suptitle("reward per episode: mean over seeds, band = min-max", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def write_results(
    folder: Path,
    table: pd.DataFrame,
    summary: pd.DataFrame,
    episodes: pd.DataFrame,
    points: Sequence[SweepPoint],
) -> dict[str, Path]:
    """Write ``results.parquet``, ``results.csv``, ``summary.csv`` and ``reward.png``.

    Files are written to a temporary name and renamed, so a reader never sees half a table.
    """
    import os

    files = {
        "results.parquet": folder / "results.parquet",
        "results.csv": folder / "results.csv",
        "summary.csv": folder / "summary.csv",
    }
    writers = {
        "results.parquet": lambda p: _for_parquet(table).to_parquet(p, index=False),
        "results.csv": lambda p: table.to_csv(p, index=False),
        "summary.csv": lambda p: summary.to_csv(p, index=False),
    }
    from edlc.record.output import atomic_path

    for key, target in files.items():
        with atomic_path(target, fsync=False) as tmp:  # temp names of their own: no collisions
            writers[key](tmp)
    png = folder / "reward.png"
    tmp_png = folder / f".reward.{os.getpid()}-{os.urandom(2).hex()}.tmp.png"
    try:
        if plot_rewards(episodes, points, tmp_png):
            os.replace(tmp_png, png)
            files["reward.png"] = png
    finally:
        tmp_png.unlink(missing_ok=True)
    return files


def _for_parquet(table: pd.DataFrame) -> pd.DataFrame:
    """Parameter columns may mix types across points (``0`` and ``0.05``): make them uniform."""
    import pandas as pd

    out = table.copy()
    for col in out.columns:
        if out[col].dtype == object:
            kinds = {
                type(v)
                for v in out[col]
                if v is not None and not (isinstance(v, float) and math.isnan(v))
            }
            if kinds <= {int, float} and kinds:
                out[col] = pd.to_numeric(out[col])
            elif len(kinds) > 1 or not kinds <= {str}:
                out[col] = out[col].map(lambda v: None if v is None else str(v))
    return out
