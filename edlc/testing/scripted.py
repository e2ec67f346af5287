"""Scripted leaves for XBT engine tests: every leaf replays a per-agent script.

Shipped like ``py_trees.tests``, so users can tick-table their own trees on both engines.

A :class:`ScriptWorld` is both a :class:`~edlc.xbt.state.BatchedContext` (for the batched
evaluator) and the home of per-agent views (:class:`AgentView`, the reference states). Each leaf
name has per-agent scripts of length ``L`` and a per-agent call counter; call ``n`` of agent ``i``
returns entry ``(n + arg) % L`` (``arg`` = 0 except for templates under external choices).
``virtual()`` copies the counters, so virtual calls never advance the real scripts.

The same script has a reference form and a batched form, registered under the same name.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from edlc.xbt.leaves import LeafRegistry
from edlc.xbt.nodes import (
    Action,
    Condition,
    ExternalChoice,
    Node,
    QChoice,
    Result,
    Status,
    Until,
    When,
    iter_nodes,
)

REWARDS = np.array([0.0, 0.1, -0.7, 1.3, 2.0, -0.25, 3.7])

# leaf roles: what a name is used as in a tree
ACTION, ACTION_ARG, CONDITION, CONDITION_ARG, GENERATOR, KEY = (
    "action",
    "action_arg",
    "condition",
    "condition_arg",
    "generator",
    "key",
)
KIND = {
    ACTION: "action",
    ACTION_ARG: "action",
    CONDITION: "condition",
    CONDITION_ARG: "condition",
    GENERATOR: "generator",
    KEY: "key",
}


def leaf_roles(tree: Node) -> dict[str, str]:
    """The role of every leaf name used in a tree (names must not be reused across roles)."""
    roles: dict[str, str] = {}

    def put(name: str, role: str) -> None:
        assert roles.setdefault(name, role) == role, f"{name} used as {roles[name]} and {role}"

    for _, node in iter_nodes(tree):
        if isinstance(node, ExternalChoice | QChoice):
            child = node.child
            assert isinstance(child, Action | Condition), "a choice template is a leaf"
            put(child.leaf, ACTION_ARG if isinstance(child, Action) else CONDITION_ARG)
            put(node.generate, GENERATOR)
            if isinstance(node, QChoice):
                put(node.key, KEY)
        elif isinstance(node, When | Until):
            put(node.condition, CONDITION)
    for _, node in iter_nodes(tree):
        if isinstance(node, Action) and node.leaf not in roles:
            put(node.leaf, ACTION)
        elif isinstance(node, Condition) and node.leaf not in roles:
            put(node.leaf, CONDITION)
    return roles


class ScriptWorld:
    """Per-agent scripts for leaf names, with call counters (see module docstring).

    Attributes:
        status: ``name -> int8[N, L]`` (actions).
        reward: ``name -> float64[N, L]`` (actions).
        truth: ``name -> bool[N, L]`` (conditions).
        cands: ``name -> (int64[N, L, M], int64[N, L])`` candidates and their counts (generators).
        keys: ``name -> int64[N, L]`` (keys).
        calls: ``name -> int64[N]`` call counters.
        cycle: Wrap around at the end of a script (else running past it is an error).
    """

    def __init__(self, n_agents: int, cycle: bool = True) -> None:
        self.n_agents = n_agents
        self.cycle = cycle
        self.is_virtual = False
        self.status: dict[str, np.ndarray] = {}
        self.reward: dict[str, np.ndarray] = {}
        self.truth: dict[str, np.ndarray] = {}
        self.cands: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.keys: dict[str, np.ndarray] = {}
        self.calls: dict[str, np.ndarray] = {}
        self.length: dict[str, int] = {}
        self.use_arg = cycle  # explicit scripts ignore the template arg (and log it instead)
        self.args: dict[str, list[list[Any]]] = {}

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def random(
        cls, roles: Mapping[str, str], n_agents: int, seed: int, length: int = 7, max_cands: int = 4
    ) -> ScriptWorld:
        """Random scripts for every name (RUNNING frequent, rewards not exactly representable)."""
        rng = np.random.default_rng(seed)
        w = cls(n_agents)
        shape = (n_agents, length)
        for name, role in roles.items():
            w.calls[name] = np.zeros(n_agents, np.int64)
            w.length[name] = length
            if role in (ACTION, ACTION_ARG):
                statuses = rng.choice([1, 2, 3], size=shape, p=[0.4, 0.3, 0.3])
                w.status[name] = statuses.astype(np.int8)
                w.reward[name] = rng.choice(REWARDS, size=shape)
            elif role in (CONDITION, CONDITION_ARG):
                w.truth[name] = rng.random(shape) < rng.uniform(0.2, 0.8)
            elif role == GENERATOR:
                values = rng.integers(0, 6, size=(*shape, max_cands))
                counts = rng.integers(0, max_cands + 1, size=shape)
                w.cands[name] = (values, counts)
            elif role == KEY:
                w.keys[name] = rng.integers(0, 3, size=shape)
        return w

    @classmethod
    def from_lists(
        cls,
        scripts: Mapping[str, list[Any]],
        n_agents: int = 1,
        keys: Mapping[str, list[int]] | None = None,
    ) -> ScriptWorld:
        """Explicit scripts, the same for every agent, not cycling.

        An action's script is a list of rewards (SUCCEEDED), Status values, or (Status, reward)
        pairs; a condition's a list of bools; a generator's a list of candidate lists (the role is
        inferred from the first entry); ``keys`` holds the q_choice key scripts (lists of ints).
        """
        w = cls(n_agents, cycle=False)
        for name, script in (keys or {}).items():
            w.calls[name] = np.zeros(n_agents, np.int64)
            w.length[name] = len(script)
            w.keys[name] = np.tile(np.array(script, np.int64), (n_agents, 1))
        for name, script in scripts.items():
            w.calls[name] = np.zeros(n_agents, np.int64)
            w.length[name] = max(len(script), 1)
            first = script[0] if script else 0.0
            if isinstance(first, bool | np.bool_):
                w.truth[name] = np.tile(np.array(script, bool), (n_agents, 1))
            elif isinstance(first, list):
                width = max([len(c) for c in script] + [1])
                values = np.zeros((len(script), width), np.int64)
                for j, c in enumerate(script):
                    values[j, : len(c)] = c
                counts = np.array([len(c) for c in script], np.int64)
                w.cands[name] = (
                    np.tile(values, (n_agents, 1, 1)),
                    np.tile(counts, (n_agents, 1)),
                )
            else:
                pairs = [_pair(x) for x in script]
                w.status[name] = np.tile(np.array([p[0] for p in pairs], np.int8), (n_agents, 1))
                w.reward[name] = np.tile(np.array([p[1] for p in pairs], float), (n_agents, 1))
        return w

    def virtual(self) -> ScriptWorld:
        """A copy with its own counters: its calls never advance this world's scripts."""
        w = copy.copy(self)
        w.calls = {k: v.copy() for k, v in self.calls.items()}
        w.args = {k: [list(x) for x in v] for k, v in self.args.items()}
        w.is_virtual = True
        return w

    def agent(self, i: int) -> AgentView:
        """The reference state of agent ``i``."""
        return AgentView(self, i)

    # -- script access ---------------------------------------------------------------------------
    def _cols(self, name: str, agents: np.ndarray, args: Any = 0) -> np.ndarray:
        assert len(agents) > 0, "leaves are never called with an empty agents array"
        assert np.all(np.diff(agents) > 0), "agents arrive sorted"
        n = self.calls[name][agents]
        self.calls[name][agents] = n + 1
        length = self.length[name]
        if not self.use_arg:
            if not isinstance(args, int):
                log = self.args.setdefault(name, [[] for _ in range(self.n_agents)])
                pairs = zip(np.asarray(agents).tolist(), np.asarray(args).tolist(), strict=True)
                for a, x in pairs:
                    log[a].append(x)
            args = 0
        col = n + args
        if not self.cycle and np.any(col >= length):
            raise AssertionError(f"script of {name!r} exhausted")
        return col % length

    def act(self, name: str, agents: np.ndarray, args: Any = 0) -> tuple[np.ndarray, np.ndarray]:
        """The next scripted ``(status, reward)`` of an action leaf for these agents."""
        col = self._cols(name, agents, args)
        return self.status[name][agents, col], self.reward[name][agents, col]

    def test(self, name: str, agents: np.ndarray, args: Any = 0) -> np.ndarray:
        """The next scripted truth value of a condition leaf for these agents."""
        return self.truth[name][agents, self._cols(name, agents, args)]

    def generate(self, name: str, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The next scripted candidate lists of a generator leaf (CSR offsets, values)."""
        values, counts = self.cands[name]
        col = self._cols(name, agents)
        c = counts[agents, col]
        offsets = np.concatenate(([0], np.cumsum(c))).astype(np.int64)
        flat = [values[a, j, :m] for a, j, m in zip(agents, col, c, strict=True)]
        return offsets, np.concatenate(flat).astype(np.int64) if flat else np.zeros(0, np.int64)

    def key(self, name: str, agents: np.ndarray) -> np.ndarray:
        """The next scripted q_choice key for these agents."""
        return self.keys[name][agents, self._cols(name, agents)]


def _pair(x: Any) -> tuple[int, float]:
    if isinstance(x, tuple):
        return int(x[0]), float(x[1])
    if isinstance(x, Status):
        return int(x), 0.0
    return int(Status.SUCCEEDED), float(x)


class AgentView:
    """Reference state of one agent of a :class:`ScriptWorld`."""

    __slots__ = ("i", "world")

    def __init__(self, world: ScriptWorld, i: int) -> None:
        self.world, self.i = world, i

    def virtual(self) -> AgentView:
        """This agent's view of a virtual copy of the world (its scripts do not advance)."""
        return AgentView(self.world.virtual(), self.i)


def _one(i: int) -> np.ndarray:
    return np.array([i], np.int64)


def registry_for(roles: Mapping[str, str], batched: Iterable[str] | None = None) -> LeafRegistry:
    """A registry with the reference form of every name and the batched form of ``batched``."""
    reg = LeafRegistry()
    batched_names = set(roles) if batched is None else set(batched)
    for name, role in roles.items():
        ref, bat = _forms(name, role)
        reg.add(KIND[role], name, ref, batched=bat if name in batched_names else None)  # type: ignore[arg-type]
    return reg


def _forms(name: str, role: str) -> tuple[Any, Any]:
    if role == ACTION:
        return (
            lambda s: _result(s.world.act(name, _one(s.i))),
            lambda w, agents: w.act(name, agents),
        )
    if role == ACTION_ARG:
        return (
            lambda s, arg: _result(s.world.act(name, _one(s.i), np.array([arg]))),
            lambda w, agents, args: w.act(name, agents, args),
        )
    if role == CONDITION:
        return (
            lambda s: bool(s.world.test(name, _one(s.i))[0]),
            lambda w, agents: w.test(name, agents),
        )
    if role == CONDITION_ARG:
        return (
            lambda s, arg: bool(s.world.test(name, _one(s.i), np.array([arg]))[0]),
            lambda w, agents, args: w.test(name, agents, args),
        )
    if role == GENERATOR:
        return (
            lambda s: s.world.generate(name, _one(s.i))[1].tolist(),
            lambda w, agents: w.generate(name, agents),
        )
    return (lambda s: int(s.world.key(name, _one(s.i))[0]), lambda w, agents: w.key(name, agents))


def _result(out: tuple[np.ndarray, np.ndarray]) -> Result:
    return Result(Status(int(out[0][0])), float(out[1][0]))


def run_both(
    tree: Node,
    scripts: Mapping[str, list[Any]],
    ticks: int,
    keys: Mapping[str, list[int]] | None = None,
    n_batched: int = 3,
    seed: int | None = None,
) -> tuple[list[tuple[Status, float]], ScriptWorld]:
    """Tick ``tree`` on both engines with scripted leaves; assert they agree tick by tick.

    The reference interpreter runs one agent, the batched evaluator ``n_batched`` agents with the
    same scripts (1 when ``seed`` is given, so both draw the same random block).

    Returns:
        The reference ``(status, reward)`` per tick and the reference world.
    """
    from edlc.xbt.batched import BatchedEvaluator
    from edlc.xbt.reference import Interpreter

    roles = leaf_roles(tree)
    registry = registry_for(roles)
    if seed is not None:  # one agent each, so both draw the same random block
        n_batched = 1
    w_ref = ScriptWorld.from_lists(scripts, 1, keys)
    w_bat = ScriptWorld.from_lists(scripts, n_batched, keys)
    rng = (lambda: np.random.default_rng(seed)) if seed is not None else (lambda: None)
    ref = Interpreter(tree, registry, rng())
    bat = BatchedEvaluator(tree, registry, n_batched, rng())
    out = []
    for tick in range(ticks):
        status, reward = ref.tick(w_ref.agent(0))
        out.append((status, reward))
        bs, br = bat.tick(w_bat)
        assert bs.tolist() == [int(status)] * n_batched, f"batched status, tick {tick}"
        assert br.tolist() == [reward] * n_batched, f"batched reward, tick {tick}"
    return out, w_ref
