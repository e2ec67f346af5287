"""The EDLC cycle: deploy -> simulate -> report -> retrain -> gate, iterated, with a ledger.

One iteration (the run-time loop of the Ensemble Development Life Cycle closed through the
design-time loop, Fig. 4 of the seed paper):

1. **deploy**: the teacher's ``deployed`` version (the first iteration creates version 1 from the
   scenario, as a run would start it, if the registry has none);
2. **simulate** the scenario with ``NAME@deployed`` (the world is the scenario's world every
   iteration; the robots' seed is ``seed + iteration``, so runs differ but the world does not);
3. **report**: per-episode rewards of the run (early = the first ``early`` episodes);
4. **retrain** the teacher offline from the run's samples, starting from the deployed version,
   and register the result as a new version with alias ``candidate``;
5. **gate**: with ``gate``, simulate ``eval_episodes`` episodes on a held-out robot seed with the
   candidate and with the deployed version, and promote (deploy) the candidate only if its mean
   reward is at least the deployed one's; without ``gate`` the candidate is always promoted.

The ledger (one :class:`Iteration` per turn: versions, runs, metrics, decision) is returned and
written as JSON next to the runs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from edlc.experiment import RunResult
    from edlc.lifecycle.registry import Registry
    from edlc.sim.scenario import Scenario
    from edlc.teachers.base import TeacherSource

__all__ = ["Iteration", "run_cycle"]


@dataclass
class Iteration:
    """One turn of the cycle."""

    iteration: int
    deployed: str
    run: str
    reward_early: float
    reward_mean: float
    reward_last: float
    candidate: str
    decision: str
    eval_deployed: float | None = None
    eval_candidate: float | None = None
    retrain: dict[str, Any] = field(default_factory=dict)


def _mean(values: list[float]) -> float:
    return float(sum(values) / len(values)) if values else float("nan")


def _simulate(
    scenario: Scenario, spec: str, registry: TeacherSource, out: Path | None
) -> RunResult:
    from edlc.experiment import RunConfig, run

    return run(RunConfig(scenario=scenario, teachers=(spec,)), out, registry=registry)


def run_cycle(
    scenario: Scenario,
    *,
    teacher: str = "dp",
    kind: str = "dp",
    iterations: int = 3,
    gate: bool = False,
    eval_episodes: int = 5,
    early: int = 5,
    registry: Registry | str | os.PathLike[str] | None = None,
    out_dir: Path = Path("runs/cycle"),
    progress: Callable[[Iteration], None] | None = None,
) -> list[Iteration]:
    """Run the cycle; see the module docstring.

    Args:
        scenario: The scenario (its seed fixes the world for every iteration).
        teacher: Registry name of the teacher.
        kind: Teacher kind for version 1 when the registry has none.
        iterations: Turns of the cycle.
        gate: Promote a candidate only if it beats the deployed version on a held-out evaluation.
        eval_episodes: Episodes of each held-out evaluation.
        early: Episodes that count as "early" in the ledger.
        registry: The registry (default: the default registry).
        out_dir: Folder of the runs and the ledger.
        progress: Called after each iteration.
    """
    from edlc.lifecycle.bootstrap import initial_teacher
    from edlc.lifecycle.registry import open_registry
    from edlc.lifecycle.registry.model import json_safe
    from edlc.lifecycle.retrain import retrain_runs

    reg = open_registry(registry)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    world = {"world_seed": scenario.world_seed_value}
    if teacher not in reg.names():
        first, _ = initial_teacher(kind, scenario, name=teacher)
        info = reg.register(
            teacher, first, trainer={"method": "initial", "scenario": scenario.name}
        )
        reg.deploy(teacher, info.version)
    elif "deployed" not in reg.aliases(teacher):
        reg.deploy(teacher, "latest")
    ledger: list[Iteration] = []
    for i in range(1, iterations + 1):
        deployed = reg.get(teacher, "deployed").spec
        sc = scenario.with_overrides({**world, "seed": scenario.seed + i - 1})
        path = out_dir / f"{scenario.name}-{teacher}-iter{i}.mcap"
        result = _simulate(sc, deployed, reg, path)
        label = result.teacher_names[0]
        rewards = result.rewards(label)
        retrained, candidate = retrain_runs(
            [path], label, source=deployed, registry=reg, name=teacher
        )
        reg.set_alias(teacher, "candidate", candidate.version)
        entry = Iteration(
            iteration=i,
            deployed=deployed,
            run=str(path),
            reward_early=_mean(rewards[:early]),
            reward_mean=_mean(rewards),
            reward_last=rewards[-1],
            candidate=candidate.spec,
            decision="promoted",
            retrain={**retrained.changes, **retrained.evaluation},
        )
        if gate:
            held_out = sc.with_overrides(
                {"seed": 10_000 + scenario.seed + i, "episodes": eval_episodes}
            )
            base = _simulate(held_out, deployed, reg, None)
            cand = _simulate(held_out, candidate.spec, reg, None)
            entry.eval_deployed = _mean(base.rewards(base.teacher_names[0]))
            entry.eval_candidate = _mean(cand.rewards(cand.teacher_names[0]))
            if entry.eval_candidate < entry.eval_deployed:
                entry.decision = "rejected"
        if entry.decision == "promoted":
            reg.deploy(teacher, candidate.version)
        ledger.append(entry)
        (out_dir / "ledger.json").write_text(  # strict JSON: inf/nan metrics as strings
            json.dumps(json_safe([asdict(e) for e in ledger]), indent=2, allow_nan=False)
        )
        if progress is not None:
            progress(entry)
    return ledger
