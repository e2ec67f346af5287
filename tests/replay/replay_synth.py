"""A small synthetic run for the replay tests, written with the real :class:`Recorder`.

Robots walk on a 3x3 grid (node 0 home, nodes 7 and 8 victim sites) for a few episodes: a robot
at a victim site picks a victim up, one carrying walks home and drops it off; every move costs
the edge length. Home visits produce plan requests, plans and reports; every episode ends with a
summary per teacher and a teacher model; the graph is damaged (two edges removed, still
connected) at the start of episode ``damage_episode``; every tick has an XBT trace. Episodes are
counted from 1, as ``edlc.experiment`` records them. Everything comes from one seeded
``numpy.random.Generator``: the same arguments give a byte-identical file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from edlc.codes import Activity, names
from edlc.record import Recorder

DT_NS = 500_000_000  # 0.5 s per tick
TEACHERS = ("dp", "oracle")
HOME, SITES = 0, (7, 8)
NODE_IDS = ("root", "root/0/home_visit", "root/1/pick_up", "root/2/move_home", "root/3/move")
IDLE, AT_HOME, RESCUE, RETURN, EXPLORE = Activity  # codes 0..4
ACTIVITY_NAMES_SYNTH = names(Activity)
DAMAGED = ((1, 4), (4, 5))  # undirected edges removed by the damage


@dataclass
class SynthRun:
    """What was written: enough facts for the tests to check against."""

    path: Path
    ticks: int
    episodes: int
    robots: int
    swarms: int
    graph_ticks: list[int] = field(default_factory=list)
    message_ticks: list[int] = field(default_factory=list)


def _grid() -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    xs = np.array([100.0 * (i % 3) for i in range(9)])
    ys = np.array([100.0 * (i // 3) for i in range(9)])
    pairs = []
    for i in range(9):
        if i % 3 < 2:
            pairs.append((i, i + 1))
        if i < 6:
            pairs.append((i, i + 3))
    return xs, ys, pairs


def _edges(pairs: list[tuple[int, int]], xs: np.ndarray, ys: np.ndarray) -> dict[str, np.ndarray]:
    src = np.array([a for a, b in pairs] + [b for a, b in pairs], dtype=np.int32)
    dst = np.array([b for a, b in pairs] + [a for a, b in pairs], dtype=np.int32)
    cost = np.hypot(xs[src] - xs[dst], ys[src] - ys[dst])
    return {"edge_src": src, "edge_dst": dst, "edge_cost": cost}


def write_synthetic_run(
    path: Path,
    *,
    seed: int = 0,
    robots: int = 4,
    episodes: int = 3,
    ticks: int = 8,
    swarms: int = 1,
    damage_episode: int = 2,
) -> SynthRun:
    """Record the synthetic run to ``path`` and return what was written."""
    rng = np.random.default_rng(seed)
    xs, ys, pairs = _grid()
    info = SynthRun(
        path=Path(path), ticks=episodes * ticks, episodes=episodes, robots=robots, swarms=swarms
    )
    config = {
        "scenario": "synthetic",
        "robots": robots,
        "episodes": episodes,
        "ticks": ticks,
        "teachers": list(TEACHERS),
        "seed": seed,
    }
    node = np.zeros((swarms, robots), dtype=np.int32)
    carrying = np.zeros((swarms, robots), dtype=bool)
    teacher = np.tile(np.arange(robots, dtype=np.int32) % len(TEACHERS), (swarms, 1))
    with Recorder(
        path,
        dt_ns=DT_NS,
        config=config,
        seed=seed,
        teacher_versions={"dp": "2", "oracle": "1"},
        versions={"edlc": "test"},
    ) as rec:
        rec.add_attachment("scenario.toml", f"seed = {seed}\n", "application/toml")
        tick = 0
        for ep in range(1, episodes + 1):  # episodes from 1, as edlc.experiment records them
            if ep in (1, damage_episode):
                if ep > 1:
                    pairs = [p for p in pairs if p not in DAMAGED]  # two edges are gone
                    rec.world_event(
                        tick,
                        episode=ep,
                        kind="catastrophic",
                        edges_removed=4,
                        edges_added=0,
                        cost_noise=0.0,
                    )
                rec.graph(
                    tick,
                    episode=ep,
                    reason="damage" if ep > 1 else "initial",
                    node_x=xs,
                    node_y=ys,
                    home=HOME,
                    victim_sites=np.array(SITES, np.int32),
                    **_edges(pairs, xs, ys),
                )
                info.graph_ticks.append(tick)
            nbrs = {
                i: [b for a, b in pairs if a == i] + [a for a, b in pairs if b == i]
                for i in range(9)
            }
            totals = np.zeros(len(TEACHERS))
            for _ in range(ticks):
                ev_robot, ev_kind, ev_value = [], [], []
                for s in range(swarms):
                    reward = np.zeros(robots)
                    activity = np.full(robots, EXPLORE, dtype=np.int32)
                    target = np.full(robots, SITES[0], dtype=np.int32)
                    for r in range(robots):
                        here = int(node[s, r])
                        if here == HOME and carrying[s, r]:
                            carrying[s, r] = False
                            reward[r] += 10000.0
                            activity[r] = AT_HOME
                            if s == 0:
                                ev_robot.append(r)
                                ev_kind.append("dropoff")
                                ev_value.append(10000.0)
                        elif here in SITES and not carrying[s, r] and rng.random() < 0.5:
                            carrying[s, r] = True
                            reward[r] += 10.0
                            activity[r] = RESCUE
                            if s == 0:
                                ev_robot.append(r)
                                ev_kind.append("pickup")
                                ev_value.append(10.0)
                        else:
                            choices = nbrs[here]
                            if not choices:
                                activity[r] = IDLE
                                continue
                            goal = HOME if carrying[s, r] else SITES[r % 2]
                            if rng.random() < 0.8:  # mostly toward the goal, sometimes anywhere
                                nxt = min(
                                    choices,
                                    key=lambda c, g=goal: (
                                        abs(xs[c] - xs[g]) + abs(ys[c] - ys[g]),
                                        c,
                                    ),
                                )
                            else:
                                nxt = int(choices[int(rng.integers(len(choices)))])
                            cost = float(np.hypot(xs[here] - xs[nxt], ys[here] - ys[nxt]))
                            node[s, r] = nxt
                            reward[r] -= cost
                            activity[r] = RETURN if carrying[s, r] else EXPLORE
                            target[r] = goal
                            if s == 0:
                                ev_robot.append(r)
                                ev_kind.append("move")
                                ev_value.append(-cost)
                    if s == 0:
                        np.add.at(totals, teacher[0], reward)
                    rec.swarm_state(
                        tick,
                        episode=ep,
                        swarm=s,
                        node=node[s],
                        target=target,
                        carrying=carrying[s],
                        teacher=teacher[s],
                        reward=reward,
                        activity=activity,
                    )
                    rec.poses(tick, xs[node[s]], ys[node[s]], swarm=s)
                rec.rewards(
                    tick,
                    episode=ep,
                    robot=np.array(ev_robot, np.int32),
                    kind=ev_kind,
                    value=np.array(ev_value),
                )
                at_home = np.flatnonzero(node[0] == HOME)
                if len(at_home):
                    senders, receivers, kinds = [], [], []
                    for r in at_home:
                        name = TEACHERS[int(teacher[0, r])]
                        senders += [f"robot/{r}", f"teacher/{name}", f"robot/{r}"]
                        receivers += [f"teacher/{name}", f"robot/{r}", f"teacher/{name}"]
                        kinds += ["plan_request", "plan", "report"]
                    n = len(kinds)
                    rec.messages(
                        tick,
                        episode=ep,
                        kind=kinds,
                        sender=senders,
                        receiver=receivers,
                        entries=rng.integers(0, 9, n),
                        corrupted=rng.integers(0, 2, n),
                        dropped=np.zeros(n, np.int64),
                        expected_reward=rng.normal(size=n) * 100,
                        epsilon=np.full(n, 0.1),
                        samples=rng.integers(0, 5, n),
                        accepted=rng.random(n) < 0.8,
                    )
                    info.message_ticks.append(tick)
                visits = rng.integers(1, len(NODE_IDS), robots)
                rec.xbt_trace(
                    tick,
                    episode=ep,
                    node_ids=NODE_IDS,
                    node=np.concatenate([np.zeros(robots, np.int64), visits]),
                    agent=np.tile(np.arange(robots), 2),
                    status=np.concatenate([np.full(robots, 3), rng.integers(1, 4, robots)]),
                    reward=np.zeros(2 * robots),
                )
                tick += 1
            end = tick - 1
            for t_i, name in enumerate(TEACHERS):
                rec.episode_summary(
                    end,
                    episode=ep,
                    teacher=name,
                    reward=float(totals[t_i]),
                    epsilon=0.5 / ep * (1 - t_i),
                    model_error=0.1 * t_i,
                    samples=3 * ep,
                    failures=ep - 1,
                    robots=robots,
                    deliveries=ep - 1,
                )
            rec.teacher_model(
                end,
                episode=ep,
                teacher="dp",
                version="2",
                epsilon=0.5 / ep,
                **_edges(pairs, xs, ys),
            )
            rec.log(end, f"episode {ep} done", level="info")
    return info
