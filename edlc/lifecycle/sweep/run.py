"""Running sweep points: one point as a plain function, and the executors that run many.

:func:`execute_point` runs one :class:`~edlc.lifecycle.sweep.spec.SweepPoint` as an ordinary
recorded run and never raises for the point's own problems: it returns a :class:`PointOutcome`
(``ok``, ``failed`` with a one-line error and the traceback, or ``interrupted``).

:class:`Backend` says where points run: ``serial`` (in this process, one after the other),
``pool`` (a local :class:`~concurrent.futures.ProcessPoolExecutor`, ``forkserver`` or ``spawn``
start method) or ``dask`` (a ``distributed.Client``: a running scheduler, a ``LocalCluster``
started here, or a client you pass in). :func:`execute` drives any of them and stops cleanly on
Ctrl-C: pending points are cancelled, running local points are stopped (their partial file is
closed properly and the point re-run next time), and what finished is reported.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import signal
import time
import traceback
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from edlc.errors import EdlcError
from edlc.lifecycle.sweep.spec import SweepError, SweepPoint

if TYPE_CHECKING:  # pragma: no cover - typing only
    from edlc.lifecycle.sweep.tap import RunTap

__all__ = ["Backend", "PointOutcome", "execute", "execute_point"]

Task = tuple[SweepPoint, str | None]
"""A point and its output file (``None``: return the recording's bytes instead)."""


@dataclass
class PointOutcome:
    """What became of one point.

    Attributes:
        name: The point's name.
        status: ``ok``, ``failed``, ``interrupted``, or (set by the sweep) ``skipped``.
        wall_seconds: Time the point took where it ran (``nan`` when it did not run).
        error: One-line error (failed points).
        traceback: The formatted traceback (failed points).
        data: The recording's bytes (``transfer`` mode; dropped once written).
        metrics: The recording's metrics, computed where it ran from what the run kept in
            memory (:func:`~edlc.lifecycle.sweep.metrics.tapped_metrics`; from the file if that
            failed); ``None`` when both failed (the sweep computes them later).
    """

    name: str
    status: str
    wall_seconds: float = float("nan")
    error: str | None = None
    traceback: str | None = None
    data: bytes | None = None
    metrics: dict[str, Any] | None = None


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    if isinstance(exc, EdlcError):
        return text or type(exc).__name__
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def execute_point(point: SweepPoint, out: str | None, registry: str | None = None) -> PointOutcome:
    """Run one point and record it; the point's errors are returned, not raised.

    Args:
        point: The point.
        out: The MCAP file (written as a partial file of its own, renamed when complete), or
            ``None`` to record into memory and return the bytes in :attr:`PointOutcome.data`.
        registry: Teacher registry folder for ``name@version`` teachers (``None``: default).
    """
    from edlc.experiment import RunInterrupted, run
    from edlc.lifecycle.registry import open_registry
    from edlc.lifecycle.sweep.tap import RunTap

    started = time.perf_counter()
    data: bytes | None = None
    tap = RunTap()  # keeps what the metrics read while the file is written
    try:
        config = point.config()
        source = open_registry(registry)  # the worker opens it: teachers are loaded here
        if out is None:
            import io

            buffer = io.BytesIO()
            run(config, buffer, registry=source, recorder=tap.recorder)
            data = buffer.getvalue()
        else:
            run(config, out, registry=source, recorder=tap.recorder)
    except (RunInterrupted, KeyboardInterrupt):
        return PointOutcome(point.name, "interrupted", time.perf_counter() - started)
    except Exception as exc:
        return PointOutcome(
            point.name,
            "failed",
            time.perf_counter() - started,
            error=_one_line(exc),
            traceback=traceback.format_exc(),
        )
    wall = time.perf_counter() - started
    return PointOutcome(point.name, "ok", wall, data=data, metrics=_metrics(out, data, tap))


def _metrics(out: str | None, data: bytes | None, tap: RunTap) -> dict[str, Any] | None:
    """The metrics of the recording just made (``None`` if they cannot be computed here).

    From what the run kept in memory (:func:`~edlc.lifecycle.sweep.metrics.tapped_metrics`);
    should that fail, from the recording, read back.
    """
    import tempfile

    from edlc.lifecycle.sweep.metrics import point_metrics, tapped_metrics

    try:
        return tapped_metrics(tap, out)
    except Exception:  # the file is the record: read it back
        logging.getLogger(__name__).debug("metrics from memory failed", exc_info=True)
    try:
        if out is not None:
            return point_metrics(out)
        with tempfile.TemporaryDirectory(prefix="edlc-sweep-") as tmp:
            path = f"{tmp}/run.mcap"
            with open(path, "wb") as f:
                f.write(data or b"")
            return point_metrics(path)
    except Exception:  # the sweep tries again where the results are gathered
        return None


@dataclass(frozen=True)
class Backend:
    """Where the points of a sweep run.

    Attributes:
        kind: ``serial``, ``pool`` or ``dask``.
        workers: Pool processes, or workers of a ``LocalCluster`` started for the sweep.
        scheduler: Address of a running Dask scheduler (``tcp://host:8786``).
        client: A ``distributed.Client`` to use (not closed by the sweep).
        transfer: Dask only: workers send the recordings back through the scheduler instead of
            writing them (for clusters without a filesystem shared with this machine).
        connect_timeout: Seconds to wait for the scheduler (and then for a first worker).
    """

    kind: Literal["serial", "pool", "dask"] = "pool"
    workers: int = 1
    scheduler: str | None = None
    client: Any = None
    transfer: bool = False
    connect_timeout: float = 30.0

    @classmethod
    def pool(cls, workers: int | None = None) -> Backend:
        """A local process pool (``workers`` default: the CPU count; 0: in this process)."""
        import os

        n = (os.cpu_count() or 1) if workers is None else workers
        if n < 0:
            raise SweepError(f"--workers: must be >= 0, got {n}")
        return cls("serial") if n == 0 else cls("pool", workers=n)

    @classmethod
    def dask(
        cls,
        scheduler: str | None = None,
        *,
        local: int | None = None,
        client: Any = None,
        transfer: bool = False,
        connect_timeout: float = 30.0,
    ) -> Backend:
        """A Dask cluster: a scheduler address, a LocalCluster of ``local`` workers, or a client."""
        if sum(x is not None for x in (scheduler, local, client)) != 1:
            raise SweepError("give exactly one of a scheduler address, --dask-local N or a client")
        if local is not None and local < 1:
            raise SweepError(f"--dask-local: must be >= 1, got {local}")
        return cls(
            "dask",
            workers=local or 0,
            scheduler=scheduler,
            client=client,
            transfer=transfer,
            connect_timeout=connect_timeout,
        )

    def describe(self) -> str:
        """A short label (``pool of 2 processes``, ``Dask at tcp://...``)."""
        if self.kind == "serial":
            return "this process"
        if self.kind == "pool":
            return f"a pool of {self.workers} process{'es' if self.workers != 1 else ''}"
        if self.client is not None:
            return "a Dask client"
        if self.scheduler is not None:
            return f"the Dask scheduler at {self.scheduler}"
        return f"a Dask LocalCluster of {self.workers} worker{'s' if self.workers != 1 else ''}"


Done = Callable[[SweepPoint, PointOutcome], None]


def execute(
    tasks: Sequence[Task], backend: Backend, on_done: Done, registry: str | None = None
) -> bool:
    """Run ``tasks`` on ``backend``, calling ``on_done`` as each finishes (in this process).

    Returns:
        Whether the sweep was interrupted (Ctrl-C); points that did not finish are not reported.
    """
    if not tasks:
        return False
    if backend.kind == "serial":
        return _run_serial(tasks, on_done, registry)
    if backend.kind == "pool":
        return _run_pool(tasks, backend.workers, on_done, registry)
    return _run_dask(tasks, backend, on_done, registry)


# ---------------------------------------------------------------------------- in-process
def _run_serial(tasks: Sequence[Task], on_done: Done, registry: str | None) -> bool:
    try:
        for point, out in tasks:
            outcome = execute_point(point, out, registry)
            if outcome.status == "interrupted":
                return True
            on_done(point, outcome)
    except KeyboardInterrupt:
        return True
    return False


# ---------------------------------------------------------------------------- process pool
_STOP: Any = None  # a multiprocessing Event in pool workers: set when the sweep is interrupted


def _pool_init(stop: Any) -> None:
    global _STOP
    _STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # idle workers ignore Ctrl-C


def _stop_point(signum: int, frame: Any) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # once: the run closes its file undisturbed
    raise KeyboardInterrupt


def _pool_call(point: SweepPoint, out: str | None, registry: str | None) -> PointOutcome:
    try:
        signal.signal(signal.SIGINT, _stop_point)  # armed first, then the stop flag is read
        if _STOP is not None and _STOP.is_set():
            return PointOutcome(point.name, "interrupted")
        return execute_point(point, out, registry)
    except KeyboardInterrupt:
        return PointOutcome(point.name, "interrupted")
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _start_method() -> str:
    methods = multiprocessing.get_all_start_methods()
    return "forkserver" if "forkserver" in methods else "spawn"


def _run_pool(tasks: Sequence[Task], workers: int, on_done: Done, registry: str | None) -> bool:
    import os
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context(_start_method())
    if ctx.get_start_method() == "forkserver":  # workers fork with the run's modules imported
        ctx.set_forkserver_preload(
            [
                "edlc.lifecycle.sweep.run",
                "edlc.experiment.loop",
                "edlc.lifecycle.sweep.metrics",
                "edlc.lifecycle.sweep.tap",
                "edlc.feedback.metrics",
                "edlc.record.reader",
            ]
        )
    stop = ctx.Event()
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(tasks)),
        mp_context=ctx,
        initializer=_pool_init,
        initargs=(stop,),
    )
    futures = {pool.submit(_pool_call, point, out, registry): point for point, out in tasks}
    pending = set(futures)
    interrupted = False
    try:
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in done:
                outcome = _pool_outcome(fut, futures[fut])
                if outcome.status == "interrupted":
                    interrupted = True
                else:
                    on_done(futures[fut], outcome)
            if interrupted:
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        interrupted = True
        stop.set()
        for fut in pending:
            fut.cancel()
        for pid in list(getattr(pool, "_processes", None) or {}):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGINT)  # running points stop at the next tick
        try:
            for fut in wait(pending, timeout=60).done:
                if not fut.cancelled():
                    outcome = _pool_outcome(fut, futures[fut])
                    if outcome.status != "interrupted":
                        on_done(futures[fut], outcome)
        except KeyboardInterrupt:
            pass
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return interrupted


