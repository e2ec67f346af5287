"""Reproduce the seed paper's experiments (Figs. 5-7) over 3 seeds, through the sweep machinery.

Runs ``datasets/sweeps/paper.toml`` (per scenario and seed: one recording with a swarm per
teacher - oracle, dp, dp-red, dp-black -, the mix of dp-red and dp-black, and on
paper-catastrophic the original code's robot rules) on a local process pool, a local Dask cluster
or a running one, then draws the figures from the recordings' episode rewards:

* ``fig5-static.png``, ``fig6-catastrophic.png``, ``fig7-gradual.png``: reward per episode, mean
  over the seeds and the min-max band, damage marked;
* ``fig6-original-rules.png``: the oracle and ``dp`` under the original robot rules;
* ``paper-table.md``: block means (episodes 1-10, 11-25, 26-30, 31-100) with their spread over
  the seeds, and the checks of the paper's claims.

A sweep resumes: recorded points are skipped, so a second call only redraws.

Usage::

    python examples/paper.py                          # 2 local workers
    python examples/paper.py --dask-local 2           # a local Dask cluster
    python examples/paper.py --scheduler tcp://head:8786
    python examples/paper.py --figures docs/figures   # where the PNGs and the table go
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from edlc.lifecycle.sweep import Backend, load_sweep, run_sweep

SPEC = Path(__file__).resolve().parent.parent / "datasets" / "sweeps" / "paper.toml"
BLOCKS = ((1, 10), (11, 25), (26, 30), (31, 100))
FIGURES = {
    "paper-static": ("fig5-static.png", "Fig. 5: static world"),
    "paper-catastrophic": ("fig6-catastrophic.png", "Fig. 6: catastrophic change after ep. 25"),
    "paper-gradual": ("fig7-gradual.png", "Fig. 7: gradual change every 10 episodes"),
}
DAMAGE = {"paper-static": [], "paper-catastrophic": [25], "paper-gradual": list(range(10, 101, 10))}
COLOURS = {
    "oracle": "tab:blue",
    "dp": "tab:gray",
    "dp-red": "tab:red",
    "dp-black": "black",
    "mix": "tab:green",
    "oracle (original rules)": "tab:blue",
    "dp (original rules)": "tab:gray",
}


def curves(episodes: pd.DataFrame) -> pd.DataFrame:
    """Episode rewards by scenario, curve (teacher, ``mix``, ``... (original rules)``) and seed."""
    frame = episodes.copy()
    original = frame["name"].str.contains("students.fallback-first")
    frame["curve"] = frame["teacher"]
    frame.loc[original, "curve"] = frame.loc[original, "teacher"] + " (original rules)"
    mixed = frame["mix"].astype(str) == "True"
    # a mixed swarm's rows: each teacher's share, and the swarm's total ("dp-red+dp-black")
    total = frame[mixed & frame["teacher"].str.contains("+", regex=False)].assign(curve="mix")
    return pd.concat([frame[~mixed], total], ignore_index=True)[
        ["scenario", "curve", "seed", "episode", "reward"]
    ]


def block_table(data: pd.DataFrame) -> pd.DataFrame:
    """Mean reward (millions) per block of episodes: mean and std over the seeds."""
    rows = []
    for (scenario, curve), part in data.groupby(["scenario", "curve"], sort=False):
        row: dict[str, object] = {"scenario": scenario, "curve": curve}
        for lo, hi in BLOCKS:
            inside = part[(part["episode"] >= lo) & (part["episode"] <= hi)]
            per_seed = inside.groupby("seed")["reward"].mean() / 1e6
            row[f"{lo}-{hi}"] = f"{per_seed.mean():.2f} ± {per_seed.std(ddof=0):.2f}"
        rows.append(row)
    return pd.DataFrame(rows)


def claims(data: pd.DataFrame) -> dict[str, object]:
    """The figures behind the paper's claims, per seed (rewards in millions)."""

    def series(scenario: str, curve: str) -> dict[int, np.ndarray]:
        part = data[(data["scenario"] == scenario) & (data["curve"] == curve)]
        return {
            int(seed): g.sort_values("episode")["reward"].to_numpy() / 1e6
            for seed, g in part.groupby("seed")
        }

    out: dict[str, object] = {}
    cat = {c: series("paper-catastrophic", c) for c in ("oracle", "dp-red", "dp-black")}
    for c, by_seed in cat.items():
        out[f"catastrophic {c}: mean 16-25 / worst 26-35 / episodes until back"] = {
            seed: (round(r[15:25].mean(), 2), round(r[25:35].min(), 2), _back(r))
            for seed, r in by_seed.items()
        }
    grad = {c: series("paper-gradual", c) for c in ("oracle", "dp-red", "dp-black", "mix")}
    out["gradual mean 31-100 (oracle, dp-red, dp-black, mix)"] = {
        seed: tuple(round(grad[c][seed][30:].mean(), 2) for c in grad) for seed in grad["oracle"]
    }
    static = {c: series("paper-static", c) for c in ("oracle", "dp", "dp-red", "dp-black")}
    out["static: first episode within 5% of the oracle's mean (dp, dp-red, dp-black)"] = {
        seed: tuple(
            _reach(static[c][seed], static["oracle"][seed].mean())
            for c in ("dp", "dp-red", "dp-black")
        )
        for seed in static["oracle"]
    }
    original = series("paper-catastrophic", "oracle (original rules)")
    out["original rules: stale oracle mean 31-100"] = {
        seed: round(r[30:].mean(), 2) for seed, r in original.items()
    }
    original_dp = series("paper-catastrophic", "dp (original rules)")
    out["original rules: dp episodes until back after the catastrophe"] = {
        seed: _back(r) for seed, r in original_dp.items()
    }
    return out


