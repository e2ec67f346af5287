"""``edlc sweep``: many recorded runs (seeds x scenarios x teacher settings), resumable.

A sweep spec (:mod:`edlc.lifecycle.sweep.spec`) expands into named points; each point is an
ordinary recorded run, ``<output>/<name>.mcap``. :func:`run_sweep` runs the points that are not
done yet on a :class:`~edlc.lifecycle.sweep.run.Backend` (a local process pool by default, or
Dask), isolates failures (``<name>.error.txt``: one line, then the traceback) and aggregates
everything recorded into ``results.parquet`` / ``results.csv``, ``summary.csv`` and
``reward.png`` (:mod:`edlc.lifecycle.sweep.results`).

Resuming: a point is done when its MCAP file is complete (the file has its summary: each run
writes its own ``<name>.mcap.<pid>-<hex>.partial`` and renames it only at the end) and records
the point's configuration; points with only ``.partial`` files, failed points and points whose
spec changed are run again (a complete run removes its point's leftover partial files). A point
that another process is writing (two sweeps into one folder) is refused by that run's lock and
fails with one line naming the other process. A run is a function of its configuration and
seed, so a point gives the same bytes wherever it runs.

Example::

    sweep = load_sweep("datasets/sweeps/tiny.toml")
    result = run_sweep(sweep, Backend.pool(2))
    print(result.summary)
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

from edlc.errors import EdlcError
from edlc.lifecycle.sweep.metrics import drop_cached, store_metrics
from edlc.lifecycle.sweep.run import Backend, PointOutcome, execute, execute_point
from edlc.lifecycle.sweep.spec import Sweep, SweepError, SweepPoint, SweepSpec, load_sweep
from edlc.record.output import OutputLock, partial_files, write_atomically

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

__all__ = [
    "Backend",
    "PointOutcome",
    "PointState",
    "Sweep",
    "SweepError",
    "SweepPoint",
    "SweepProgress",
    "SweepResult",
    "SweepSpec",
    "describe_points",
    "error_path",
    "execute_point",
    "load_sweep",
    "run_sweep",
    "survey",
]

State = Literal["done", "pending", "partial", "failed", "changed"]


@dataclass(frozen=True)
class PointState:
    """A point before the sweep runs.

    Attributes:
        point: The point.
        path: Its MCAP file.
        state: ``done`` (complete recording of this configuration: skipped), ``pending`` (no
            file), ``partial`` (an interrupted or damaged recording), ``failed`` (an error file
            from an earlier attempt) or ``changed`` (a complete recording of another
            configuration: the spec changed since).
    """

    point: SweepPoint
    path: Path
    state: State


class SweepProgress(Protocol):
    """What :func:`run_sweep` reports while it runs (the CLI's progress bar)."""

    def start(self, total: int, skipped: int) -> None:
        """``total`` points will run; ``skipped`` are done already."""

    def done(self, outcome: PointOutcome) -> None:
        """A point finished (``ok`` or ``failed``)."""


@dataclass
class SweepResult:
    """What :func:`run_sweep` returns.

    Attributes:
        sweep: The sweep.
        outcomes: Point name -> outcome, every point in spec order (``ok``, ``failed``,
            ``skipped``, ``interrupted`` or ``pending`` for points that did not run).
        table: The results table (also ``results.parquet`` / ``results.csv``).
        summary: Statistics per configuration across seeds (also ``summary.csv``).
        interrupted: Ctrl-C stopped the sweep.
        wall_seconds: Time of the whole sweep.
        files: Written result files by name.
        backend: Where the points ran.
    """

    sweep: Sweep
    outcomes: dict[str, PointOutcome]
    table: pd.DataFrame
    summary: pd.DataFrame
    interrupted: bool
    wall_seconds: float
    files: dict[str, Path] = field(default_factory=dict)
    backend: str = ""

    def counts(self) -> dict[str, int]:
        """Number of points per status."""
        out: dict[str, int] = {}
        for outcome in self.outcomes.values():
            out[outcome.status] = out.get(outcome.status, 0) + 1
        return out

    def to_json(self) -> dict[str, Any]:
        """JSON-ready summary: counts, timing, files and the summary table's rows."""
        return {
            "output": str(self.sweep.output),
            "backend": self.backend,
            "interrupted": self.interrupted,
            "wall_seconds": round(self.wall_seconds, 3),
            "points": self.counts(),
            "failed": {n: o.error for n, o in self.outcomes.items() if o.status == "failed"},
            "files": {k: str(v) for k, v in self.files.items()},
            "summary": json.loads(self.summary.to_json(orient="records")),
        }


def error_path(path: Path) -> Path:
    """The error file of a point's MCAP file (``<name>.error.txt``)."""
    return path.with_name(path.name.removesuffix(".mcap") + ".error.txt")


def _recorded_config(path: Path) -> dict[str, Any] | None:
    """The ``edlc.run`` config of a complete MCAP file, or ``None`` when it is not complete."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            if reader.get_summary() is None:
                return None
            for record in reader.iter_metadata():
                if record.name == "edlc.run":
                    return json.loads(record.metadata.get("config", "null")) or {}
    except Exception:  # not MCAP, truncated, unreadable: not a complete recording
        return None
    return {}


def _expected_config(point: SweepPoint) -> dict[str, Any] | None:
    try:
        config = point.config().to_dict()
    except Exception:  # an invalid parameter: the point will fail when it runs
        return None
    return json.loads(json.dumps(config, sort_keys=True, default=str))


def _is_done(st: PointState) -> bool:
    recorded = _recorded_config(st.path) if st.path.exists() else None
    return recorded is not None and recorded == _expected_config(st.point)


def _listing(folder: Path) -> set[str] | None:
    """The names in ``folder`` (empty if it does not exist; ``None`` if it cannot be listed)."""
    try:
        return set(os.listdir(folder))
    except FileNotFoundError:
        return set()
    except OSError:
        return None


def survey(sweep: Sweep) -> list[PointState]:
    """The state of every point on disk (what a sweep would skip and what it would run).

    The output folder is listed once: a point costs no file system call unless a file of its own
    is there (a glob per point would read the whole folder once a point).
    """
    names = _listing(sweep.output)
    partial_of: set[str] | None = None  # the final names some *.partial file may belong to
    if names is not None:
        stems = [n.removesuffix(".partial") for n in names if n.endswith(".partial")]
        partial_of = {*stems, *(stem.rpartition(".")[0] for stem in stems)}

    def there(path: Path) -> bool:
        return path.exists() if names is None else path.name in names

    states: list[PointState] = []
    for point in sweep.points:
        path = sweep.path(point)
        state: State = "pending"
        if there(path):
            recorded = _recorded_config(path)
            if recorded is None:
                state = "partial"
            elif recorded == _expected_config(point):
                state = "done"
            else:
                state = "changed"
        elif (partial_of is None or path.name in partial_of) and partial_files(path):
            state = "partial"
        elif there(error_path(path)):
            state = "failed"
        states.append(PointState(point, path, state))
    return states


def run_sweep(
    sweep: Sweep,
    backend: Backend | None = None,
    *,
    limit: int | None = None,
    registry: str | os.PathLike[str] | None = None,
    progress: SweepProgress | None = None,
    write: bool = True,
) -> SweepResult:
    """Run the points of ``sweep`` that are not done, then aggregate every recorded point.

    Args:
        sweep: From :func:`load_sweep`.
        backend: Where points run (default: a process pool of the CPU count).
        limit: Run at most this many of the points that are not done (the rest stay pending).
        registry: Teacher registry folder for ``name@version`` teachers.
        progress: Told how many points will run and of each one that finishes.
        write: Write the result files (``results.*``, ``summary.csv``, ``reward.png``).

    Returns:
        The outcome of every point, the results table and the summary.

    Raises:
        SweepError: The backend cannot be used (no scheduler, workers without edlc, ...).
    """
    from edlc.lifecycle.sweep.results import collect, summarise, write_results

    backend = backend or Backend.pool()
    started, wall_start = time.perf_counter(), time.time() - 1.0
    states = survey(sweep)
    outcomes: dict[str, PointOutcome] = {}
    todo: list[PointState] = []
    for st in states:
        if st.state == "done":
            outcomes[st.point.name] = PointOutcome(st.point.name, "skipped")
        else:
            todo.append(st)
    if limit is not None:
        todo = todo[: max(limit, 0)]
    sweep.output.mkdir(parents=True, exist_ok=True)
    if progress is not None:
        progress.start(len(todo), len(outcomes))
    paths = {st.point.name: st.path for st in todo}

    def finished(point: SweepPoint, outcome: PointOutcome) -> None:
        path = paths[point.name]
        outcome = _settle(path, outcome, backend)
        outcomes[point.name] = outcome
        if progress is not None:
            progress.done(outcome)

    tasks = [(st.point, str(st.path)) for st in todo]
    reg = None if registry is None else os.fspath(registry)
    interrupted = execute(tasks, backend, finished, reg)
    for st in states:
        if st.point.name not in outcomes and interrupted and _is_done(st):
            outcomes[st.point.name] = PointOutcome(st.point.name, "ok")  # finished while stopping
            error_path(st.path).unlink(missing_ok=True)
        if st.point.name not in outcomes:
            stopped = interrupted and any(
                _stopped_after(p, wall_start) for p in partial_files(st.path)
            )
            outcomes[st.point.name] = PointOutcome(
                st.point.name, "interrupted" if stopped else "pending"
            )
    ordered = {p.name: outcomes[p.name] for p in sweep.points}
    table, episodes = collect(sweep, ordered)
    summary = summarise(table, sweep.points)
    files = write_results(sweep.output, table, summary, episodes, sweep.points) if write else {}
    return SweepResult(
        sweep,
        ordered,
        table,
        summary,
        interrupted,
        time.perf_counter() - started,
        files,
        backend.describe(),
    )


def _settle(path: Path, outcome: PointOutcome, backend: Backend) -> PointOutcome:
    """Write what came back (bytes, error file) and check that the recording is here."""
    if outcome.status == "ok" and outcome.data is not None:
        outcome = _write_transferred(path, outcome)
    if outcome.status == "ok" and not path.exists():
        outcome = PointOutcome(
            outcome.name,
            "failed",
            outcome.wall_seconds,
            error=f"the worker wrote {path}, which is not visible here: use --transfer (results "
            "come back through the scheduler) or an output folder every worker shares",
        )
    err = error_path(path)
    if outcome.status == "ok":
        err.unlink(missing_ok=True)
        if outcome.metrics is not None:
            store_metrics(path, outcome.metrics)
            outcome.metrics = None
    elif outcome.status == "failed":
        drop_cached(path)
        err.write_text(
            f"{outcome.error}\n\n{outcome.traceback or ''}".rstrip() + "\n", encoding="utf-8"
        )
    return outcome


def _stopped_after(partial: Path, wall_start: float) -> bool:
    try:
        return partial.stat().st_mtime >= wall_start
    except OSError:  # gone meanwhile
        return False


def _write_transferred(path: Path, outcome: PointOutcome) -> PointOutcome:
    """Write a recording that came back through the scheduler, as a local run would."""
    data, outcome.data = outcome.data or b"", None
    try:
        with OutputLock(path) as lock:
            write_atomically(path, lambda f: f.write(data))
            if lock.held:
                for leftover in partial_files(path):
                    leftover.unlink(missing_ok=True)
    except EdlcError as exc:  # another run writes the point, a full disk: the point failed
        return PointOutcome(outcome.name, "failed", outcome.wall_seconds, error=str(exc))
    return outcome


def describe_points(states: Sequence[PointState]) -> list[dict[str, Any]]:
    """Rows for ``--dry-run``: name, state and parameters of every point."""
    return [{"name": st.point.name, "state": st.state, **st.point.labels()} for st in states]
