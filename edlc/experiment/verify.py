"""Verified replay: re-simulate a recorded run from what its file holds and compare every message.

A recording carries its whole :class:`~edlc.experiment.RunConfig` (scenario, teachers, XBT
design, engine) in the ``edlc.run`` metadata, plus the teachers' artifacts when they came from the
registry, so :func:`verify_run` can rebuild the run without anything else, play it into memory and
compare it with the file message by message (topic, time and payload bytes). The first difference
is reported with its tick, topic, field and robot (the index in a per-robot array).
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from edlc.errors import EdlcError
from edlc.experiment.config import RunConfig
from edlc.experiment.run import run
from edlc.teachers.attached import AttachedTeachers
from edlc.teachers.base import TeacherSource

if TYPE_CHECKING:
    from edlc.record.reader import Run

__all__ = ["Difference", "VerifyResult", "first_difference", "iter_messages", "verify_run"]


@dataclass(frozen=True)
class Difference:
    """Where two recordings first differ."""

    tick: int
    topic: str
    field: str
    robot: int | None
    detail: str

    def describe(self) -> str:
        """One line: ``tick 1234, /swarm/state, field node, robot 7: 12 != 13``."""
        who = f", robot {self.robot}" if self.robot is not None else ""
        return f"tick {self.tick}, {self.topic}, field {self.field}{who}: {self.detail}"


@dataclass(frozen=True)
class VerifyResult:
    """The outcome of :func:`verify_run`."""

    ticks: int
    messages: int
    difference: Difference | None

    @property
    def ok(self) -> bool:
        """Whether the re-simulation matched the file exactly."""
        return self.difference is None

    def describe(self) -> str:
        """``verified: N ticks, M messages identical`` or ``differs: tick T, TOPIC, field F...``."""
        if self.difference is None:
            return f"verified: {self.ticks} ticks, {self.messages} messages identical"
        return f"differs: {self.difference.describe()}"


def iter_messages(data: bytes | Path) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, schema name, log_time, payload)`` of every message, in file order.

    Raises:
        DamagedRecordingError: A record cannot be read (mcap's errors, and those of a damaged
            chunk's compression or layout, become this one line naming the file).
    """
    from mcap.reader import make_reader

    from edlc.record.errors import DamagedRecordingError

    name = "the re-simulated recording" if isinstance(data, bytes) else str(data)
    stream = io.BytesIO(data) if isinstance(data, bytes) else open(data, "rb")  # noqa: SIM115
    with stream:
        try:
            reader = make_reader(stream)
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                yield channel.topic, schema.name if schema else "", message.log_time, message.data
        except Exception as exc:  # McapError, struct.error, a bad compression: a damaged record
            why = " ".join(f"{type(exc).__name__}: {exc}".split())
            raise DamagedRecordingError(
                f"{name}: a damaged record stops the reading ({why}); "
                "`edlc recover` it to a new file first"
            ) from None


def _decode(schema: str, payload: bytes) -> Any:
    from mcap.records import Message, Schema

    from edlc.record.decode import decode_messages

    # The minimum decode_messages needs for our own and Foxglove schemas: the name and the bytes.
    record = Schema(id=0, data=b"", encoding="protobuf", name=schema)
    message = Message(channel_id=0, log_time=0, data=payload, publish_time=0, sequence=0)
    parsed = decode_messages(record, "protobuf", [message])
    return parsed[0] if parsed else payload  # a payload that does not parse: compare its bytes


def _field_difference(a: Any, b: Any) -> tuple[str, int | None, str]:
    """The first differing field (and index, for repeated fields) of two protobuf messages."""
    if isinstance(a, bytes | bytearray) or isinstance(b, bytes | bytearray):
        return "payload", None, "bytes differ"
    for desc in a.DESCRIPTOR.fields:
        va, vb = getattr(a, desc.name), getattr(b, desc.name)
        if va == vb:
            continue
        if desc.is_repeated:
            for i, (x, y) in enumerate(zip(va, vb, strict=False)):
                if x != y:
                    if desc.message_type is not None:
                        name, sub, detail = _field_difference(x, y)
                        return f"{desc.name}[{i}].{name}", sub, detail
                    return desc.name, i, f"{x!r} != {y!r}"
            return desc.name, None, f"{len(va)} != {len(vb)} entries"
        if desc.message_type is not None:
            name, sub, detail = _field_difference(va, vb)
            return f"{desc.name}.{name}", sub, detail
        return desc.name, None, f"{va!r} != {vb!r}"
    return "payload", None, "same fields, different bytes"


