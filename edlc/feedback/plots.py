"""PNG plots of a report (matplotlib, Agg; no pyplot, so no global state is touched).

* :func:`reward_plot`: total reward per episode per teacher, as Figs. 5-7 of the seed paper,
  with the damage events marked and each recovery point ringed.
* :func:`trust_plot`: mean trust of the students in each teacher, and each teacher's share of
  the accepted plans, per episode.
* :func:`epsilon_plot`: each teacher's epsilon and model error per episode.
* :func:`combined_reward_plot`: the reward curves of several runs in one figure.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from edlc.feedback.metrics import RunMetrics

__all__ = [
    "combined_reward_plot",
    "epsilon_plot",
    "reward_plot",
    "teacher_color",
    "trust_plot",
    "write_plots",
]

_FIXED = {"oracle": "tab:blue", "dp": "tab:red", "dp-red": "tab:red", "dp-black": "black"}
_CYCLE = (
    "tab:green",
    "tab:orange",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "tab:gray",
)
_DPI = 100
_SIZE = (8.0, 4.5)


def teacher_color(name: str, index: int) -> str:
    """The colour of a teacher: the paper's (oracle blue, DP red, black DP black) or a cycle."""
    return _FIXED.get(name, _CYCLE[index % len(_CYCLE)])


def _figure(rows: int = 1, height: float = _SIZE[1]) -> tuple[Any, Any]:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(_SIZE[0], height), dpi=_DPI, layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:  # episodes are whole numbers: no 1.5, 2.5 ticks
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    return fig, axes


def _save(fig: Any, path: Path) -> Path:
    """Write the figure as ``path`` (PNG) and beside it as SVG, both without dates or salt.

    Each goes through a temporary file renamed over the old one: a complete plot is never
    replaced by a half-written one.
    """
    import matplotlib

    from edlc.record.output import atomic_path

    kept = "the report is not complete (its index.html was not written)"
    with atomic_path(path, fsync=False, kept=kept) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI, metadata={"Software": None})
    with (
        matplotlib.rc_context({"svg.hashsalt": "edlc", "svg.fonttype": "none"}),
        atomic_path(path.with_suffix(".svg"), fsync=False, kept=kept) as tmp,
    ):
        fig.savefig(tmp, format="svg", metadata={"Date": None})
    return path


def _mark_damage(ax: Any, m: RunMetrics, label: bool = True) -> None:
    for i, d in enumerate(m.damage.itertuples(index=False)):
        ax.axvline(
            d.after_episode + 0.5,
            color="0.4",
            linestyle=":",
            linewidth=1.2,
            label="damage" if label and i == 0 else None,
        )


def _teacher_series(m: RunMetrics, column: str) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
    out = []
    for i, name in enumerate(m.teachers):
        f = m.episodes[m.episodes["teacher"] == name].sort_values("episode")
        out.append((name, i, f["episode"].to_numpy(), f[column].to_numpy(np.float64)))
    return out


def reward_plot(m: RunMetrics, path: Path) -> Path:
    """Total reward per episode per teacher (and per mixed swarm), damage marked.

    Args:
        m: The run's metrics.
        path: The PNG to write.

    Returns:
        ``path``.
    """
    fig, (ax,) = _figure()
    for name, i, x, y in _teacher_series(m, "reward"):
        ax.plot(x, y, color=teacher_color(name, i), linewidth=1.6, label=name)
    mixed = {
        int(s): v["teachers"] for s, v in m.summary["swarms"].items() if len(v["teachers"]) > 1
    }
    for swarm, names in mixed.items():
        f = m.swarm_episodes[m.swarm_episodes["swarm"] == swarm]
        ax.plot(
            f["episode"],
            f["reward"],
            color="0.5",
            linestyle="--",
            linewidth=1.4,
            label=f"swarm {swarm} total ({'+'.join(names)})",
        )
    rec = m.recovery[(m.recovery["scope"] == "teacher") & m.recovery["recovered_episode"].notna()]
    for k, r in enumerate(rec.itertuples(index=False)):
        f = m.episodes[
            (m.episodes["teacher"] == r.teacher) & (m.episodes["episode"] == r.recovered_episode)
        ]
        i = m.teachers.index(r.teacher) if r.teacher in m.teachers else 0
        ax.plot(
            f["episode"],
            f["reward"],
            "o",
            markersize=9,
            markerfacecolor="none",
            color=teacher_color(r.teacher, i),
            label="recovered (90%)" if k == 0 else None,
        )
    _mark_damage(ax, m)
    ax.axhline(0.0, color="0.85", linewidth=0.8, zorder=0)
    ax.set_xlabel("episode")
    ax.set_ylabel("total reward per episode")
    ax.set_title(f"{m.name}: reward per episode ({m.summary.get('scenario') or '?'})")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def trust_plot(m: RunMetrics, path: Path) -> Path:
    """Mean trust per teacher and each teacher's share of accepted plans, per episode."""
    fig, (top, bottom) = _figure(2, 5.5)
    for name, i, x, y in _teacher_series(m, "trust"):
        top.plot(x, y, color=teacher_color(name, i), linewidth=1.6, label=name)
    for name, i, x, y in _teacher_series(m, "accepted_share"):
        bottom.plot(x, y, color=teacher_color(name, i), linewidth=1.6, label=name)
    for ax in (top, bottom):
        _mark_damage(ax, m, label=ax is top)
        ax.grid(True, alpha=0.3)
    top.set_ylabel("mean trust")
    top.set_title(f"{m.name}: students' trust in each teacher")
    top.legend(loc="best", fontsize="small")
    bottom.set_ylabel("share of accepted plans")
    bottom.set_ylim(-0.05, 1.05)
    bottom.set_xlabel("episode")
    return _save(fig, path)


