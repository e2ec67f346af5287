"""The scenario model: every parameter of a rescue-world run, validated, with canonical TOML.

A :class:`Scenario` is a frozen pydantic model. The ``paper-*`` presets
(:mod:`~edlc.sim.scenario.presets`) carry the values of the original experiment (design §5); a
TOML file may start from a preset (``base = "paper-static"``) and override any field; CLI flags
come last as dotted overrides (``{"victims.locate_p": 0.5}``).
:func:`~edlc.sim.scenario.load.load_scenario` does all three and reports any problem as one
:class:`ScenarioError` line, e.g. ``small.toml: robots: must be > 0``. :meth:`Scenario.to_toml`
writes the canonical form (:mod:`~edlc.sim.scenario.canonical`) that :meth:`Scenario.from_toml`
reads back to an equal scenario (recorded into every run).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from edlc.errors import EdlcError
from edlc.sim.generate import damage, default_sites, generate_graph, teacher_map
from edlc.sim.scenario.canonical import dump_toml
from edlc.sim.scenario.messages import BOUNDS, MESSAGES
from edlc.sim.scenario.physics import PhysicsParams

if TYPE_CHECKING:  # pragma: no cover - typing only
    import numpy as np

    from edlc.sim.graph import NavGraph

__all__ = [
    "ChannelParams",
    "DamageEvent",
    "GraphParams",
    "RecordingParams",
    "Scenario",
    "ScenarioError",
    "StudentParams",
    "TeacherMapParams",
    "VictimParams",
    "apply_overrides",
    "check_depth",
    "validate_data",
]

Probability = Annotated[float, Field(ge=0.0, le=1.0)]
NoiseModeField = Literal["absolute", "relative"]
MAX_DEGREE = 1_000.0
"""Largest mean degree: ``graph.degree``, ``damage.add_degree``, ``teacher_map.extra_degree``."""
Degree = Annotated[float, Field(ge=0.0, le=MAX_DEGREE)]


MAX_NODES = 20_000
"""Largest graph without ``graph.degree``: generating it draws one uniform per node pair (400M at
this size, seconds)."""
MAX_NODES_BY_DEGREE = 1_000_000
"""Largest graph with ``graph.degree`` (``O(nodes * degree)`` to generate; plans hold
``(sites + 1, nodes)`` tables, 12 bytes an entry)."""
MAX_ROBOTS = 1_000_000
"""Largest swarm (about 200 bytes of arrays per robot, and a plan row per robot and tick)."""
MAX_TICKS = 1_000_000
"""Most ticks per episode."""
MAX_EPISODES = 100_000
"""Most episodes."""
MIN_DT = 1e-9
"""Shortest tick (seconds): recordings time messages in whole ns (``tick * dt_ns``)."""
MAX_DT = 1_000_000
"""Longest tick (seconds, 11.6 days): the longest a recording may declare."""
MAX_TIME_NS = 2**63 - 1
"""Latest message time of a run in ns (about 292 years of simulated time): an int64."""
MAX_DEPTH = 32
"""Most levels of nested tables and arrays in scenario data (a valid scenario has 3)."""


class ScenarioError(EdlcError):
    """A scenario file, preset name or override is invalid (one-line message)."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    _OMIT_UNSET: ClassVar[tuple[str, ...]] = ()
    """Fields left out of dumps while ``None``: options added later, so that scenarios without
    them dump (and record) exactly as before they existed."""

    @model_serializer(mode="wrap")
    def _omit_unset(self, handler: SerializerFunctionWrapHandler) -> Any:
        data = handler(self)
        for key in self._OMIT_UNSET:
            if isinstance(data, dict) and data.get(key, 0) is None:
                del data[key]
        return data


