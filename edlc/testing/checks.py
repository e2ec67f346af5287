"""Checks users run on their own leaves, worlds and runs (as Gymnasium ships ``check_env``).

* :func:`check_world`: the reference and batched forms of a world's leaves give the same statuses
  and rewards, tick by tick, for a tree (the engine differential test, for *your* leaves).
* :func:`check_determinism`: a run is a function of its config: two runs give the same MCAP bytes
  (and, with ``across_cpus``, so do runs with numpy's and libm's CPU dispatch restricted).
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import os
import subprocess
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from edlc.errors import EdlcError

__all__ = ["CheckError", "DeterminismReport", "check_determinism", "check_world"]


class CheckError(EdlcError):
    """A check found a difference (the message names the tick, agent or run that differs)."""


def check_world(
    ctx: Any,
    registry: Any,
    tree: Any,
    *,
    ticks: int = 20,
    seed: int = 0,
    between_ticks: Callable[[Any], None] | None = None,
) -> int:
    """Tick ``tree`` on copies of ``ctx`` with the reference and the batched engine; compare.

    Args:
        ctx: The world as the batched evaluator sees it (a ``BatchedContext`` with ``n_agents``
            agents and ``agent(i)`` views); it is deep-copied for each engine and not changed.
        registry: The :class:`~edlc.xbt.leaves.LeafRegistry` with both forms of every leaf.
        tree: The XBT (a node, e.g. from :func:`edlc.xbt.io.load_tree`).
        ticks: How many ticks to compare.
        seed: Seed of the engines' random generator (the same for both).
        between_ticks: Called on each copy after every tick (e.g. to advance the world).

    Returns:
        The number of agent-ticks compared.

    Raises:
        CheckError: On the first tick where an agent's status or reward differs.
    """
    from edlc.xbt import make_evaluator

    n = int(ctx.n_agents)
    worlds = {mode: copy.deepcopy(ctx) for mode in ("reference", "batched")}
    engines = {
        mode: make_evaluator(tree, registry, n, np.random.default_rng(seed), mode=mode)
        for mode in worlds
    }
    for tick in range(ticks):
        out = {mode: engines[mode].tick(worlds[mode]) for mode in worlds}
        (rs, rr), (bs, br) = out["reference"], out["batched"]
        bad = np.flatnonzero((rs != bs) | (rr.view(np.int64) != br.view(np.int64)))
        if bad.size:
            i = int(bad[0])
            raise CheckError(
                f"tick {tick}, agent {i}: reference gives ({int(rs[i])}, {rr[i]!r}), "
                f"batched gives ({int(bs[i])}, {br[i]!r})"
            )
        if between_ticks is not None:
            for w in worlds.values():
                between_ticks(w)
    return ticks * n


@dataclass(frozen=True)
class DeterminismReport:
    """What :func:`check_determinism` compared: the digest and the runs that gave it."""

    sha256: str
    size: int
    runs: tuple[str, ...]


def check_determinism(
    config: Any = "small",
    *,
    overrides: Mapping[str, Any] | None = None,
    teachers: Sequence[str] = ("dp",),
    repeats: int = 2,
    across_cpus: bool = False,
) -> DeterminismReport:
    """Run a config ``repeats`` times in memory and check the MCAP bytes are identical.

    Args:
        config: A :class:`~edlc.experiment.RunConfig`, or a scenario (preset name or TOML path)
            to build one from with ``overrides`` and ``teachers``.
        overrides: Scenario overrides (dotted keys), when ``config`` names a scenario.
        teachers: Teacher specs, when ``config`` names a scenario.
        repeats: Runs in this process (at least 2).
        across_cpus: Also run it in a subprocess per restricted-dispatch variant of this machine
            (:mod:`edlc.testing.dispatch`); needs ``config`` to be a scenario name or path.

    Returns:
        The digest and size of the recording and the runs compared.

    Raises:
        CheckError: If two runs differ (the message names them).
    """
    from edlc.experiment import RunConfig, run
    from edlc.sim.scenario import load_scenario

    spec: dict[str, Any] | None = None
    if not isinstance(config, RunConfig):
        spec = {
            "scenario": str(config),
            "overrides": dict(overrides or {}),
            "teachers": list(teachers),
        }
        config = RunConfig(
            scenario=load_scenario(spec["scenario"], spec["overrides"]), teachers=tuple(teachers)
        )
    digests: dict[str, str] = {}
    size = 0
    for i in range(max(2, int(repeats))):
        buffer = io.BytesIO()
        run(config, buffer)
        data = buffer.getvalue()
        size = len(data)
        digests[f"run {i + 1}"] = hashlib.sha256(data).hexdigest()
    if across_cpus:
        if spec is None:
            raise CheckError("across_cpus needs the config as a scenario name or path")
        from edlc.testing.dispatch import variants

        for variant in variants():
            digests[variant.name] = _digest_in_subprocess(spec, variant.env)
    first = next(iter(digests.values()))
    differ = [name for name, d in digests.items() if d != first]
    if differ:
        raise CheckError(
            f"not deterministic: {', '.join(differ)} differ from run 1 "
            f"({len(digests)} runs compared)"
        )
    return DeterminismReport(first, size, tuple(digests))


_CHILD = """
import hashlib, io, json, sys
from edlc.experiment import RunConfig, run
from edlc.sim.scenario import load_scenario
spec = json.loads(sys.argv[1])
buffer = io.BytesIO()
sc = load_scenario(spec["scenario"], spec["overrides"])
run(RunConfig(scenario=sc, teachers=tuple(spec["teachers"])), buffer)
print(hashlib.sha256(buffer.getvalue()).hexdigest())
"""


def _digest_in_subprocess(spec: Mapping[str, Any], env: Mapping[str, str]) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(spec)],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise CheckError(f"the run under {dict(env)} failed: {tail}")
    return proc.stdout.strip().splitlines()[-1]