def epsilon_plot(m: RunMetrics, path: Path) -> Path:
    """Epsilon (exploration) and model error per teacher per episode."""
    fig, (top, bottom) = _figure(2, 5.5)
    for name, i, x, y in _teacher_series(m, "epsilon"):
        top.plot(x, y, color=teacher_color(name, i), linewidth=1.6, label=name)
    labelled = False
    for name, i, x, y in _teacher_series(m, "model_error"):
        finite, color = np.isfinite(y), teacher_color(name, i)
        bottom.plot(x[finite], y[finite], color=color, linewidth=1.6, marker=".", label=name)
        inf = np.isinf(y)
        if inf.any():  # an infinite error (e.g. failed moves): a mark at the top edge
            bottom.plot(
                x[inf],
                np.full(inf.sum(), 0.96),
                linestyle="none",
                marker="^",
                color=color,
                transform=bottom.get_xaxis_transform(),
            )
            labelled = True
    if labelled:
        bottom.plot([], [], linestyle="none", marker="^", color="0.4", label="infinite (top edge)")
    for ax in (top, bottom):
        _mark_damage(ax, m, label=ax is top)
        ax.grid(True, alpha=0.3)
    top.set_ylabel("epsilon")
    top.set_title(f"{m.name}: exploration and model error")
    top.legend(loc="best", fontsize="small")
    bottom.set_ylabel("model error")
    if labelled:
        bottom.legend(loc="best", fontsize="small")
    bottom.set_xlabel("episode")
    return _save(fig, path)


def combined_reward_plot(metrics: Sequence[RunMetrics], path: Path) -> Path:
    """Reward per episode of every teacher of every run in one figure."""
    fig, (ax,) = _figure()
    styles = ("-", "--", "-.", ":")
    marked: set[int] = set()
    for k, m in enumerate(metrics):
        for name, i, x, y in _teacher_series(m, "reward"):
            ax.plot(
                x,
                y,
                color=teacher_color(name, i),
                linestyle=styles[k % len(styles)],
                linewidth=1.4,
                label=f"{m.name}: {name}",
            )
        for after in m.damage["after_episode"]:
            if int(after) not in marked:
                ax.axvline(
                    int(after) + 0.5,
                    color="0.4",
                    linestyle=":",
                    linewidth=1.2,
                    label=None if marked else "damage",
                )
                marked.add(int(after))
    ax.set_xlabel("episode")
    ax.set_ylabel("total reward per episode")
    ax.set_title("reward per episode, all runs")
    ax.legend(loc="best", fontsize="x-small")
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def write_plots(m: RunMetrics, out_dir: Path) -> dict[str, Path]:
    """Write the plots of one run into ``out_dir``; returns name -> PNG path."""
    return {
        "reward": reward_plot(m, out_dir / "reward.png"),
        "trust": trust_plot(m, out_dir / "trust.png"),
        "epsilon": epsilon_plot(m, out_dir / "epsilon.png"),
    }