class GraphParams(_Model):
    """How the world graph is generated (:func:`edlc.sim.generate.generate_graph`).

    ``p_add`` (the paper's) adds each absent pair: edges grow with ``nodes^2``. ``degree`` instead
    keeps a mean out-degree per node (``O(nodes * degree)``: a fixed number of uniformly drawn
    absent pairs; the paper's world has about 20), and when set ``p_add`` is not used.
    """

    _OMIT_UNSET = ("degree",)

    slack: float = Field(1.0, gt=0)
    p_delete: Probability = 0.9
    p_add: Probability = 0.1
    degree: Degree | None = Field(
        None, description="mean out-degree to reach instead of p_add (None: p_add per pair)"
    )
    sites: int | None = Field(None, ge=0, description="victim sites; default max(2, n // 20)")
    reconnect: bool = True


class VictimParams(_Model):
    """Victims and the rewards for rescuing them."""

    locate_p: Probability = 0.3
    pickup_reward: float = 10.0
    dropoff_reward: float = 10000.0
    retarget_p: Probability = 0.1


class StudentParams(_Model):
    """How students deal with teachers (seed §III.C; see :mod:`edlc.teachers.school`)."""

    base_trust: float = Field(1.0, gt=0, description="initial trust in every teacher")
    crossover: bool = Field(False, description="a teacher per decision node (move node)")
    report_all: bool = Field(False, description="hand samples to every teacher")
    explore: bool = Field(True, description="deliberate exploration with the teacher's epsilon")
    fallback: Literal["random", "first"] = Field(
        "random",
        description="after a planned hop that is not a real edge: random: a uniformly random "
        "real edge; first: the first real edge in table order (the original code)",
    )
    loop_guard: bool = Field(
        True,
        description="distrust a planned hop back into the robot's recent nodes (off: the "
        "original code, which follows every table entry)",
    )
    controller: Literal["plan", "q"] = Field(
        "plan",
        description="plan: follow the teacher's next hops; q: RL(Q) move node (individual "
        "learning, seeded from the teacher's plan)",
    )


class ChannelParams(_Model):
    """The teacher/student channel: noise (mutation) and bandwidth (seed §III.C)."""

    noise: Probability = Field(0.0, description="probability that a next-hop entry is corrupted")
    bandwidth: int | None = Field(None, gt=0, description="next-hop entries per plan message")


class RecordingParams(_Model):
    """What a recording keeps of the per-tick topics (for large swarms)."""

    poses_every: int = Field(
        1,
        ge=1,
        le=MAX_TICKS,
        description="write /swarm/poses every this many ticks (the ticks that are multiples)",
    )
    state_every: int = Field(
        1,
        ge=1,
        le=MAX_TICKS,
        description=(
            "write /swarm/state every this many ticks (the ticks that are multiples; the"
            " figures and replays that read it then see those ticks)"
        ),
    )


class DamageEvent(_Model):
    """Damage to the world after an episode (``after_episode``) or every N (``every``).

    Episodes are counted from 1: ``after_episode = 25`` applies once 25 episodes are complete,
    ``every = 10`` after episodes 10, 20, ... (the original applied it on the last tick of those
    episodes). New edges: ``p_add`` per absent pair (the paper's), or ``add_degree`` new edges
    per node on average (``O(nodes * add_degree)``, for large worlds); give one of them.
    """

    _OMIT_UNSET = ("p_add", "add_degree")

    after_episode: int | None = Field(None, ge=0, description="0: before the first episode")
    every: int | None = Field(None, ge=1)
    p_delete: Probability
    p_add: Probability | None = None
    add_degree: Degree | None = Field(None, description="instead of p_add: new edges per node")
    cost_noise: float = Field(0.0, ge=0)
    noise_mode: NoiseModeField = "absolute"
    reconnect: bool = True

    @model_validator(mode="after")
    def _one_trigger(self) -> DamageEvent:
        if (self.after_episode is None) == (self.every is None):
            raise ValueError("give exactly one of after_episode and every")
        if self.p_add is None and self.add_degree is None:
            raise ValueError("p_add: required")
        if self.p_add is not None and self.add_degree is not None:
            raise ValueError("give only one of p_add and add_degree")
        return self

    def applies_after(self, completed: int) -> bool:
        """Whether the event fires once ``completed`` episodes are complete."""
        if self.every is not None:
            return completed > 0 and completed % self.every == 0
        return completed == self.after_episode

    def apply(self, graph: NavGraph, rng: np.random.Generator) -> NavGraph:
        """Damage ``graph`` (:func:`edlc.sim.generate.damage`)."""
        return damage(
            graph,
            rng,
            self.p_delete,
            0.0 if self.p_add is None else self.p_add,
            self.cost_noise,
            reconnect=self.reconnect,
            noise_mode=self.noise_mode,
            add_degree=self.add_degree,
        )