def _pool_outcome(fut: Any, point: SweepPoint) -> PointOutcome:
    if fut.cancelled():
        return PointOutcome(point.name, "interrupted")
    exc = fut.exception()
    if exc is None:
        return fut.result()
    if isinstance(exc, KeyboardInterrupt):
        return PointOutcome(point.name, "interrupted")
    text = "".join(traceback.format_exception(exc))
    return PointOutcome(
        point.name, "failed", error=f"worker process failed: {_one_line(exc)}", traceback=text
    )


# ---------------------------------------------------------------------------- Dask
def _run_dask(tasks: Sequence[Task], backend: Backend, on_done: Done, registry: str | None) -> bool:
    from distributed import as_completed

    client, close = _dask_client(backend)
    futures: list[Any] = []
    try:
        _check_workers(client, backend)
        token = uuid.uuid4().hex[:8]  # task keys only; nothing of it reaches a recording
        by_key: dict[Any, SweepPoint] = {}
        for point, out in tasks:
            fut = client.submit(
                execute_point,
                point,
                None if backend.transfer else out,
                registry,
                key=f"edlc-sweep-{token}-{point.name}",
                pure=False,
            )
            by_key[fut.key] = point
            futures.append(fut)
        try:
            for fut in as_completed(futures):
                point = by_key[fut.key]
                outcome = _dask_outcome(fut, point)
                if outcome.status != "interrupted":
                    on_done(point, outcome)
        except KeyboardInterrupt:
            client.cancel([f for f in futures if not f.done()])
            return True
        return False
    finally:
        close()


