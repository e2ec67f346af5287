"""Batched vs reference XBT ticking on a rescue-shaped world: robot-ticks per second.

The tree is the rescue robot of the seed paper (Fig. 1/2, ``edlc/data/xbt/rescue.json``, 17 nodes):
a choice of four guarded branches (home: hand in + drop off; rescue: pick up; return: target home
+ move; explore: target a victim site + move), ``move`` an external choice over the edges out of
the robot's node (a CSR graph, ~5 out-edges per node), best next hop first. The world is a
structure of numpy arrays; every leaf has a batched form (a few numpy ops over the agent index
array) and a reference form (the same on one agent through ``ctx.agent(i)``). Moves over long
edges take two ticks (RUNNING), blocked nodes make a move fail (the next candidate is tried).

Usage: ``python benchmarks/xbt_batched.py [--ticks 200] [--sizes 50,1000,10000] [--profile]``.
Prints one JSON object on the last line.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import time

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from edlc.xbt import (
    Action,
    BatchedEvaluator,
    Choice,
    ExternalChoice,
    LeafRegistry,
    ReferenceSwarm,
    Result,
    Sequence,
    Status,
    When,
    make_evaluator,
)

S, F, R = int(Status.SUCCEEDED), int(Status.FAILED), int(Status.RUNNING)


def rescue_tree() -> Choice:
    """The rescue robot (same shape as ``edlc/data/xbt/rescue.json``)."""
    move = ExternalChoice("candidate_edges", Action("go"), name="move")
    return Choice(
        (
            When(
                "at_home",
                Sequence((Action("home_visit"), When("carrying", Action("drop_off")))),
                name="home",
            ),
            When("victim_located", Action("pick_up"), name="rescue"),
            When("carrying", Sequence((Action("target_home"), move)), name="return"),
            Sequence((Action("target_victim"), move), name="explore"),
        ),
        name="rescue-robot",
    )


class RescueWorld:
    """A batched context: robots on a random directed graph, all state in arrays."""

    def __init__(self, n_agents: int, n_nodes: int = 200, degree: int = 5, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        src = np.repeat(np.arange(n_nodes), degree)
        dst = (src + rng.integers(1, n_nodes, size=src.size)) % n_nodes
        w = rng.uniform(1.0, 10.0, size=src.size)
        graph = csr_matrix((w, (src, dst)), shape=(n_nodes, n_nodes))
        graph.sum_duplicates()
        self.offsets = graph.indptr.astype(np.int64)
        self.neighbours = graph.indices.astype(np.int64)
        self.weight = np.zeros((n_nodes, n_nodes))
        self.weight[src, dst] = w
        self.weight_flat = self.weight.reshape(-1)
        hops = shortest_path(graph, unweighted=True)
        self.dist = np.where(np.isfinite(hops), hops, 1e9)  # dist[a, b]: hops a -> b
        # ranked[t * n_edges + e]: the out-edge slots of each node re-ordered by hops to target t
        n_edges = len(self.neighbours)
        self.n_edges = n_edges
        ranked = np.empty((n_nodes, n_edges), np.int64)
        for v in range(n_nodes):
            lo, hi = self.offsets[v], self.offsets[v + 1]
            nb = self.neighbours[lo:hi]
            ranked[:, lo:hi] = nb[np.argsort(self.dist[nb].T, axis=1, kind="stable")]
        self.ranked = ranked.reshape(-1)
        self.degree = np.diff(self.offsets)
        self.blocked = rng.random(n_nodes) < 0.1
        self.blocked[0] = False
        self.n_nodes = n_nodes
        self.node = np.zeros(n_agents, np.int64)
        self.target = np.zeros(n_agents, np.int64)
        self.site = rng.integers(1, n_nodes, size=n_agents)
        self.carrying = np.zeros(n_agents, bool)
        self.progress = np.zeros(n_agents, np.int64)
        self.visits = np.zeros(n_agents, np.int64)
        self.is_virtual = False

    def agent(self, i: int) -> AgentView:
        """The per-robot view (reference leaves)."""
        return AgentView(self, i)

    def virtual(self) -> RescueWorld:
        """Not needed: the tree has no plan node."""
        raise NotImplementedError


class AgentView:
    """Reference state of one robot."""

    __slots__ = ("i", "w")

    def __init__(self, world: RescueWorld, i: int) -> None:
        self.w, self.i = world, i

    def virtual(self) -> AgentView:
        """Not needed: the tree has no plan node."""
        raise NotImplementedError


def registry() -> LeafRegistry:
    """Both forms of every rescue leaf."""
    reg = LeafRegistry()

    # conditions
    reg.add(
        "condition", "at_home", lambda s: s.w.node[s.i] == 0, batched=lambda w, a: w.node[a] == 0
    )
    reg.add(
        "condition",
        "carrying",
        lambda s: bool(s.w.carrying[s.i]),
        batched=lambda w, a: w.carrying[a],
    )

    def located(s):
        return s.w.node[s.i] == s.w.site[s.i] and not s.w.carrying[s.i]

    reg.add(
        "condition",
        "victim_located",
        located,
        batched=lambda w, a: (w.node[a] == w.site[a]) & ~w.carrying[a],
    )

    # actions
    def home_visit(s):
        s.w.visits[s.i] += 1
        return 0.0

    def home_visit_b(w, a):
        w.visits[a] += 1
        return np.full(len(a), S, np.int8), np.zeros(len(a))

    reg.add("action", "home_visit", home_visit, batched=home_visit_b)

    def drop_off(s):
        w, i = s.w, s.i
        w.carrying[i] = False
        w.site[i] = (w.site[i] * 7 + 3) % (w.n_nodes - 1) + 1
        return 10000.0

    def drop_off_b(w, a):
        w.carrying[a] = False
        w.site[a] = (w.site[a] * 7 + 3) % (w.n_nodes - 1) + 1
        return np.full(len(a), S, np.int8), np.full(len(a), 10000.0)

    reg.add("action", "drop_off", drop_off, batched=drop_off_b)

    def pick_up(s):
        s.w.carrying[s.i] = True
        return 10.0

    def pick_up_b(w, a):
        w.carrying[a] = True
        return np.full(len(a), S, np.int8), np.full(len(a), 10.0)

    reg.add("action", "pick_up", pick_up, batched=pick_up_b)

    def set_target(home):
        def ref(s):
            s.w.target[s.i] = 0 if home else s.w.site[s.i]
            return 0.0

        def bat(w, a):
            w.target[a] = 0 if home else w.site[a]
            return np.full(len(a), S, np.int8), np.zeros(len(a))

        return ref, bat

    for name, home in (("target_home", True), ("target_victim", False)):
        ref, bat = set_target(home)
        reg.add("action", name, ref, batched=bat)

    # move: candidates = out-neighbours, nearest (in hops) to the target first
    def candidates(s):
        w, i = s.w, s.i
        nb = w.neighbours[w.offsets[w.node[i]] : w.offsets[w.node[i] + 1]]
        return nb[np.argsort(w.dist[nb, w.target[i]], kind="stable")].tolist()

    def candidates_b(w, a):
        at = w.node[a]
        counts = w.degree[at]
        offsets = np.zeros(len(a) + 1, np.int64)
        np.cumsum(counts, out=offsets[1:])
        base = w.target[a] * w.n_edges + w.offsets[at] - offsets[:-1]
        return offsets, w.ranked[np.repeat(base, counts) + np.arange(offsets[-1])]

    reg.add("generator", "candidate_edges", candidates, batched=candidates_b)

    def go(s, nxt):
        w, i = s.w, s.i
        if w.blocked[nxt]:
            return Result(Status.FAILED, -1.0)
        cost = w.weight[w.node[i], nxt]
        if cost > 7.0 and w.progress[i] == 0:  # long edge: one more tick
            w.progress[i] = 1
            return Result(Status.RUNNING, -cost / 2)
        w.progress[i] = 0
        w.node[i] = nxt
        return Result(Status.SUCCEEDED, -cost / 2 if cost > 7.0 else -cost)

    def go_b(w, a, nxt):
        here = w.node[a]
        cost = w.weight_flat[here * w.n_nodes + nxt]
        blocked = w.blocked[nxt]
        long = cost > 7.0
        progress = w.progress[a]
        wait = long & (progress == 0) & ~blocked
        status = (1 + 2 * wait.view(np.int8) + blocked.view(np.int8)).astype(np.int8)  # S/R/F
        reward = cost * (0.5 * long - 1.0)
        w.progress[a] = progress * blocked + wait  # unchanged where blocked
        arrive = np.flatnonzero(~(blocked | wait))
        w.node[a[arrive]] = nxt[arrive]
        if blocked.any():
            reward[np.flatnonzero(blocked)] = -1.0
        return status, reward

    reg.add("action", "go", go, batched=go_b)
    return reg


def _rate(engine, world: RescueWorld, ticks: int, n: int, blocks: int = 5) -> tuple[float, float]:
    """(robot-ticks/s, total reward): the best of ``blocks`` timed blocks of ``ticks`` ticks.

    The machine is shared and noisy; noise only slows a block down, so the best block is the
    figure (medians are printed alongside by :func:`main`).
    """
    for _ in range(3):
        engine.tick(world)
    total, best, rates = 0.0, 0.0, []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(ticks):
            _, reward = engine.tick(world)
            total += float(reward.sum())
        rates.append(n * ticks / (time.perf_counter() - t0))
        best = max(best, rates[-1])
    _rate.median = float(np.median(rates))  # type: ignore[attr-defined]
    return best, total


def _same_results(n: int, ticks: int = 30) -> bool:
    tree, reg = rescue_tree(), registry()
    wa, wb = RescueWorld(n), RescueWorld(n)
    a, b = ReferenceSwarm(tree, reg, n), BatchedEvaluator(tree, reg, n)
    for _ in range(ticks):
        sa, ra = a.tick(wa)
        sb, rb = b.tick(wb)
        if not (np.array_equal(sa, sb) and np.array_equal(ra, rb)):
            return False
    return bool(np.array_equal(wa.node, wb.node))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=40, help="ticks per timed block (5 blocks)")
    parser.add_argument("--sizes", default="50,1000,10000")
    parser.add_argument(
        "--crossover", default="8,16,32,48,64,96,128", help="sizes timed for the auto threshold"
    )
    parser.add_argument("--profile", action="store_true", help="cProfile the batched run at 10k")
    args = parser.parse_args()
    tree, reg = rescue_tree(), registry()
    results: dict[str, object] = {"nodes": 17, "identical_50": _same_results(50)}
    for n in [int(x) for x in args.sizes.split(",")]:
        ref_ticks = max(1, min(args.ticks, 4000 // n))
        batched, reward_b = _rate(BatchedEvaluator(tree, reg, n), RescueWorld(n), args.ticks, n)
        batched_median = _rate.median  # type: ignore[attr-defined]
        reference, _ = _rate(ReferenceSwarm(tree, reg, n), RescueWorld(n), ref_ticks, n)
        reference_median = _rate.median  # type: ignore[attr-defined]
        auto_engine = make_evaluator(tree, reg, n)
        auto_ticks = ref_ticks if auto_engine.mode == "reference" else args.ticks
        auto, _ = _rate(auto_engine, RescueWorld(n), auto_ticks, n)
        results[str(n)] = {
            "batched_robot_ticks_per_s": round(batched),
            "batched_median": round(batched_median),
            "reference_robot_ticks_per_s": round(reference),
            "reference_median": round(reference_median),
            "auto_robot_ticks_per_s": round(auto),
            "auto_mode": auto_engine.mode,
            "speedup": round(batched / reference, 2),
            "mean_reward_per_robot_tick": round(reward_b / (n * args.ticks * 5), 3),
        }
        print(n, results[str(n)], flush=True)
    crossover = {}
    for n in [int(x) for x in args.crossover.split(",")]:
        ticks = max(5, 3000 // n)
        b, _ = _rate(BatchedEvaluator(tree, reg, n), RescueWorld(n), ticks, n, blocks=7)
        r, _ = _rate(ReferenceSwarm(tree, reg, n), RescueWorld(n), ticks, n, blocks=7)
        crossover[str(n)] = {"batched": round(b), "reference": round(r)}
    results["crossover"] = crossover
    print("crossover", crossover, flush=True)
    if args.profile:
        n = 10000
        engine, world = BatchedEvaluator(tree, reg, n), RescueWorld(n)
        prof = cProfile.Profile()
        prof.enable()
        _rate(engine, world, args.ticks, n, blocks=1)
        prof.disable()
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(14)
        print(out.getvalue())
    print(json.dumps(results))


if __name__ == "__main__":
    main()