class TeacherMapParams(_Model):
    """How the learning teachers' map differs from the real graph.

    Phantom edges: ``extra`` per absent pair (the paper's: about 9 per node at 200 nodes, 500 at
    10,000), or ``extra_degree`` per node (when set, ``extra`` is not used).
    """

    _OMIT_UNSET = ("extra_degree",)

    missing: Probability = 0.10
    extra: Probability = 0.05
    extra_degree: Degree | None = Field(
        None, description="phantom edges per node instead of extra (None: extra per pair)"
    )
    cost_noise: float | None = Field(None, ge=0, description="None: diameter / 50")
    noise_mode: NoiseModeField = "absolute"
    reconnect: bool = False

    def apply(self, graph: NavGraph, rng: np.random.Generator) -> NavGraph:
        """A corrupted map of ``graph`` (:func:`edlc.sim.generate.teacher_map`)."""
        return teacher_map(
            graph,
            rng,
            self.missing,
            self.extra,
            self.cost_noise,
            reconnect=self.reconnect,
            noise_mode=self.noise_mode,
            extra_degree=self.extra_degree,
        )


class Scenario(_Model):
    """All parameters of a run (defaults: the static scenario of the paper).

    Validated and frozen; ``to_toml()`` gives the file ``edlc simulate -s FILE`` runs.

    Example:
        >>> import edlc
        >>> sc = edlc.Scenario(name="mine", robots=10, episodes=5)
        >>> sc.with_overrides({"ticks": 100}).total_ticks
        500
    """

    _OMIT_UNSET = ("recording",)

    name: str = Field(min_length=1)
    description: str = ""
    nodes: int = Field(
        200,
        ge=2,
        le=MAX_NODES_BY_DEGREE,
        description=f"at most {MAX_NODES} without graph.degree (the generator then draws a "
        "uniform per node pair, n^2)",
    )
    size: int = Field(500, gt=0, le=2**31)
    robots: int = Field(50, gt=0, le=MAX_ROBOTS)
    episodes: int = Field(100, gt=0, le=MAX_EPISODES)
    ticks: int = Field(250, gt=0, le=MAX_TICKS, description="ticks per episode")
    seed: int = Field(0, ge=0, le=2**63 - 1)
    world_seed: int | None = Field(
        None,
        ge=0,
        le=2**63 - 1,
        description="seed of the world (graph, teacher maps, damage); default: seed",
    )
    dt: float = Field(1.0, ge=MIN_DT, le=MAX_DT, description="seconds per tick")
    world: Literal["graph", "physics"] = "graph"
    failure_penalty: float = Field(100.0, ge=0)
    graph: GraphParams = GraphParams()
    victims: VictimParams = VictimParams()
    teacher_map: TeacherMapParams = TeacherMapParams()
    damage: tuple[DamageEvent, ...] = Field((), strict=False)  # TOML gives an array
    students: StudentParams = StudentParams()
    channel: ChannelParams = ChannelParams()
    recording: RecordingParams | None = Field(
        None, description="what the recording keeps (default: every topic at every tick)"
    )
    physics: dict[str, Any] = Field(
        default_factory=dict,
        description="physics world settings (edlc.sim.scenario.physics.PhysicsParams)",
    )

    @field_validator("physics")
    @classmethod
    def _physics_table(cls, value: dict[str, Any]) -> dict[str, Any]:
        # checked strictly whatever the world; kept as written (the recorded form is unchanged)
        problems = PhysicsParams.problems(value)
        if problems:
            raise ValueError("; ".join(problems))
        return value

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        if self.graph.degree is None and self.nodes > MAX_NODES:
            raise ValueError(
                f"nodes: must be <= {MAX_NODES} without graph.degree (the generator would draw "
                f"a uniform per node pair); set graph.degree for larger graphs"
            )
        if self.n_sites >= self.nodes:
            raise ValueError(f"graph.sites: must be < nodes ({self.n_sites} >= {self.nodes})")
        for i, event in enumerate(self.damage):
            if event.after_episode is not None and event.after_episode > self.episodes:
                raise ValueError(f"damage.{i}.after_episode: must be <= episodes ({self.episodes})")
        if self.total_ticks * self.dt_ns > MAX_TIME_NS:
            raise ValueError(
                "dt: episodes * ticks * dt must be at most 2**63 ns (about 292 years) of "
                f"simulated time, not {self.total_ticks * self.dt:.3g} s"
            )
        return self

    @property
    def poses_every(self) -> int:
        """Ticks between two ``/swarm/poses`` messages (``recording.poses_every``, default 1)."""
        return 1 if self.recording is None else self.recording.poses_every

    @property
    def state_every(self) -> int:
        """Ticks between two ``/swarm/state`` messages (``recording.state_every``, default 1)."""
        return 1 if self.recording is None else self.recording.state_every

    @property
    def dt_ns(self) -> int:
        """Length of a tick in whole ns (messages are recorded at ``tick * dt_ns``)."""
        return round(self.dt * 1e9)

    @property
    def n_sites(self) -> int:
        """Number of victim sites (nodes ``1..n_sites``)."""
        return default_sites(self.nodes) if self.graph.sites is None else self.graph.sites

    @property
    def world_seed_value(self) -> int:
        """The seed of the world: ``world_seed`` if set, else ``seed``."""
        return self.seed if self.world_seed is None else self.world_seed

    @property
    def total_ticks(self) -> int:
        """Ticks in the whole run."""
        return self.episodes * self.ticks

    def damage_after(self, completed: int) -> list[DamageEvent]:
        """The damage events that fire once ``completed`` episodes are complete, in order."""
        return [e for e in self.damage if e.applies_after(completed)]

    def generate_graph(self, rng: np.random.Generator) -> NavGraph:
        """Generate the world graph with this scenario's parameters."""
        g = self.graph
        return generate_graph(
            self.nodes,
            rng,
            size=self.size,
            slack=g.slack,
            p_delete=g.p_delete,
            p_add=g.p_add,
            n_sites=g.sites,
            reconnect=g.reconnect,
            degree=g.degree,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of every field (lists for tuples; ``None`` kept)."""
        return _plain(self.model_dump(mode="python"))

    def to_toml(self) -> str:
        """Canonical TOML (fields in definition order, ``None`` omitted): round trip exact."""
        return dump_toml(_drop_none(self.to_dict()))

    @classmethod
    def from_toml(cls, text: str, source: str = "<toml>") -> Scenario:
        """Parse TOML text (no ``base``, no overrides); errors as :class:`ScenarioError`."""
        import tomllib

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{source}: invalid TOML: {exc}") from None
        except RecursionError:
            raise ScenarioError(f"{source}: invalid TOML: nested too deeply") from None
        check_depth(data, source)
        return validate_data(data, source)

    def digest(self) -> str:
        """SHA-256 (hex) of the canonical TOML."""
        return hashlib.sha256(self.to_toml().encode()).hexdigest()

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scenario:
        """A copy with dotted overrides applied (``{"victims.locate_p": 0.5}``), validated."""
        data = self.to_dict()
        apply_overrides(data, overrides)
        return validate_data(data, self.name, set(overrides))


# ---------------------------------------------------------------------------- validation
_LOCATED = re.compile(r"^([A-Za-z_][\w.]*): (.+)$")


def _describe(err: Mapping[str, Any]) -> str:
    kind, ctx = err["type"], err.get("ctx", {})
    if kind in BOUNDS:
        op = BOUNDS[kind]
        return f"must be {op} {next(iter(ctx.values()))}"
    if kind == "literal_error":
        return f"must be one of {ctx.get('expected', '')}"
    if kind == "value_error":
        return str(err["msg"]).removeprefix("Value error, ")
    return MESSAGES.get(kind, str(err["msg"]))


def validate_data(
    data: Mapping[str, Any],
    source: str,
    overridden: set[str] | Mapping[str, str] | None = None,
) -> Scenario:
    """Validate raw scenario data; every problem in one :class:`ScenarioError` line.

    Args:
        data: Raw (plain) scenario data.
        source: Label of the data in messages (file name, preset name).
        overridden: Dotted keys set by overrides: their problems are labelled ``override``, or,
            for a mapping, with the key's label (e.g. ``--set victims.locate_p=2``).

    Raises:
        ScenarioError: The data is not a valid scenario.
    """
    from pydantic import ValidationError

    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        parts = []
        for err in exc.errors():
            at = ".".join(str(p) for p in err["loc"])
            described = _describe(err)
            # a check may report several problems, "; "-separated, each naming its field first
            for msg in described.split("; ") if err["type"] == "value_error" else [described]:
                loc = at
                located = _LOCATED.match(msg) if err["type"] == "value_error" else None
                if located:  # cross-field checks name their field at the start of the message
                    loc = ".".join(p for p in (at, located[1]) if p)
                    msg = located[2]
                label = source
                for k in overridden or ():
                    if loc == k or loc.startswith(k + "."):
                        label = overridden[k] if isinstance(overridden, Mapping) else "override"
                        break
                parts.append(f"{label}: {loc}: {msg}" if loc else f"{label}: {msg}")
        raise ScenarioError("; ".join(parts)) from None


def check_depth(data: Any, source: str, limit: int = MAX_DEPTH) -> None:
    """Refuse data nested more than ``limit`` levels (measured without recursion).

    Files are checked as they are read, overrides as they are applied: before any recursive step
    (the ``base`` merge). Validation leaves no nesting (the ``physics`` table takes numbers).

    Raises:
        ScenarioError: e.g. ``deep.toml: physics: nested more than 32 levels deep``.
    """
    stack: list[tuple[Any, int, str]] = [(data, 0, "")]
    while stack:
        value, level, top = stack.pop()
        if isinstance(value, dict):
            items = value.items()
        elif isinstance(value, list | tuple):
            items = enumerate(value)  # type: ignore[assignment]
        else:
            continue
        if level >= limit:
            where = f"{top}: " if top else ""
            raise ScenarioError(f"{source}: {where}nested more than {limit} levels deep")
        named = level == 0 and isinstance(value, dict)  # messages name the top-level key
        for key, child in items:
            if isinstance(child, dict | list | tuple):
                stack.append((child, level + 1, str(key) if named else top))


def apply_overrides(
    data: dict[str, Any], overrides: Mapping[str, Any], labels: Mapping[str, str] | None = None
) -> None:
    """Set dotted keys (``{"victims.locate_p": 0.5}``, ``damage.0.p_add``) in raw data, in place.

    Args:
        data: Raw scenario data.
        overrides: Dotted key -> value.
        labels: How to name a key in messages (default ``override KEY``).

    Raises:
        ScenarioError: A key walks into a missing list element or through a non-table.
    """
    for dotted, value in overrides.items():
        name = (labels or {}).get(dotted, f"override {dotted}")
        keys = str(dotted).split(".")
        if not all(keys):
            raise ScenarioError(f"{name}: {dotted!r} is not a dotted key")
        if isinstance(value, dict | list | tuple):
            check_depth(value, name)
        node: Any = data
        for depth, key in enumerate(keys):
            last = depth == len(keys) - 1
            where = ".".join(keys[: depth + 1])
            if isinstance(node, list):
                if not key.isdigit() or int(key) >= len(node):
                    raise ScenarioError(f"{name}: no element {where}")
                key = int(key)  # type: ignore[assignment]
            elif not isinstance(node, dict):
                raise ScenarioError(f"{name}: {'.'.join(keys[:depth])} is not a table")
            if last:
                node[key] = value
            else:
                if isinstance(node, dict) and key not in node:
                    node[key] = {}
                node = node[key]


# ---------------------------------------------------------------------------- plain data
def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _drop_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value