def first_difference(
    recorded: bytes | Path, replayed: bytes | Path, dt_ns: int
) -> tuple[Difference | None, int, int]:
    """Compare two recordings message by message.

    Returns:
        ``(difference or None, messages compared, ticks seen)``.
    """
    count, ticks = 0, set[int]()
    left, right = iter_messages(recorded), iter_messages(replayed)
    sentinel = ("", "", -1, b"")
    while True:
        a = next(left, None)
        b = next(right, None)
        if a is None and b is None:
            return None, count, len(ticks)
        a, b = a or sentinel, b or sentinel
        tick = (a[2] if a[2] >= 0 else b[2]) // dt_ns
        if a[0] != b[0] or a[2] != b[2]:
            side = "recording" if b is sentinel else "re-simulation"
            extra = f"{a[0] or '(end)'} at {a[2]} vs {b[0] or '(end)'} at {b[2]}"
            what = "topic" if a[0] != b[0] else "time"
            return (
                Difference(
                    tick,
                    a[0] or b[0],
                    what,
                    None,
                    f"message order differs ({extra}; {side} has more)",
                ),
                count,
                len(ticks),
            )
        if a[3] != b[3]:
            name, robot, detail = _field_difference(_decode(a[1], a[3]), _decode(b[1], b[3]))
            return Difference(tick, a[0], name, robot, detail), count, len(ticks)
        count += 1
        ticks.add(tick)


def recorded_config(path: Path) -> tuple[Run, RunConfig]:
    """The run recorded in ``path`` (no messages read) and its configuration.

    Raises:
        EdlcError: The file is incomplete or damaged, or does not hold a re-simulable run.
    """
    from edlc.record import read_run  # pandas: only when re-simulating

    recorded = read_run(path, topics=[], warn=False)
    if not recorded.complete:
        raise EdlcError(f"{path}: the recording is incomplete; `edlc recover` it first")
    if recorded.damaged:  # e.g. a damaged summary or a copied chunk: no exact comparison
        raise EdlcError(
            f"cannot verify a damaged recording: {'; '.join(recorded.warnings)}; "
            "`edlc recover` it to a new file first"
        )
    data = recorded.info.config
    if not data or "scenario" not in data:
        raise EdlcError(f"{path}: no edlc run configuration in the file (edlc.run metadata)")
    try:
        return recorded, RunConfig.from_dict(data)
    except (KeyError, TypeError, ValueError) as exc:
        raise EdlcError(f"{path}: the recorded configuration cannot be rebuilt: {exc}") from None


def verify_run(path: str | Path) -> VerifyResult:
    """Re-simulate the run recorded in ``path`` and compare it with the file.

    Raises:
        EdlcError: The file is incomplete or does not hold a re-simulable run.
    """
    path = Path(path)
    recorded, config = recorded_config(path)
    registry = _artifact_registry(recorded)
    buffer = io.BytesIO()
    lineage = recorded.info.extra.get("fork")
    if isinstance(recorded.info.extra.get("cut"), dict):  # a cut: from its own start snapshot
        from edlc.experiment.cut import replay_cut

        replay_cut(path, recorded, config, buffer, registry=registry)
    elif isinstance(lineage, dict):  # a fork: re-create it from the parent's config and its changes
        from edlc.experiment.fork import ForkChanges, replay_forks

        try:
            chain = [
                (int(f["tick"]), ForkChanges.from_dict(f["changes"])) for f in lineage["chain"]
            ]
        except (KeyError, TypeError, ValueError) as exc:
            raise EdlcError(f"{path}: the recorded fork lineage is damaged: {exc}") from None
        replay_forks(config, chain, buffer, registry=registry)
    else:
        run(config, buffer, registry=registry)
    difference, messages, ticks = first_difference(path, buffer.getvalue(), recorded.info.dt_ns)
    return VerifyResult(ticks=ticks, messages=messages, difference=difference)


def _artifact_registry(recorded: Run) -> TeacherSource | None:
    """A teacher source over the teacher artifacts attached to the recording (if any)."""
    attached = {n: a for n, a in recorded.attachments.items() if n.startswith("teachers/")}
    if not attached:
        return None
    return AttachedTeachers(attached)
