"""What a sweep point's run records for its metrics, kept in memory while the file is written.

:class:`RunTap` makes the run's recorder (``edlc.experiment.run(..., recorder=tap.recorder)``): a
:class:`~edlc.record.Recorder` that writes the file exactly as the plain one does and also keeps,
from the values it is handed, the columns that the metrics read. :meth:`RunTap.run` gives them back
as a :class:`TappedRun`, a stand-in for the :class:`~edlc.record.Run` that reading the file gives
(``frame``, ``topics_with_schema``, ``info.config``, ``path``, ``complete``, ``warnings``): same
topics, same rows in the same order, same values and dtypes as :mod:`edlc.record.decode` makes,
so :func:`edlc.feedback.metrics.run_metrics` computes the same figures from it, to the bit.

Kept per topic, as recorded:

* ``edlc.EpisodeSummary`` (``/episodes``), ``edlc.WorldEvent`` (``/world/events``): every row and
  field (``text`` aside);
* ``edlc.SwarmState`` (``/swarm/state``): per robot and tick only ``teacher`` and ``reward``, which
  the swarm totals and the follow shares are made of (12 bytes a robot-tick; reading them back
  decodes every column of the topic);
* ``edlc.SampleBatch`` (``/samples``): per sample only ``failed``;
* ``edlc.GraphSnapshot`` (``/world/graph``), ``edlc.TeacherModel`` (``/teachers/<name>/model``):
  the edges of the latest snapshot only (of each teacher): the metrics compare each teacher's last
  model with the last graph;
* ``edlc.XbtTrace`` (``/xbt/trace``, traced runs): per visit only ``node`` and ``status``.

Nothing else (poses, reward events, messages, attachments) is kept. When the recorder closes, the
messages it wrote per topic are checked against those kept: a kept schema written another way (a
write path the tap does not know) makes :meth:`RunTap.run` raise :class:`TapError`, and the sweep
reads the file instead.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from edlc.record import Recorder
from edlc.record import schemas as S
from edlc.record.errors import RecordError, UnknownTopicError

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

    from edlc.record.reader import RunInfo

__all__ = ["RunTap", "TapError", "TappedRun"]

_STR = "str"
"""A string column (pandas' string dtype, as the reader gives)."""


@dataclass(frozen=True)
class _Spec:
    """The kept columns of a schema: per message (repeated over its elements) and per element.

    ``latest``: keep only the messages of the latest tick; ``""``: of the topic, else of each value
    of that per-message column (``teacher``).
    """

    scalars: tuple[tuple[str, Any], ...]
    arrays: tuple[tuple[str, Any], ...] = ()
    latest: str | None = None


_HEAD = (("tick", np.int64), ("episode", np.int32))
_SPECS = {
    "edlc.EpisodeSummary": _Spec(
        (
            ("episode", np.int32),
            ("tick", np.int64),
            ("swarm", np.int32),
            ("teacher", _STR),
            ("reward", np.float64),
            ("epsilon", np.float64),
            ("model_error", np.float64),
            ("samples", np.int32),
            ("failures", np.int32),
            ("robots", np.int32),
            ("deliveries", np.int32),
            ("trust", np.float64),
            ("plans_offered", np.int32),
            ("plans_accepted", np.int32),
        )
    ),
    "edlc.WorldEvent": _Spec(
        (
            *_HEAD,
            ("kind", _STR),
            ("edges_removed", np.int32),
            ("edges_added", np.int32),
            ("cost_noise", np.float64),
        )
    ),
    "edlc.SwarmState": _Spec(
        (*_HEAD, ("swarm", np.int32)), (("teacher", np.int32), ("reward", np.float64))
    ),
    "edlc.SampleBatch": _Spec(
        (*_HEAD, ("swarm", np.int32), ("teacher", _STR)), (("failed", np.bool_),)
    ),
    "edlc.GraphSnapshot": _Spec(
        _HEAD,
        (("edge_src", np.int32), ("edge_dst", np.int32), ("edge_cost", np.float64)),
        latest="",
    ),
    "edlc.TeacherModel": _Spec(
        (*_HEAD, ("teacher", _STR), ("epsilon", np.float64), ("model_error", np.float64)),
        (("edge_src", np.int32), ("edge_dst", np.int32), ("edge_cost", np.float64)),
        latest="teacher",
    ),
    "edlc.XbtTrace": _Spec(
        (*_HEAD, ("swarm", np.int32), ("node_ids", object)),
        (("node", np.int64), ("status", np.int64)),
    ),
}
KEPT_SCHEMAS = tuple(_SPECS)
"""The schemas whose topics are kept (those the metrics read)."""

_STATUSES = [k.name.lower() for k in S.XbtStatus]


class TapError(RecordError):
    """The kept topics are not those of the file (a kept schema was written another way)."""


Message = tuple[tuple[Any, ...], tuple[np.ndarray, ...]]


_BY_TICK_AND_SWARM = {"edlc.SwarmState", "edlc.SampleBatch"}
"""Per-tick topics a recorded window keeps swarm by swarm: the file has them tick by tick."""


def _tick_and_swarm(message: Message) -> tuple[int, int]:
    scalars = message[0]
    return scalars[0], scalars[2]  # (tick, episode, swarm, ...)


class _Kept:
    """The kept messages of one topic, in the order they were written."""

    def __init__(self, schema: str) -> None:
        self.schema = schema
        self.spec = _SPECS[schema]
        self.messages: list[Message] = []
        self.count = 0  # messages written (older snapshots are dropped)
        names = [name for name, _ in self.spec.scalars]
        self._tick = names.index("tick")
        latest = self.spec.latest
        self._key = names.index(latest) if latest else None

    def add(self, scalars: tuple[Any, ...], arrays: tuple[np.ndarray, ...] = ()) -> None:
        self.count += 1
        if self.spec.latest is not None:  # an older snapshot (of the same teacher) is not read
            tick, k = scalars[self._tick], self._key
            self.messages = [
                m
                for m in self.messages
                if m[0][self._tick] >= tick or (k is not None and m[0][k] != scalars[k])
            ]
        self.messages.append((scalars, arrays))

    def frame(self) -> pd.DataFrame:
        """The kept columns as the reader decodes them (:mod:`edlc.record.decode`)."""
        import pandas as pd

        spec, messages = self.spec, self.messages
        if self.schema in _BY_TICK_AND_SWARM:  # file order (a window keeps swarm by swarm)
            messages = sorted(messages, key=_tick_and_swarm)
        n = (
            np.fromiter((len(a[0]) for _, a in messages), np.int64, len(messages))
            if spec.arrays
            else None
        )
        cols: dict[str, Any] = {}
        for i, (name, dtype) in enumerate(spec.scalars):
            if name == "node_ids":
                continue
            values = np.array([m[0][i] for m in messages], dtype=object if dtype == _STR else dtype)
            if n is not None:
                values = np.repeat(values, n)
            cols[name] = pd.array(values, dtype="str") if dtype == _STR else values
        for j, (name, dtype) in enumerate(spec.arrays):  # as the encoder converts each array
            parts = [m[1][j] for m in messages]
            cols[name] = (
                np.concatenate(parts).astype(dtype, copy=False) if parts else np.zeros(0, dtype)
            )
        if self.schema == "edlc.XbtTrace":
            self._categories(cols, [m[0][-1] for m in messages], n)
        return pd.DataFrame(cols)

    @staticmethod
    def _categories(
        cols: dict[str, Any], tables: Sequence[tuple[str, ...]], n: np.ndarray | None
    ) -> None:
        """``node`` and ``status`` as the reader's categoricals (one node table, first seen)."""
        import pandas as pd

        table: dict[str, int] = {}
        local: dict[tuple[str, ...], np.ndarray] = {}
        for ids in tables:
            if ids not in local:
                local[ids] = np.array([table.setdefault(s, len(table)) for s in ids], np.int64)
        idx = cols["node"]
        codes = np.full(len(idx), -1, dtype=np.int64)
        if len(local) == 1:  # the run's one node table (the common case): one lookup
            codes = _lookup(idx, next(iter(local.values())), codes)
        elif n is not None:
            ends = np.cumsum(n)
            for ids, start, end in zip(tables, ends - n, ends, strict=True):
                codes[start:end] = _lookup(idx[start:end], local[ids], codes[start:end])
        cols["node"] = pd.Categorical.from_codes(codes, categories=list(table))
        status = cols["status"]
        status = np.where((status >= 0) & (status < len(_STATUSES)), status, -1)
        cols["status"] = pd.Categorical.from_codes(status, categories=_STATUSES)


def _lookup(idx: np.ndarray, lut: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """``lut[idx]``, and ``missing`` where ``idx`` is out of the table (as the reader does)."""
    if not len(lut):
        return missing
    ok = (idx >= 0) & (idx < len(lut))
    return np.where(ok, lut[np.clip(idx, 0, len(lut) - 1)], missing)


class TappedRun:
    """The kept topics of a run: what :func:`edlc.feedback.metrics.run_metrics` reads of a Run.

    Attributes:
        path: The recording (``None``: written to a stream).
        info: The ``edlc.run`` record as the reader decodes it (``config`` through JSON).
        complete: Always ``True`` (the run ended and its recorder closed).
        warnings: Always empty.
        topics: Topic -> schema name, of the kept topics with at least one message.
    """

    def __init__(self, path: Path | None, info: RunInfo, kept: dict[str, _Kept]) -> None:
        self.path = path
        self.info = info
        self.complete = True
        self.warnings: list[str] = []
        self.topics = {t: k.schema for t, k in sorted(kept.items())}
        self._kept = kept
        self._frames: dict[str, pd.DataFrame] = {}

    @property
    def config(self) -> dict[str, Any]:
        """The run configuration from ``edlc.run``."""
        return self.info.config

    def topics_with_schema(self, schema: str) -> list[str]:
        """The kept topics of ``schema`` (sorted, as the reader lists them)."""
        return [t for t, s in self.topics.items() if s == schema]

    def frame(self, topic: str, table: str | None = None) -> pd.DataFrame:
        """The kept columns of a topic (``/world/graph``: its ``edges`` table).

        Raises:
            UnknownTopicError: Not a kept topic (or not its default table).
        """
        if topic not in self._kept:
            known = ", ".join(self.topics) or "none"
            raise UnknownTopicError(f"no kept topic {topic!r} (kept: {known})")
        edges = self.topics[topic] == "edlc.GraphSnapshot" and table == "edges"
        if table not in (None, "default") and not edges:
            raise UnknownTopicError(f"topic {topic!r}: no kept table {table!r}")
        frame = self._frames.get(topic)
        if frame is None:
            frame = self._frames[topic] = self._kept[topic].frame()
        return frame


def _json_config(config: Any) -> dict[str, Any]:
    """``config`` as the reader gets it back: the recorder's JSON (``sort_keys``, ``str``)."""
    value = json.loads(json.dumps(dict(config or {}), sort_keys=True, default=str))
    return value if isinstance(value, dict) else {}


class RunTap:
    """Makes a run's recorder and keeps, in memory, the topics its metrics read.

    Pass :meth:`recorder` to :func:`edlc.experiment.run`; after the run, :meth:`run` gives the kept
    topics. A new recorder starts over.
    """

    def __init__(self) -> None:
        self._kept: dict[str, _Kept] = {}
        self._written: dict[str, tuple[str, int]] | None = None
        self._config: dict[str, Any] = {}
        self._dt_ns = 1
        self._seed: int | None = None
        self._path: Path | None = None

    def recorder(self, path: str | os.PathLike[str] | Any, **kwargs: Any) -> Recorder:
        """A :class:`~edlc.record.Recorder` of ``path`` (same arguments) that keeps a copy here."""
        self._kept, self._written = {}, None
        self._config = _json_config(kwargs.get("config"))
        self._dt_ns = int(kwargs.get("dt_ns", 1))
        self._seed = kwargs.get("seed")
        self._path = Path(path) if isinstance(path, str | os.PathLike) else None
        return _TapRecorder(self, path, **kwargs)

    def keep(
        self,
        topic: str,
        schema: str,
        scalars: tuple[Any, ...],
        arrays: tuple[np.ndarray, ...] = (),
    ) -> None:
        """Keep one message (its kept columns) of ``topic``."""
        self.topic(topic, schema).add(scalars, arrays)

    def topic(self, topic: str, schema: str) -> _Kept:
        """The kept messages of ``topic`` (of ``schema``: a new topic starts empty)."""
        kept = self._kept.get(topic)
        if kept is None:
            kept = self._kept[topic] = _Kept(schema)
        return kept

    def written(self, counts: dict[str, tuple[str, int]] | None) -> None:
        """What the closed recorder wrote: topic -> (schema, messages); ``None``: not known."""
        self._written = counts

    def run(self, path: str | os.PathLike[str] | None = None) -> TappedRun:
        """The kept topics of the run, as a stand-in for the :class:`~edlc.record.Run` read back.

        Args:
            path: The recording's final path (default: the path the recorder wrote, which for
                :func:`edlc.experiment.run` is the partial file).

        Raises:
            TapError: The recorder is not closed, or it wrote a message of a kept schema that was
                not kept (e.g. with ``Recorder.write``): the file has what the tap lacks.
        """
        from edlc.record.reader import RunInfo

        if self._written is None:
            raise TapError("the run's recorder is not closed (or not one of this tap)")
        for topic, (schema, count) in sorted(self._written.items()):
            kept = self._kept.get(topic)
            have = kept.count if kept is not None else 0
            if schema in _SPECS and have != count:
                raise TapError(f"{topic}: {count} messages written, {have} kept")
        info = RunInfo(dt_ns=self._dt_ns, seed=self._seed, config=self._config)
        where = Path(path) if path is not None else self._path
        return TappedRun(where, info, dict(self._kept))


def _i(value: Any) -> int:
    return int(value)


class _TapRecorder(Recorder):
    """A Recorder that also hands the kept columns of what it writes to its :class:`RunTap`.

    Each method writes first (the plain Recorder's checks and errors), then keeps: a copy of the
    arrays (the run reuses its buffers), converted as the encoder converts them when the columns
    are made.
    """

    batch_writes = True
    """Its batch methods keep what its per-tick methods keep (:meth:`RunRecorder.can_batch`)."""

    def __init__(self, tap: RunTap, path: Any, **kwargs: Any) -> None:
        super().__init__(path, **kwargs)
        self._tap = tap
        self._states: dict[str, _Kept] = {}

    def episode_summary(self, tick: int, **fields: Any) -> None:
        super().episode_summary(tick, **fields)
        get = fields.get
        self._tap.keep(
            get("topic", S.EPISODES_TOPIC),
            "edlc.EpisodeSummary",
            (
                _i(fields["episode"]),
                _i(tick),
                _i(get("swarm", 0)),
                str(fields["teacher"]),
                float(fields["reward"]),
                float(get("epsilon", 0.0)),
                float(get("model_error", 0.0)),
                _i(get("samples", 0)),
                _i(get("failures", 0)),
                _i(get("robots", 0)),
                _i(get("deliveries", 0)),
                float(get("trust", 0.0)),
                _i(get("plans_offered", 0)),
                _i(get("plans_accepted", 0)),
            ),
        )

    def world_event(self, tick: int, **fields: Any) -> None:
        super().world_event(tick, **fields)
        get = fields.get
        self._tap.keep(
            get("topic", S.EVENTS_TOPIC),
            "edlc.WorldEvent",
            (
                _i(tick),
                _i(fields["episode"]),
                str(fields["kind"]),
                _i(get("edges_removed", 0)),
                _i(get("edges_added", 0)),
                float(get("cost_noise", 0.0)),
            ),
        )

    def swarm_state(
        self,
        tick: int,
        *,
        episode: int,
        node: Any,
        target: Any,
        carrying: Any,
        teacher: Any,
        reward: Any,
        activity: Any,
        swarm: int = 0,
        x: Any = None,
        y: Any = None,
        heading: Any = None,
        topic: str = S.STATE_TOPIC,
    ) -> None:
        # every tick: the arguments spelled out (no dict of them) and the message appended here
        super().swarm_state(
            tick, episode=episode, node=node, target=target, carrying=carrying, teacher=teacher,
            reward=reward, activity=activity, swarm=swarm, x=x, y=y, heading=heading, topic=topic,
        )  # fmt: skip
        kept = self._states.get(topic)
        if kept is None:
            kept = self._states[topic] = self._tap.topic(topic, "edlc.SwarmState")
        kept.count += 1
        kept.messages.append(
            ((int(tick), int(episode), int(swarm)), (_copy(teacher), _copy(reward)))
        )

    def tick_batch(self, ticks: Any, **fields: Any) -> Any:
        """:meth:`Recorder.tick_batch`, keeping each tick's state as :meth:`swarm_state` does."""
        out = super().tick_batch(ticks, **fields)
        kept = self._states.get(S.STATE_TOPIC)
        if kept is None:
            kept = self._states[S.STATE_TOPIC] = self._tap.topic(S.STATE_TOPIC, "edlc.SwarmState")
        episode, swarm = int(fields["episode"]), int(fields["swarm"])
        teacher, reward = fields["teacher"], fields["reward"]
        every = int(fields.get("state_every", 1))
        for k, tick in enumerate(np.asarray(ticks).tolist()):
            if tick % every:
                continue  # (no state written at this tick)
            kept.count += 1
            kept.messages.append(((tick, episode, swarm), (_copy(teacher[k]), _copy(reward[k]))))
        return out

    def samples_batch(self, ticks: Any, **fields: Any) -> Any:
        """:meth:`Recorder.samples_batch`, keeping each batch as :meth:`samples` does."""
        out = super().samples_batch(ticks, **fields)
        episode, swarm = int(fields["episode"]), int(fields["swarm"])
        failed = fields["columns"][5]
        at = np.asarray(ticks).tolist()
        for k, teacher, rows in fields["batches"]:
            self._tap.keep(
                S.SAMPLES_TOPIC, "edlc.SampleBatch", (at[k], episode, swarm, str(teacher)),
                (np.asarray(failed[rows], np.bool_),),
            )  # fmt: skip
        return out

    def samples(self, tick: int, **fields: Any) -> bool:
        if not super().samples(tick, **fields):
            return False
        self._tap.keep(
            fields.get("topic", S.SAMPLES_TOPIC),
            "edlc.SampleBatch",
            (_i(tick), _i(fields["episode"]), _i(fields.get("swarm", 0)), str(fields["teacher"])),
            (_copy(fields["failed"]),),
        )
        return True

    def graph(self, tick: int, **fields: Any) -> None:
        super().graph(tick, **fields)
        self._tap.keep(
            fields.get("topic", S.GRAPH_TOPIC),
            "edlc.GraphSnapshot",
            (_i(tick), _i(fields["episode"])),
            _edges(fields),
        )

    def teacher_model(self, tick: int, **fields: Any) -> None:
        super().teacher_model(tick, **fields)
        teacher = str(fields["teacher"])
        self._tap.keep(
            fields.get("topic") or S.model_topic(teacher),
            "edlc.TeacherModel",
            (
                _i(tick),
                _i(fields["episode"]),
                teacher,
                float(fields["epsilon"]),
                float(fields.get("model_error", 0.0)),
            ),
            _edges(fields),
        )

    def xbt_trace(self, tick: int, **fields: Any) -> None:
        super().xbt_trace(tick, **fields)
        self._tap.keep(
            fields.get("topic", S.TRACE_TOPIC),
            "edlc.XbtTrace",
            (
                _i(tick),
                _i(fields["episode"]),
                _i(fields.get("swarm", 0)),
                tuple(fields["node_ids"]),
            ),
            (_copy(fields["node"]), _status_codes(fields["status"])),
        )

    def close(self, error: str | None = None) -> None:
        super().close(error)
        self._tap.written(_written(self))


def _written(rec: Recorder) -> dict[str, tuple[str, int]] | None:
    """Topic -> (schema, messages written) of a closed recorder (``None``: not known)."""
    try:
        channels, sequence = rec._channels, rec._sequence  # the counts of what the file got
        return {t: (str(e[1]), int(sequence[e[0]])) for t, e in channels.items()}
    except (AttributeError, KeyError, IndexError, TypeError, ValueError):
        return None


def _copy(values: Any) -> np.ndarray:
    """A copy of an array the run may reuse (converted to the column's dtype when kept)."""
    return values.copy() if type(values) is np.ndarray else np.array(values)


def _edges(fields: dict[str, Any]) -> tuple[np.ndarray, ...]:
    return _copy(fields["edge_src"]), _copy(fields["edge_dst"]), _copy(fields["edge_cost"])


def _status_codes(status: Any) -> np.ndarray:
    """Status codes as the recorder encodes them (ints, IntEnum members or names)."""
    if isinstance(status, np.ndarray) and status.dtype.kind in "iub":
        return status.copy()
    return np.array(
        [
            int(v) if isinstance(v, int | np.integer) else S.XbtStatus[str(v).upper()]
            for v in status
        ],
        dtype=np.int64,
    )
