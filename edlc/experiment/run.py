"""Playing a run and recording it: :func:`run`.

:func:`run` builds the run's parts (:class:`~edlc.experiment.loop.Simulation`), opens the
recorder with the run's metadata, plays every episode into it and renames the finished file into
place, so that an existing good file is never replaced by a half-written one.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

from edlc.errors import EdlcError
from edlc.experiment.config import EpisodeResult, RunConfig, RunInterrupted, RunResult
from edlc.experiment.loop import Simulation
from edlc.teachers.base import TeacherSource
from edlc.xbt.io import digest

if TYPE_CHECKING:
    from edlc.record import Recorder

__all__ = ["OutputError", "run"]


class OutputError(EdlcError):
    """The output path of a run cannot take a recording (checked before the run starts)."""


def _output_paths(out: Path) -> tuple[Path, Path]:
    """The final and the ``.partial`` path of a recording, checked before any work is done.

    Raises:
        OutputError: An empty path, a directory, or a parent that is a file.
    """
    if str(out) in ("", "."):
        raise OutputError("output: an empty path (give a file name, e.g. -o runs/try.mcap)")
    out = Path(out)
    partial = out.with_name(out.name + ".partial")
    for path in (out, partial):
        if path.is_dir():
            raise OutputError(f"{path}: is a directory (give a file name inside it)")
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"{out}: {parent} is a file, not a folder")
    return out, partial


def run_recorder(
    target: Path | BinaryIO,
    sim: Simulation,
    *,
    flush_every_ticks: int | None = None,
    extra: Mapping[str, Any] | None = None,
) -> Recorder:
    """The recorder of a simulation's run: its ``edlc.run`` record made from its config."""
    from edlc.record import Recorder

    config = sim.config
    return Recorder(
        target,
        dt_ns=sim.dt_ns,
        config=config.to_dict(),
        seed=config.scenario.seed,
        teacher_versions=sim.teacher_versions(),
        design_digest=digest(config.tree),
        flush_every_ticks=flush_every_ticks,
        extra=extra,
    )


def run(
    config: RunConfig,
    out: str | os.PathLike[str] | BinaryIO | None,
    *,
    progress: Callable[[EpisodeResult], None] | None = None,
    registry: TeacherSource | None = None,
    flush_every_ticks: int | None = None,
) -> RunResult:
    """Play a run and record it.

    The recording is written to ``out + ".partial"`` and renamed to ``out`` only when the run is
    complete, so an existing good file is never replaced by a half-written one. On Ctrl-C the
    partial file is closed properly (readable, with a summary) and :class:`RunInterrupted` names
    it.

    Args:
        config: The run.
        out: The MCAP file to write, an open binary stream, or ``None`` to run without recording.
        progress: Called after every episode.
        registry: Where ``name@version`` teacher specs come from (e.g.
            :func:`edlc.lifecycle.registry.open_registry`); needed only for such specs.
        flush_every_ticks: Extra flushes (the recording is flushed at every episode anyway).

    Raises:
        TeacherError: A ``name@version`` teacher without a ``registry``.
        RunInterrupted: Ctrl-C during the run.
    """
    paths = _output_paths(Path(out)) if isinstance(out, str | os.PathLike) else None
    sim = Simulation(config, registry=registry)
    started = time.perf_counter()
    if out is None:
        sim.play(None, progress)
        return sim.result(None, time.perf_counter() - started)

    def open_recorder(target: Path | BinaryIO) -> Recorder:
        return run_recorder(target, sim, flush_every_ticks=flush_every_ticks)

    if not isinstance(out, str | os.PathLike):
        with open_recorder(out) as rec:
            sim.play(sim.attach(rec), progress)
        return sim.result(None, time.perf_counter() - started)
    assert paths is not None  # a path-like `out`
    final, partial = paths
    final.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open_recorder(partial) as rec:
            sim.play(sim.attach(rec), progress)
    except KeyboardInterrupt:
        raise RunInterrupted(
            f"interrupted at tick {sim.tick}; the recording up to there is in {partial}"
        ) from None
    os.replace(partial, final)
    return sim.result(final, time.perf_counter() - started)
