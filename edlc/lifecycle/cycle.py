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
5. **gate**: with ``gate="heldout"``, simulate ``eval_episodes`` episodes on a held-out robot
   seed with the candidate and with the deployed version, and promote (deploy) the candidate only
   if its mean reward is at least the deployed one's. With ``gate="fork"``, also fork the
   iteration's run at its worst moment (the start of the episode after the largest drop in
   reward, :mod:`edlc.experiment.fork`) with the candidate, and decide on that: the candidate's
   mean reward from there on against the deployed version's in the run itself (the same world,
   the same state, the same moment). Without a gate the candidate is always promoted.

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
    fork_episode: int | None = None
    fork_deployed: float | None = None
    fork_candidate: float | None = None
    fork_run: str | None = None
    retrain: dict[str, Any] = field(default_factory=dict)


def _fork_gate(
    entry: Iteration,
    run_path: Path,
    rewards: list[float],
    ticks: int,
    candidate: str,
    registry: TeacherSource,
    out_dir: Path,
) -> None:
    """Fork the run at its worst moment with the candidate; note both rewards from there on."""
    from edlc.experiment.fork import ForkChanges, fork
    from edlc.record import read_run

    episode = worst_moment(rewards)
    out = out_dir / f"{run_path.stem}-fork-ep{episode}-{candidate.replace('@', '_')}.mcap"
    fork(
        run_path, (episode - 1) * ticks, out, ForkChanges(teachers=(candidate,)), registry=registry
    )
    frame = read_run(out, topics=["/episodes"], warn=False).frame("/episodes")
    after = frame[frame["episode"] >= episode]["reward"].tolist()
    entry.fork_episode = episode
    entry.fork_deployed = _mean(rewards[episode - 1 :])
    entry.fork_candidate = _mean([float(x) for x in after])
    entry.fork_run = str(out)


def _mean(values: list[float]) -> float:
    return float(sum(values) / len(values)) if values else float("nan")


GATES = ("off", "heldout", "fork")
"""The gates of :func:`run_cycle`."""


def worst_moment(rewards: list[float]) -> int:
    """The episode (from 1) after the largest drop in reward (the lowest one if none drops)."""
    if len(rewards) < 2:
        return 1
    drops = [rewards[i - 1] - rewards[i] for i in range(1, len(rewards))]
    best = max(range(len(drops)), key=lambda i: (drops[i], -i))
    if drops[best] <= 0:  # no drop: the worst episode after the first
        return 2 + min(range(len(rewards) - 1), key=lambda i: (rewards[i + 1], i))
    return best + 2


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
    gate: bool | str = False,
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
        gate: ``"heldout"`` (or ``True``): promote a candidate only if it is no worse than the
            deployed version on a held-out evaluation; ``"fork"``: also fork the run at its worst
            moment with the candidate and decide on that; ``"off"`` (or ``False``): always
            promote.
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

    if isinstance(gate, bool):
        gate = "heldout" if gate else "off"
    if gate not in GATES:
        from edlc.errors import EdlcError

        raise EdlcError(f"gate must be one of {', '.join(GATES)}, not {gate!r}")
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
        if gate != "off":
            damage = [  # the damage events that fall inside the shorter evaluation
                d
                for d in sc.to_dict()["damage"]
                if d.get("after_episode") is None or d["after_episode"] <= eval_episodes
            ]
            held_out = sc.with_overrides(
                {"seed": 10_000 + scenario.seed + i, "episodes": eval_episodes, "damage": damage}
            )
            base = _simulate(held_out, deployed, reg, None)
            cand = _simulate(held_out, candidate.spec, reg, None)
            entry.eval_deployed = _mean(base.rewards(base.teacher_names[0]))
            entry.eval_candidate = _mean(cand.rewards(cand.teacher_names[0]))
            if entry.eval_candidate < entry.eval_deployed:
                entry.decision = "rejected"
        if gate == "fork":
            _fork_gate(entry, path, rewards, sc.ticks, candidate.spec, reg, out_dir)
            assert entry.fork_candidate is not None and entry.fork_deployed is not None
            promoted = entry.fork_candidate >= entry.fork_deployed
            entry.decision = "promoted" if promoted else "rejected"
        if entry.decision == "promoted":
            reg.deploy(teacher, candidate.version)
        ledger.append(entry)
        (out_dir / "ledger.json").write_text(  # strict JSON: inf/nan metrics as strings
            json.dumps(json_safe([asdict(e) for e in ledger]), indent=2, allow_nan=False)
        )
        if progress is not None:
            progress(entry)
    return ledger
