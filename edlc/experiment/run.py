"""Playing a run and recording it: :func:`run`.

:func:`run` builds the run's parts (:class:`~edlc.experiment.loop.Simulation`), opens the
recorder with the run's metadata, plays every episode into it and renames the finished file into
place, so that an existing good file is never replaced by a half-written one.

Writers of one path cannot collide (:mod:`edlc.record.output`): a run takes the path's lock first
(a second run of the same ``-o`` is refused at once, naming the first one's pid), writes its own
``NAME.mcap.<pid>-<hex>.partial`` and renames it with one ``os.replace``. A write the file system
refuses (a full disk, a read-only folder) is one :class:`OutputError` line saying what was kept.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

from edlc.experiment.config import EpisodeResult, RunConfig, RunInterrupted, RunResult
from edlc.experiment.loop import Simulation
from edlc.record.output import (
    OutputError,
    OutputLock,
    check_output_path,
    fsync_dir,
    fsync_file,
    is_write_error,
    make_folder,
    partial_files,
    partial_path,
    write_failure,
)
from edlc.teachers.base import TeacherSource
from edlc.xbt.io import digest

if TYPE_CHECKING:
    from edlc.record import Recorder

__all__ = ["OutputError", "run"]


def _output_paths(out: Path) -> tuple[Path, Path]:
    """The final path of a recording and a new partial path for it, checked before any work.

    Raises:
        OutputError: An empty path, a directory, or a parent that is a file.
    """
    final = check_output_path(out)
    return final, partial_path(final)


def run_recorder(
    target: Path | BinaryIO,
    sim: Simulation,
    *,
    flush_every_ticks: int | None = None,
    extra: Mapping[str, Any] | None = None,
    exclusive: bool = False,
    recorder: Callable[..., Recorder] | None = None,
) -> Recorder:
    """The recorder of a simulation's run: its ``edlc.run`` record made from its config.

    ``recorder`` makes it, called like :class:`~edlc.record.Recorder` (the default).
    """
    from edlc.record import Recorder

    config = sim.config
    return (recorder or Recorder)(
        target,
        dt_ns=sim.dt_ns,
        config=config.to_dict(),
        seed=config.scenario.seed,
        teacher_versions=sim.teacher_versions(),
        design_digest=digest(config.tree),
        flush_every_ticks=flush_every_ticks,
        extra=extra,
        exclusive=exclusive,
    )


def run(
    config: RunConfig,
    out: str | os.PathLike[str] | BinaryIO | None,
    *,
    progress: Callable[[EpisodeResult], None] | None = None,
    registry: TeacherSource | None = None,
    flush_every_ticks: int | None = None,
    on_partial: Callable[[Path], None] | None = None,
    recorder: Callable[..., Recorder] | None = None,
) -> RunResult:
    """Play a run and record it.

    The recording is written to a partial file of its own (``out + ".<pid>-<hex>.partial"``)
    and renamed to ``out`` only when the run is complete, so an existing good file is never
    replaced by a half-written one. While it runs, the run holds ``out``'s lock: a second run of
    the same ``out`` is refused at once. When it is complete, leftover partial files of ``out``
    (older interrupted attempts) are removed. On Ctrl-C the partial file is closed properly
    (readable, with a summary) and :class:`RunInterrupted` names it.

    Args:
        config: The run.
        out: The MCAP file to write, an open binary stream, or ``None`` to run without recording.
        progress: Called after every episode.
        registry: Where ``name@version`` teacher specs come from (e.g.
            :func:`edlc.lifecycle.registry.open_registry`); needed only for such specs.
        flush_every_ticks: Extra flushes (the recording is flushed at every episode anyway).
        on_partial: Called with the partial file's path once it is created (a live view).
        recorder: Makes the run's recorder, called with the arguments of
            :class:`~edlc.record.Recorder` (the default): e.g. a subclass that also keeps some
            of what it writes in memory (a sweep's metrics). The file is the same.

    Raises:
        TeacherError: A ``name@version`` teacher without a ``registry``.
        RunInterrupted: Ctrl-C during the run.
        OutputBusyError: Another run is writing ``out``.
        OutputError: A bad ``out``, or the file system refused a write (a full disk, a read-only
            folder): the message names the file and what was kept.
    """
    if out is None or not isinstance(out, str | os.PathLike):
        sim = Simulation(config, registry=registry)
        started = time.perf_counter()
        if out is None:
            sim.play(None, progress)
        else:
            with run_recorder(
                out, sim, flush_every_ticks=flush_every_ticks, recorder=recorder
            ) as rec:
                sim.play(sim.attach(rec), progress)
        return sim.result(None, time.perf_counter() - started)
    final = check_output_path(out)
    make_folder(final)
    with OutputLock(final) as lock:  # refused at once, before the run is built
        sim = Simulation(config, registry=registry)
        started = time.perf_counter()
        _record(sim, final, progress, flush_every_ticks, on_partial, recorder)
        if lock.held:  # no other writer of `final` is alive: the other partials are leftovers
            for leftover in partial_files(final):
                with contextlib.suppress(OSError):
                    leftover.unlink()
    return sim.result(final, time.perf_counter() - started)


def _record(
    sim: Simulation,
    final: Path,
    progress: Callable[[EpisodeResult], None] | None,
    flush_every_ticks: int | None,
    on_partial: Callable[[Path], None] | None,
    recorder: Callable[..., Recorder] | None = None,
) -> None:
    """Play ``sim`` into a new partial file of ``final`` and rename it into place."""
    partial = partial_path(final)
    saved = 0  # the last episode whose flush reached the file

    def episode_done(result: EpisodeResult) -> None:
        nonlocal saved
        saved = result.episode
        if progress is not None:
            progress(result)

    try:
        with run_recorder(
            partial, sim, flush_every_ticks=flush_every_ticks, exclusive=True, recorder=recorder
        ) as rec:
            if on_partial is not None:
                on_partial(partial)
            sim.play(sim.attach(rec), episode_done)
    except KeyboardInterrupt:
        raise RunInterrupted(
            f"interrupted at tick {sim.tick}; the recording up to there is in {partial}"
        ) from None
    except OSError as exc:
        if not is_write_error(exc):
            raise
        raise _refused(final, partial, exc, saved) from None
    try:
        fsync_file(partial)
        os.replace(partial, final)
    except OSError as exc:
        if not is_write_error(exc):
            raise
        raise write_failure(
            final, exc, f"the complete recording is in {partial}; move it to {final}"
        ) from None
    fsync_dir(final.parent)


def _refused(final: Path, partial: Path, exc: OSError, saved: int) -> OutputError:
    """The error of a write refused during a run: what the partial file keeps, if anything."""
    earlier = f"{final} is as it was" if final.exists() else ""
    if saved == 0:
        with contextlib.suppress(OSError):
            partial.unlink()  # nothing worth keeping, and on a full disk the space counts
        kept = "no episode was complete: nothing was kept" + (f" ({earlier})" if earlier else "")
    else:
        target = final.with_name(final.stem + "-recovered" + final.suffix) if earlier else final
        kept = (
            f"the recording up to episode {saved} is in {partial}; recover it with: "
            f"edlc recover {partial} -o {target}"
        )
    return write_failure(final, exc, f"{kept}")
