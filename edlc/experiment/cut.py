"""Cutting a recorded run down to some of its episodes: a self-contained, verifiable run file.

``cut(RUN, (A, B), OUT)`` writes the episodes ``A..B`` of ``RUN`` as a run of their own:

* the parent's attachments (scenario, XBT design, teachers), its whole ``edlc.run`` record and,
  under ``cut``, the parent's name, sha256 and the range;
* every channel of the parent, also those with no message in the range (an empty channel);
* the latched state before ``A``: the last ``/world/graph`` and the last model of each teacher
  before the range, at their own log times (a viewer opening the cut sees the graph);
* the start state: a snapshot at the start of episode ``A``
  (``snapshots/episode-NNNNN.npz.zst``, :mod:`edlc.experiment.snapshot`). It is re-recorded: the
  parent's nearest snapshot at or before ``A`` is restored and played on to ``A`` (at most the
  parent's snapshot spacing, ``episodes // 12`` episodes), then captured there;
* the messages of episodes ``A..B``, re-simulated from that start and checked against the
  parent's own messages of the range (a cut that differs is an error, and nothing is written).

``edlc replay CUT --verify`` (:func:`~edlc.experiment.verify.verify_run`) re-creates the cut from
its own start snapshot (:func:`replay_cut`), and ``edlc diff CUT RUN --episodes A:B`` shows no
difference. Only runs with snapshots can be cut: the bundled rescue design in the graph world
(:func:`~edlc.experiment.snapshot.can_snapshot`); a fork is cut from its parent.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from edlc.errors import EdlcError
from edlc.experiment.config import EpisodeResult, RunConfig
from edlc.experiment.loop import SNAPSHOTS_PER_RUN, Simulation
from edlc.experiment.run import _output_paths, run_recorder
from edlc.record import file_sha256 as _sha256
from edlc.record.output import OutputLock, fsync_dir, fsync_file, make_folder, refused_writes
from edlc.teachers.base import TeacherSource

__all__ = ["LATCHED_TOPICS", "CutError", "CutResult", "cut", "replay_cut"]

LATCHED_TOPICS = ("/world/graph", "/teachers/")
"""Topics (or topic prefixes) whose last message before a cut's range is kept: state that holds
until the next message (the graph, the teachers' models)."""


class CutError(EdlcError):
    """A cut cannot be made (a bad range, a run without snapshots, a range that differs)."""


@dataclass(frozen=True)
class CutResult:
    """What :func:`cut` made.

    Attributes:
        path: The cut's file.
        parent: The run it was cut from.
        first: Its first episode.
        last: Its last episode.
        restored: The episode of the parent's snapshot it started from (``<= first``).
        messages: Messages in the cut (the latched ones included).
        latched: Messages before the range (the state in force at its start).
    """

    path: Path
    parent: Path
    first: int
    last: int
    restored: int
    messages: int
    latched: int

    def describe(self) -> str:
        """One line for ``edlc cut``."""
        played = self.first - self.restored
        start = (
            f"from the parent's snapshot of episode {self.restored}"
            if not played
            else f"from the parent's snapshot of episode {self.restored}, played on {played} "
            f"episode{'s' if played != 1 else ''} to a new snapshot"
        )
        return (
            f"cut {self.parent.name} episodes {self.first}..{self.last} -> {self.path}: "
            f"{self.messages} messages ({self.latched} latched from before the range), "
            f"started {start}; checked against the parent's range"
        )


class _Done(Exception):
    """Raised after the cut's last episode: stops the play there."""


def _stop_after(last: int, then: Callable[[EpisodeResult], None] | None = None) -> Any:
    def progress(result: EpisodeResult) -> None:
        if then is not None:
            then(result)
        if result.episode >= last:
            raise _Done

    return progress


def _snapshot_episodes(attachments: Mapping[str, Any]) -> dict[int, bytes]:
    from edlc.experiment.snapshot import SNAPSHOT_PREFIX

    found = {}
    for name, attachment in attachments.items():
        if not name.startswith(SNAPSHOT_PREFIX):
            continue
        try:
            episode = int(name[len(SNAPSHOT_PREFIX) :].split(".")[0])
        except ValueError:
            continue
        found[episode] = attachment.data
    return found


def _classes() -> dict[str, Any]:
    from edlc.record import schemas as S

    return {**S.OWN_SCHEMAS, "foxglove.PointCloud": S.PointCloud, "foxglove.Log": S.Log}


def _latched(topic: str) -> bool:
    return any(topic == t or (t.endswith("/") and topic.startswith(t)) for t in LATCHED_TOPICS)


def _snapshot_every(config: RunConfig) -> int:
    return max(1, config.scenario.episodes // SNAPSHOTS_PER_RUN)


def _start_state(
    config: RunConfig,
    snapshots: dict[int, bytes],
    first: int,
    registry: TeacherSource | None,
) -> tuple[int, bytes]:
    """``(restored episode, compressed snapshot at the start of first)``."""
    from edlc.experiment.snapshot import SnapshotError, capture_npz, compress, restore

    earlier = [e for e in snapshots if e <= first]
    restored = max(earlier) if earlier else 1
    if restored == first and first in snapshots:
        return restored, snapshots[first]
    sim = Simulation(config, registry=registry)
    models = [False] * len(sim.teachers)
    if earlier:
        try:
            restored, models = restore(sim, snapshots[restored])
        except SnapshotError as exc:
            raise CutError(f"the snapshot of episode {restored} does not restore: {exc}") from None
    captured: list[bytes] = []
    with run_recorder(io.BytesIO(), sim) as rec:  # the played-on episodes are not kept
        recorder = sim.recorder(rec)
        recorder.recorded_models(models)

        def at_end(result: EpisodeResult) -> None:
            if result.episode == first - 1:  # between episodes, as RunRecorder.snapshot sees it
                captured.append(compress(capture_npz(sim, first, recorder.models_recorded())))

        if first > restored:
            with contextlib.suppress(_Done):
                sim.play(recorder, _stop_after(first - 1, at_end), start_episode=restored)
        else:  # episode 1 without a snapshot: a fresh simulation is its start
            captured.append(compress(capture_npz(sim, 1, models)))
    return restored, captured[0]


def _play_cut(
    config: RunConfig,
    first: int,
    last: int,
    start: bytes,
    out: BinaryIO,
    *,
    registry: TeacherSource | None,
    extra: Mapping[str, Any],
    before: Callable[[Any], int],
) -> None:
    """Play episodes ``first..last`` from the snapshot ``start`` into ``out``.

    ``before(rec)`` writes what comes before the range (attachments, channels, latched state).
    """
    from edlc.experiment.snapshot import SnapshotError, restore, snapshot_name

    sim = Simulation(config, registry=registry)
    with run_recorder(out, sim, extra=extra) as rec:
        before(rec)
        first_tick = (first - 1) * config.scenario.ticks
        if (first - 1) % _snapshot_every(config):  # else the play records it, as the run did
            rec.add_attachment(snapshot_name(first), start, "application/zstd", tick=first_tick)
        recorder = sim.recorder(rec)
        try:
            episode, models = restore(sim, start)
        except SnapshotError as exc:
            raise CutError(f"the cut's start snapshot does not restore: {exc}") from None
        if episode != first:
            raise CutError(f"the cut's start snapshot is of episode {episode}, not {first}")
        recorder.recorded_models(models)
        if first == 1:
            recorder.graph(0, 1, "initial")  # written by the run's attach(), before the play
        with contextlib.suppress(_Done):
            sim.play(recorder, _stop_after(last), start_episode=first)


def _copy_before(path: Path, first_ns: int, *, attachments: bool, declare: bool) -> Any:
    """The ``before`` of :func:`_play_cut` taking its records from the file ``path``.

    Attachments (but snapshots), every channel (``declare``) and the latched messages before
    ``first_ns``. Returns a function of the recorder that returns the number of messages written.
    """
    from mcap.reader import make_reader

    from edlc.experiment.snapshot import SNAPSHOT_PREFIX

    classes = _classes()

    def before(rec: Any) -> int:
        dt = rec.dt_ns
        with open(path, "rb") as f:
            reader = make_reader(f)
            if attachments:
                for a in reader.iter_attachments():
                    if not a.name.startswith(SNAPSHOT_PREFIX):
                        rec.add_attachment(a.name, a.data, a.media_type, tick=a.log_time // dt)
            summary = reader.get_summary()
            if declare and summary is not None:
                for channel in sorted(summary.channels.values(), key=lambda c: c.id):
                    schema = summary.schemas.get(channel.schema_id)
                    cls = classes.get(schema.name if schema else "")
                    if cls is None:
                        raise CutError(f"{path}: topic {channel.topic} has no edlc schema")
                    rec.declare_channel(channel.topic, cls)
            last: dict[str, tuple[str, int, bytes]] = {}
            order: list[str] = []
            latched = (
                []
                if summary is None
                else [c.topic for c in summary.channels.values() if _latched(c.topic)]
            )  # (the reader skips the chunks without them)
            messages = (
                reader.iter_messages(topics=latched, ending_before=first_ns, log_time_order=False)
                if latched and first_ns > 0
                else ()
            )
            for schema, channel, message in messages:
                if message.log_time >= first_ns or not _latched(channel.topic):
                    continue
                if channel.topic not in last:
                    order.append(channel.topic)
                last[channel.topic] = (
                    schema.name if schema else "",
                    message.log_time,
                    message.data,
                )
        kept = sorted(order, key=lambda t: (last[t][1], order.index(t)))
        for topic in kept:
            name, log_time, data = last[topic]
            rec._emit(topic, classes[name], log_time // dt, data)
        if kept:
            rec.flush()
        return len(kept)

    return before


def _parse_range(config: RunConfig, cut_info: Any, episodes: tuple[int | None, int | None]) -> Any:
    low, high = 1, config.scenario.episodes
    if isinstance(cut_info, dict):  # a cut of a cut: within its range
        low, high = (int(x) for x in cut_info["episodes"])
    first = low if episodes[0] is None else int(episodes[0])
    last = high if episodes[1] is None else int(episodes[1])
    if not low <= first <= last <= high:
        raise CutError(
            f"--episodes {first}:{last}: the run has episodes {low}..{high} (A <= B, from {low})"
        )
    return first, last


def cut(
    parent: str | os.PathLike[str],
    episodes: tuple[int | None, int | None],
    out: str | os.PathLike[str],
    *,
    progress: Callable[[str], None] | None = None,
) -> CutResult:
    """Cut the episodes ``episodes`` (inclusive, from 1) of ``parent`` into the run file ``out``.

    Args:
        parent: The recorded run.
        episodes: ``(A, B)``; ``None`` for an open side (the first or the last episode).
        out: The cut's MCAP file (a partial file of its own, renamed when complete and checked).
        progress: Told what is being done.

    Returns:
        The :class:`CutResult`.

    Raises:
        CutError: A bad range, a run without snapshots, a fork, or a re-simulation that differs
            from the parent's range (nothing is written).
        EdlcError: The parent is not a complete edlc run.

    Example:
        >>> from edlc.experiment.cut import cut  # doctest: +SKIP
        >>> cut("runs/cat.mcap", (25, 27), "runs/cat-25-27.mcap").describe()  # doctest: +SKIP
        'cut cat.mcap episodes 25..27 -> runs/cat-25-27.mcap: ...'
    """
    from edlc.experiment.fork import _between
    from edlc.experiment.snapshot import can_snapshot
    from edlc.experiment.verify import _artifact_registry, first_difference, recorded_config

    parent = Path(parent)
    recorded, config = recorded_config(parent)
    extra = recorded.info.extra
    if isinstance(extra.get("fork"), dict):
        raise CutError(f"{parent}: is a fork; cut its parent, or fork the cut")
    cut_info = extra.get("cut")
    first, last = _parse_range(config, cut_info, episodes)
    final, partial = _output_paths(Path(out))
    if final.exists() and final.resolve() == parent.resolve():
        raise CutError(f"{final}: is the run being cut; write the cut elsewhere")
    registry = _artifact_registry(recorded)
    if not can_snapshot(Simulation(config, registry=registry)):
        raise CutError(
            f"{parent}: has no snapshots to start a cut from (only runs of the bundled rescue "
            "design in the graph world have them)"
        )
    snapshots = _snapshot_episodes(recorded.attachments)
    if isinstance(cut_info, dict) and not any(e <= first for e in snapshots):
        raise CutError(f"{parent}: a cut without its start snapshot")
    if progress:
        progress(f"restoring {parent.name} at the start of episode {first}")
    restored, start = _start_state(config, snapshots, first, registry)
    ticks = config.scenario.ticks
    dt = recorded.info.dt_ns
    first_ns, end_ns = (first - 1) * ticks * dt, last * ticks * dt
    lineage = {
        "parent": parent.name,
        "parent_sha256": _sha256(parent),
        "episodes": [first, last],
        "ticks": [(first - 1) * ticks, last * ticks],
        "restored_from": restored,
    }
    if isinstance(cut_info, dict):
        lineage["parent_cut"] = cut_info
    if progress:
        progress(f"re-recording episodes {first}..{last}")
    make_folder(final)
    with OutputLock(final), refused_writes(final, "the cut was not written"):
        try:
            latched: list[int] = []
            copy = _copy_before(parent, first_ns, attachments=True, declare=True)

            def before(rec: Any) -> int:
                latched.append(copy(rec))
                return latched[-1]

            with open(partial, "xb") as f:
                _play_cut(
                    config, first, last, start, f,
                    registry=registry, extra={"cut": lineage}, before=before,
                )  # fmt: skip
            difference, _, _ = first_difference(
                _between(parent, first_ns, end_ns), _between(partial, first_ns, end_ns), dt
            )
            if difference is not None:
                raise CutError(
                    f"{parent}: episodes {first}..{last} do not re-simulate "
                    f"({difference.describe()}); nothing written"
                )
            from edlc.experiment.verify import iter_messages

            messages = sum(1 for _ in iter_messages(partial))
            fsync_file(partial)
            os.replace(partial, final)
            fsync_dir(final.parent)
        finally:
            if partial.exists():
                partial.unlink()
    return CutResult(final, parent, first, last, restored, messages, latched[0] if latched else 0)


def replay_cut(
    path: Path,
    recorded: Any,
    config: RunConfig,
    out: BinaryIO,
    *,
    registry: TeacherSource | None,
) -> None:
    """Re-create the cut recorded in ``path`` into ``out`` from its own start snapshot.

    The records before its range (the latched state) are taken from the cut itself; the
    episodes of its range are re-simulated (what ``replay --verify`` compares).

    Raises:
        EdlcError: The cut's record or start snapshot is missing or damaged.
    """
    from edlc.experiment.snapshot import snapshot_name

    info = recorded.info.extra.get("cut")
    try:
        first, last = (int(x) for x in info["episodes"])
    except (KeyError, TypeError, ValueError) as exc:
        raise EdlcError(f"{path}: the recorded cut range is damaged: {exc}") from None
    attachment = recorded.attachments.get(snapshot_name(first))
    if attachment is None:
        raise EdlcError(f"{path}: the cut's start snapshot {snapshot_name(first)} is missing")
    first_ns = (first - 1) * config.scenario.ticks * recorded.info.dt_ns
    copy = _copy_before(path, first_ns, attachments=False, declare=False)
    _play_cut(
        config, first, last, attachment.data, out,
        registry=registry, extra={"cut": info}, before=copy,
    )  # fmt: skip
