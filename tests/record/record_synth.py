"""A synthetic run for the record tests: every topic written with the Recorder, no world needed.

``write_run`` records the run and returns the expected rows of every topic, built row by row
(plain Python loops over what was written), independently of the reader's column-wise code.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from edlc.record import Recorder

DT_NS = 100_000_000  # 0.1 s per tick
TEACHERS = ("dp", "oracle")
NODE_IDS = ("root", "root/0", "root/0/home", "root/1/pickup", "root/2/move", "root/3/move")
REWARD_KINDS = ("move", "pickup", "dropoff", "failure")
MESSAGE_KINDS = ("plan_request", "plan", "report")
STATUSES = ("inactive", "succeeded", "failed", "running")


def _graph(rng: np.random.Generator, n_nodes: int) -> dict[str, Any]:
    m = 3 * n_nodes
    return {
        "node_x": rng.integers(0, 500, n_nodes).astype(float),
        "node_y": rng.integers(0, 500, n_nodes).astype(float),
        "edge_src": rng.integers(0, n_nodes, m).astype(np.int32),
        "edge_dst": rng.integers(0, n_nodes, m).astype(np.int32),
        "edge_cost": rng.random(m) * 100,
        "home": 0,
        "victim_sites": np.array([1, 2], dtype=np.int32),
    }


def write_run(
    path: Path,
    seed: int = 0,
    *,
    robots: int = 4,
    episodes: int = 3,
    ticks_per_episode: int = 6,
    on_flush: Callable[[int], None] | None = None,
    tick_delay: float = 0.0,
    **recorder_kw: Any,
) -> dict[str, list[dict[str, Any]]]:
    """Record a synthetic run; return the expected rows per topic.

    ``on_flush(last_tick)`` is called after the flush at the end of every episode;
    ``tick_delay`` sleeps after every tick (for the kill test).
    """
    rng = np.random.default_rng(seed)
    exp: dict[str, list[dict[str, Any]]] = {}

    def add(topic: str, row: dict[str, Any]) -> None:
        exp.setdefault(topic, []).append(row)

    config = {"scenario": "synthetic", "robots": robots, "episodes": episodes, "seed": seed}
    with Recorder(
        path,
        dt_ns=DT_NS,
        config=config,
        seed=seed,
        teacher_versions={"dp": "3", "oracle": "1"},
        design_digest="sha256:abc",
        versions={"edlc": "test"},
        **recorder_kw,
    ) as rec:
        rec.add_attachment("scenario.toml", f"seed = {seed}\n", "application/toml")
        rec.add_attachment("design.json", json.dumps({"root": "choice"}), "application/json")
        graph = _graph(rng, 8)
        tick = 0
        for ep in range(episodes):
            if ep in (0, 2):
                if ep:
                    graph = _graph(rng, 8)
                    rec.world_event(
                        tick,
                        episode=ep,
                        kind="catastrophic",
                        edges_removed=5,
                        edges_added=2,
                        cost_noise=0.5,
                    )
                    add(
                        "/world/events",
                        {
                            "tick": tick,
                            "episode": ep,
                            "kind": "catastrophic",
                            "edges_removed": 5,
                            "edges_added": 2,
                        },
                    )
                    add("/log", {"tick": tick, "level": "warning", "name": "world"})
                reason = "initial" if ep == 0 else "damage"
                rec.graph(tick, episode=ep, reason=reason, **graph)
                for k in range(len(graph["edge_src"])):
                    add(
                        "/world/graph",
                        {
                            "tick": tick,
                            "episode": ep,
                            "reason": reason,
                            "edge_src": int(graph["edge_src"][k]),
                            "edge_dst": int(graph["edge_dst"][k]),
                            "edge_cost": float(graph["edge_cost"][k]),
                        },
                    )
                for k in range(len(graph["node_x"])):
                    add(
                        "/world/graph#nodes",
                        {
                            "tick": tick,
                            "node": k,
                            "x": float(graph["node_x"][k]),
                            "y": float(graph["node_y"][k]),
                            "home": k == 0,
                            "victim_site": k in (1, 2),
                        },
                    )
            for _ in range(ticks_per_episode):
                for swarm in (0, 1):
                    st = {
                        "node": rng.integers(0, 8, robots).astype(np.int32),
                        "target": rng.integers(0, 8, robots).astype(np.int32),
                        "carrying": rng.random(robots) < 0.5,
                        "teacher": rng.integers(-1, 2, robots).astype(np.int32),
                        "reward": rng.normal(size=robots),
                        "activity": rng.integers(0, 4, robots).astype(np.int32),
                    }
                    extra = {}
                    if swarm == 1:  # a continuous-world swarm with positions and heading
                        extra = {
                            "x": rng.random(robots) * 10,
                            "y": rng.random(robots) * 10,
                            "heading": rng.random(robots) * 6,
                        }
                    rec.swarm_state(tick, episode=ep, swarm=swarm, **st, **extra)
                    x = extra.get("x", graph["node_x"][st["node"]])
                    y = extra.get("y", graph["node_y"][st["node"]])
                    rec.poses(tick, x, y, swarm=swarm)
                    topic = "/swarm/poses" if swarm == 0 else f"/swarm/{swarm}/poses"
                    for r in range(robots):
                        add(
                            "/swarm/state",
                            {
                                "tick": tick,
                                "episode": ep,
                                "swarm": swarm,
                                "robot": r,
                                **{k: v[r].item() for k, v in st.items()},
                                **{k: v[r].item() for k, v in extra.items()},
                            },
                        )
                        add(
                            topic,
                            {
                                "tick": tick,
                                "robot": r,
                                "x": float(np.float32(x[r])),
                                "y": float(np.float32(y[r])),
                                "z": 0.0,
                            },
                        )
                k = int(rng.integers(0, 3))
                if k:
                    ev = {
                        "robot": rng.integers(0, robots, k).astype(np.int32),
                        "kind": rng.integers(0, 4, k),
                        "value": rng.normal(size=k) * 10,
                    }
                    rec.rewards(tick, episode=ep, **ev)
                    for i in range(k):
                        add(
                            "/rewards",
                            {
                                "tick": tick,
                                "episode": ep,
                                "swarm": 0,
                                "robot": int(ev["robot"][i]),
                                "kind": REWARD_KINDS[ev["kind"][i]],
                                "value": float(ev["value"][i]),
                            },
                        )
                if tick % 3 == 0:
                    kinds = [MESSAGE_KINDS[i] for i in rng.integers(0, 3, 2)]
                    msg = {
                        "kind": kinds,
                        "sender": ["robot/1", "teacher/dp"],
                        "receiver": ["teacher/dp", "robot/1"],
                        "entries": rng.integers(0, 100, 2),
                        "corrupted": [0, 3],
                        "dropped": [1, 0],
                        "expected_reward": rng.normal(size=2),
                        "epsilon": [0.1, 0.2],
                        "samples": [5, 0],
                        "accepted": [True, False],
                    }
                    rec.messages(tick, episode=ep, **msg)
                    for i in range(2):
                        add(
                            "/messages",
                            {
                                "tick": tick,
                                "episode": ep,
                                "swarm": 0,
                                **{
                                    k: (v[i].item() if isinstance(v, np.ndarray) else v[i])
                                    for k, v in msg.items()
                                },
                            },
                        )
                nv = int(rng.integers(1, 4))
                tr = {
                    "node": rng.integers(0, len(NODE_IDS), nv),
                    "agent": rng.integers(0, robots, nv),
                    "status": rng.integers(0, 4, nv),
                    "reward": rng.normal(size=nv),
                }
                rec.xbt_trace(tick, episode=ep, node_ids=NODE_IDS, **tr)
                for i in range(nv):
                    add(
                        "/xbt/trace",
                        {
                            "tick": tick,
                            "episode": ep,
                            "swarm": 0,
                            "node": NODE_IDS[tr["node"][i]],
                            "agent": int(tr["agent"][i]),
                            "status": STATUSES[tr["status"][i]],
                            "reward": float(tr["reward"][i]),
                        },
                    )
                tick += 1
                if tick_delay:
                    time.sleep(tick_delay)
            end = tick - 1
            for t_i, teacher in enumerate(TEACHERS):
                reward = float(rng.normal() * 100)
                rec.episode_summary(
                    end,
                    episode=ep,
                    teacher=teacher,
                    reward=reward,
                    epsilon=0.1 * t_i,
                    model_error=0.5,
                    samples=10 + ep,
                    failures=ep,
                    robots=robots,
                    deliveries=2 * ep,
                )
                add(
                    "/episodes",
                    {
                        "episode": ep,
                        "tick": end,
                        "swarm": 0,
                        "teacher": teacher,
                        "reward": reward,
                        "samples": 10 + ep,
                        "deliveries": 2 * ep,
                    },
                )
            model = _graph(rng, 8)
            rec.teacher_model(
                end,
                episode=ep,
                teacher="dp",
                version="3",
                epsilon=0.1,
                edge_src=model["edge_src"],
                edge_dst=model["edge_dst"],
                edge_cost=model["edge_cost"],
                model_error=0.25,
            )
            for k in range(len(model["edge_src"])):
                add(
                    "/teachers/dp/model",
                    {
                        "tick": end,
                        "episode": ep,
                        "teacher": "dp",
                        "version": "3",
                        "edge_src": int(model["edge_src"][k]),
                        "edge_dst": int(model["edge_dst"][k]),
                        "edge_cost": float(model["edge_cost"][k]),
                    },
                )
            rec.log(end, f"episode {ep} done", level="info")
            add("/log", {"tick": end, "level": "info", "name": "edlc"})
            rec.flush()
            if on_flush is not None:
                on_flush(end)
    return exp
