"""What a run is a function of, and what it returns.

A :class:`RunConfig` (a scenario, the teachers, the XBT design) fixes a run completely: with the
seed tree of :mod:`edlc.experiment.seeds`, the same config gives the same file, byte for byte, and
:meth:`RunConfig.from_dict` rebuilds the config from a recording (``edlc replay --verify``).

Several teachers run either as separate swarms in one recording (one swarm per teacher, the same
world and damage, Figs. 5-7 of the seed paper) or, with ``mix``, as one swarm whose students choose
among all of them.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from edlc.errors import EdlcError
from edlc.sim.scenario import Scenario
from edlc.xbt.io import Tree, dump, load, loads
from edlc.xbt.nodes import ExternalChoice, QChoice, iter_nodes

__all__ = [
    "BUNDLED_DESIGNS",
    "DEFAULT_DESIGN",
    "DEFAULT_Q_DESIGN",
    "EpisodeResult",
    "RunConfig",
    "RunInterrupted",
    "RunResult",
    "decision_node_ids",
    "teacher_labels",
]

_DATA = Path(__file__).parent.parent / "data" / "xbt"
DEFAULT_DESIGN = _DATA / "rescue.json"
"""The bundled rescue robot XBT (Fig. 1/2; ``edlc xbt show rescue``)."""
DEFAULT_Q_DESIGN = _DATA / "rescue-q.json"
"""The rescue robot with an RL(Q) move node (``students.controller = "q"``; ``rescue-q``)."""
BUNDLED_DESIGNS = {"rescue": DEFAULT_DESIGN, "rescue-q": DEFAULT_Q_DESIGN}
"""The designs shipped in the package, by the name the CLI accepts instead of a path."""


class RunInterrupted(EdlcError):
    """A run stopped early (Ctrl-C); the partial recording is complete up to the stop."""


@functools.lru_cache(maxsize=len(BUNDLED_DESIGNS))
def _bundled(path: Path) -> Tree:
    """A bundled design, read once per process (trees are immutable: frozen nodes, tuples)."""
    return load(path)


@dataclass(frozen=True)
class RunConfig:
    """Everything a run is a function of.

    Attributes:
        scenario: The world, swarm and schedule.
        teachers: Teacher specs (``oracle``, ``dp``, ``name@version``).
        mix: One swarm choosing among all teachers, instead of one swarm per teacher.
        design: The robots' XBT (default: the bundled rescue tree, or its RL(Q) variant when the
            scenario's ``students.controller`` is ``"q"``).
        trace_xbt: Record every node visit on ``/xbt/trace``.
        engine: ``auto``, ``compiled``, ``batched`` or ``reference`` (identical results; see
            :func:`~edlc.sim.rescue.compiled.rescue_engine`).

    Example:
        >>> import edlc
        >>> config = edlc.RunConfig(edlc.load_scenario("small"), teachers=("oracle", "dp"))
        >>> config.teachers
        ('oracle', 'dp')
        >>> edlc.simulate(config, out="runs/two.mcap").path  # doctest: +SKIP
        PosixPath('runs/two.mcap')
    """

    scenario: Scenario
    teachers: tuple[str, ...] = ("dp",)
    mix: bool = False
    design: Tree | None = None
    trace_xbt: bool = False
    engine: str = "auto"

    def __post_init__(self) -> None:
        if self.design is None:  # the bundled tree for the scenario's controller
            q = self.scenario.students.controller == "q"
            object.__setattr__(self, "design", _bundled(DEFAULT_Q_DESIGN if q else DEFAULT_DESIGN))

    @property
    def tree(self) -> Tree:
        """The design as set after construction (``design=None`` gets the bundled tree)."""
        assert self.design is not None  # set by __post_init__
        return self.design

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, stored in the recording's ``edlc.run`` metadata."""
        return {
            "scenario": self.scenario.to_dict(),
            "teachers": list(self.teachers),
            "mix": self.mix,
            "design": dump(self.tree, "json"),
            "trace_xbt": self.trace_xbt,
            "engine": self.engine,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunConfig:
        """Rebuild a config from :meth:`to_dict` output (e.g. read back from a recording)."""
        return cls(
            scenario=Scenario.model_validate(data["scenario"]),
            teachers=tuple(data["teachers"]),
            mix=bool(data["mix"]),
            design=loads(data["design"], "json", filename="<recorded design>"),
            trace_xbt=bool(data["trace_xbt"]),
            engine=str(data["engine"]),
        )

    @property
    def swarm_teachers(self) -> list[list[int]]:
        """For each swarm, the indices (into ``teachers``) of the teachers at its home."""
        if self.mix:
            return [list(range(len(self.teachers)))]
        return [[i] for i in range(len(self.teachers))]


@dataclass
class EpisodeResult:
    """Per-episode figures (also recorded on ``/episodes``)."""

    episode: int
    reward: dict[str, float]
    epsilon: dict[str, float]
    deliveries: dict[str, int]


@dataclass
class RunResult:
    """What :func:`edlc.experiment.run` returns."""

    path: Path | None
    config: RunConfig
    episodes: list[EpisodeResult]
    ticks: int
    robot_ticks: int
    wall_seconds: float
    teacher_names: list[str]

    def rewards(self, teacher: str) -> list[float]:
        """Episode rewards of one teacher's swarm (or share, with ``mix``)."""
        return [e.reward[teacher] for e in self.episodes]


def decision_node_ids(tree: Tree) -> list[str]:
    """Ids of the choice nodes that take a plan's next-hop table (the ``move`` nodes)."""
    return [
        i
        for i, n in iter_nodes(tree.root, tree.root.name)
        if isinstance(n, ExternalChoice | QChoice)
    ]


def teacher_labels(specs: tuple[str, ...]) -> list[str]:
    """Unique display names for teacher specs (``dp``, ``dp#2`` for a repeated spec)."""
    labels: list[str] = []
    for spec in specs:
        label, n = spec, 2
        while label in labels:
            label, n = f"{spec}#{n}", n + 1
        labels.append(label)
    return labels