def _back(rewards: np.ndarray, damage_after: int = 25) -> int | None:
    """Episodes after the damage until the reward is back within 10% of its level before."""
    level = rewards[damage_after - 10 : damage_after].mean()
    for k, r in enumerate(rewards[damage_after:], start=1):
        if r >= 0.9 * level:
            return k
    return None


def _reach(rewards: np.ndarray, plateau: float) -> int | None:
    for k, r in enumerate(rewards, start=1):
        if r >= 0.95 * plateau:
            return k
    return None


def draw(data: pd.DataFrame, folder: Path) -> list[Path]:
    """Figs. 5-7 (and the original rules' Fig. 6) as PNGs in ``folder``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    panels = [(s, f, t, False) for s, (f, t) in FIGURES.items()]
    panels.append(
        (
            "paper-catastrophic",
            "fig6-original-rules.png",
            "Fig. 6 with the original robot rules",
            True,
        )
    )
    for scenario, filename, title, original in panels:
        part = data[data["scenario"] == scenario]
        chosen = part["curve"].str.endswith("(original rules)") == original
        if original:
            chosen |= part["curve"].isin(["oracle", "dp"])
        part = part[chosen]
        if part.empty:
            continue
        fig, ax = plt.subplots(figsize=(8, 4.2))
        for curve, line in part.groupby("curve", sort=False):
            stat = line.groupby("episode")["reward"].agg(["mean", "min", "max"]) / 1e6
            seeds = line["seed"].nunique()
            dashed = original and not curve.endswith("(original rules)")
            ax.plot(
                stat.index,
                stat["mean"],
                label=f"{curve} (n={seeds})",
                color=COLOURS.get(curve),
                lw=1.1 if dashed else 1.6,
                ls="--" if dashed else "-",
            )
            ax.fill_between(
                stat.index, stat["min"], stat["max"], color=COLOURS.get(curve), alpha=0.15, lw=0
            )
        for i, after in enumerate(DAMAGE[scenario]):
            ax.axvline(
                after + 0.5, color="tab:orange", lw=0.8, ls=":", label="damage" if i == 0 else None
            )
        ax.set_title(f"{title} - mean over seeds, band = min-max", fontsize=10)
        ax.set_xlabel("episode")
        ax.set_ylabel("reward per episode (millions)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        path = folder / filename
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


def main() -> None:
    """Run the sweep, then write the figures and the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--output", type=Path, default=None, help="recordings (default runs/paper)")
    parser.add_argument("--figures", type=Path, default=Path("runs/paper/figures"))
    parser.add_argument("--workers", type=int, default=2, help="local process pool size")
    parser.add_argument("--dask-local", type=int, default=None, help="local Dask cluster size")
    parser.add_argument("--scheduler", default=None, help="address of a running Dask scheduler")
    args = parser.parse_args()
    sweep = load_sweep(SPEC, output=args.output)
    if args.scheduler:
        backend = Backend.dask(args.scheduler)
    elif args.dask_local:
        backend = Backend.dask(local=args.dask_local)
    else:
        backend = Backend.pool(args.workers)
    result = run_sweep(sweep, backend)
    print(f"sweep: {result.counts()} in {result.wall_seconds:.0f} s ({result.backend})")
    from edlc.lifecycle.sweep.results import collect

    _, episodes = collect(sweep, result.outcomes)
    data = curves(episodes)
    args.figures.mkdir(parents=True, exist_ok=True)
    for path in draw(data, args.figures):
        print(f"wrote {path}")
    table = block_table(data)
    text = "| scenario | curve | " + " | ".join(f"ep {lo}-{hi}" for lo, hi in BLOCKS) + " |\n"
    text += "|---|---|" + "---|" * len(BLOCKS) + "\n"
    for row in table.itertuples(index=False):
        text += "| " + " | ".join(str(v) for v in row) + " |\n"
    found = claims(data)
    text += "\n```\n" + json.dumps(found, indent=1, default=str) + "\n```\n"
    (args.figures / "paper-table.md").write_text(text, encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main()