def _dask_client(backend: Backend) -> tuple[Any, Callable[[], None]]:
    from distributed import Client, LocalCluster

    if backend.client is not None:
        return backend.client, lambda: None
    if backend.scheduler is None:
        cluster = LocalCluster(
            n_workers=backend.workers,
            processes=True,
            threads_per_worker=1,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        client = Client(cluster)

        def close_local() -> None:
            client.close()
            cluster.close()

        return client, close_local
    try:
        client = Client(backend.scheduler, timeout=backend.connect_timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(
            f"cannot connect to the Dask scheduler at {backend.scheduler}: {_one_line(exc)}"
        ) from None
    return client, client.close


def _check_workers(client: Any, backend: Backend) -> None:
    """Every worker must run the same edlc version (a run's bytes depend on it)."""
    import importlib.metadata

    if not client.scheduler_info().get("workers"):
        wait = max(backend.connect_timeout, 1.0)
        try:
            client.wait_for_workers(1, timeout=wait)
        except TimeoutError:
            raise SweepError(
                f"no Dask worker joined {backend.describe()} within {wait:g} s"
            ) from None
    here = importlib.metadata.version("edlc")
    found = client.run(importlib.metadata.version, "edlc", on_error="return")
    for worker, version in sorted(found.items()):
        if isinstance(version, BaseException):
            raise SweepError(
                f"Dask worker {worker} cannot import edlc ({_one_line(version)}): "
                f"install edlc {here} on every worker"
            )
        if version != here:
            raise SweepError(
                f"Dask worker {worker} has edlc {version}, this machine {here}: "
                "install the same version everywhere (runs must be identical)"
            )


def _dask_outcome(fut: Any, point: SweepPoint) -> PointOutcome:
    if fut.status == "cancelled":
        return PointOutcome(point.name, "interrupted")
    if fut.status == "error":
        exc = fut.exception()
        tb = "".join(traceback.format_tb(fut.traceback())) if fut.traceback() else ""
        return PointOutcome(
            point.name, "failed", error=f"Dask task failed: {_one_line(exc)}", traceback=tb
        )
    return fut.result()
