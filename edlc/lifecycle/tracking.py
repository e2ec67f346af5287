"""Tracking recorded runs in MLflow, after the fact and from the files: :func:`track`.

An optional extra (``pip install 'edlc[mlflow]'``). For every run file it logs one MLflow run:

* **params**: the resolved scenario keys (``scenario.robots``, ``scenario.damage.0.p_delete``,
  ...), the teacher specs and versions (``teacher.<name>.spec``, ``teacher.<name>.version``),
  ``teachers``, ``mix``, ``engine``, ``seed``;
* **metrics per episode**, with ``step = episode``: per teacher ``<teacher>/reward``,
  ``epsilon``, ``model_error``, ``samples``, ``failures``, ``deliveries``, ``trust``,
  ``acceptance_rate``, and per swarm ``swarm<k>/reward``, ``deliveries``, ``failures``;
* **the run metrics of** ``edlc report`` (step 0): ``report/<scope>/<key>/<metric>``, e.g.
  ``report/teacher/dp/reward_mean`` or ``report/swarm/0/recovery_episodes.0``;
* **tags**: ``edlc.sha256`` (the run's identity), ``edlc.design_digest``, ``edlc.format``,
  ``edlc.version`` (of the recording), ``edlc.tracked_by``, ``edlc.scenario``,
  ``edlc.teachers``, and the git commit of edlc's checkout when it is one
  (``edlc.git_commit``, ``mlflow.source.git.commit``);
* **artifacts**: the MCAP under ``recording/`` (or, with ``upload=False``, only its URI as the
  tag ``edlc.mcap_uri``) and the report page under ``report/`` (``report/index.html``).

Everything is sent in ``log_batch`` calls of at most MLflow's limits (1,000 metrics, 100 params
a call). A run is identified by its sha256: a finished MLflow run with the same ``edlc.sha256``
tag in the experiment means the file is tracked already (tracking twice logs nothing new); an
unfinished one (an earlier attempt that stopped) is deleted and logged again.

A tracking server that cannot be reached is a warning, never an error of the run: the
:class:`TrackResult` says what was not logged and ``edlc track`` can be rerun. Unless set, the
HTTP retries are made short for this (``MLFLOW_HTTP_REQUEST_MAX_RETRIES=1``,
``MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR=1``, ``MLFLOW_HTTP_REQUEST_TIMEOUT=20``).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import re
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from edlc.errors import EdlcError
from edlc.record import file_sha256 as _sha256

__all__ = [
    "DEFAULT_EXPERIMENT",
    "TrackResult",
    "TrackedRun",
    "TrackingError",
    "find_run_files",
    "track",
    "track_quietly",
]

DEFAULT_EXPERIMENT = "edlc"
SHA_TAG = "edlc.sha256"
_MAX_METRICS, _MAX_PARAMS = 1000, 100
_FAST_FAILURE = {
    "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "1",
    "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1",
    "MLFLOW_HTTP_REQUEST_TIMEOUT": "20",
}
_EPISODE_COLUMNS = (
    "reward",
    "epsilon",
    "model_error",
    "samples",
    "failures",
    "deliveries",
    "trust",
    "acceptance_rate",
)
_SWARM_COLUMNS = ("reward", "deliveries", "failures")


class TrackingError(EdlcError):
    """Tracking cannot start: MLflow is not installed, or the input is not runs."""


@dataclass(frozen=True)
class TrackedRun:
    """One run file and what tracking did with it.

    Attributes:
        path: The run file.
        sha256: Its sha256 (the ``edlc.sha256`` tag).
        run_id: The MLflow run's id (``None`` when nothing was logged).
        status: ``logged``, ``tracked already`` or ``failed``.
    """

    path: Path
    sha256: str
    run_id: str | None
    status: str


@dataclass
class TrackResult:
    """The outcome of :func:`track`.

    Attributes:
        experiment: The MLflow experiment's name.
        tracking_uri: Where it went.
        runs: One entry per run file.
        warnings: What could not be logged (an unreachable server, ...).
    """

    experiment: str
    tracking_uri: str
    runs: list[TrackedRun] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Every run is tracked (logged now or before)."""
        return not self.warnings and all(r.status != "failed" for r in self.runs)

    def describe(self) -> str:
        """One line: how many runs were logged, tracked already or not logged."""
        counts = {s: sum(r.status == s for r in self.runs) for s in ("logged", "tracked already")}
        failed = sum(r.status == "failed" for r in self.runs)
        text = (
            f"tracked in {self.tracking_uri}, experiment {self.experiment!r}: "
            f"{counts['logged']} logged, {counts['tracked already']} tracked already"
        )
        return text + (f", {failed} not logged" if failed else "")


def find_run_files(targets: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """The run files of ``targets``: run files, sweep folders (their ``*.mcap``) or ledgers.

    A ledger is a cycle's ``ledger.json`` (or the folder holding one): its iterations' runs
    (and fork runs). Paths in a ledger are taken as written, else next to the ledger.

    Raises:
        TrackingError: A target that does not exist or holds no run.
    """
    found: list[Path] = []
    for target in targets:
        p = Path(target)
        if not p.exists():
            raise TrackingError(f"{p}: no such file or folder")
        if p.is_dir() and (p / "ledger.json").is_file() and not any(p.glob("*.mcap")):
            p = p / "ledger.json"
        if p.is_dir():
            runs = sorted(q for q in p.glob("*.mcap") if q.is_file())
            if not runs:
                raise TrackingError(f"{p}: a folder without run files (*.mcap)")
            found += runs
        elif p.suffix == ".json":
            found += _ledger_runs(p)
        else:
            found.append(p)
    unique: dict[Path, None] = {}
    for f in found:
        unique.setdefault(f, None)
    return list(unique)


def _ledger_runs(ledger: Path) -> list[Path]:
    try:
        entries = json.loads(ledger.read_text())
        names = [e[k] for e in entries for k in ("run", "fork_run") if e.get(k)]
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise TrackingError(f"{ledger}: not a cycle ledger ({exc})") from None
    runs = []
    for name in names:
        path = Path(name)
        if not path.exists():
            path = ledger.parent / path.name
        if not path.exists():
            raise TrackingError(f"{ledger}: its run {name} is not there")
        runs.append(path)
    if not runs:
        raise TrackingError(f"{ledger}: a ledger without runs")
    return runs


def _mlflow() -> Any:
    try:
        import mlflow
    except ImportError:
        raise TrackingError(
            "MLflow is not installed: pip install 'edlc[mlflow]' (or pip install mlflow)"
        ) from None
    return mlflow


@contextlib.contextmanager
def _fast_failure() -> Iterator[None]:
    """Short HTTP retries while tracking, unless the user set them."""
    added = [k for k in _FAST_FAILURE if k not in os.environ]
    for key in added:
        os.environ[key] = _FAST_FAILURE[key]
    try:
        yield
    finally:
        for key in added:
            os.environ.pop(key, None)


_BAD = re.compile(r"[^/\w.\- :]")


def _key(name: str) -> str:
    """A metric or param name MLflow takes (slashes, word characters, ``.-`` space, colon)."""
    return _BAD.sub("_", name.replace("[", ".").replace("]", ""))


def _flat(prefix: str, value: Any, out: dict[str, str]) -> None:
    if isinstance(value, dict):
        for k in sorted(value):
            _flat(f"{prefix}.{k}", value[k], out)
    elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        for i, v in enumerate(value):
            _flat(f"{prefix}.{i}", v, out)
    else:
        out[_key(prefix)] = value if isinstance(value, str) else json.dumps(value)


def run_params(info: Any) -> dict[str, str]:
    """The params of a run: its resolved scenario keys, teacher specs and versions, engine."""
    config = info.config
    params: dict[str, str] = {}
    _flat("scenario", config.get("scenario") or {}, params)
    teachers = [str(t) for t in config.get("teachers") or []]
    params["teachers"] = ",".join(teachers)
    names = list(info.teacher_versions) or teachers
    for spec, name in zip(teachers, names, strict=False):
        params[_key(f"teacher.{name}.spec")] = spec
        params[_key(f"teacher.{name}.version")] = str(info.teacher_versions.get(name, "builtin"))
    for key in ("mix", "engine", "trace_xbt"):
        if key in config:
            value = config[key]
            params[key] = value if isinstance(value, str) else json.dumps(value)
    params["seed"] = json.dumps(info.seed)
    return params


def _episode_metrics(m: Any) -> list[tuple[str, float, int]]:
    rows: list[tuple[str, float, int]] = []
    ep = m.episodes
    for rec in ep.itertuples(index=False):
        d = rec._asdict()
        for col in _EPISODE_COLUMNS:
            if col in d:
                rows.append((_key(f"{d['teacher']}/{col}"), float(d[col]), int(d["episode"])))
    for rec in m.swarm_episodes.itertuples(index=False):
        d = rec._asdict()
        for col in _SWARM_COLUMNS:
            if col in d:
                rows.append((f"swarm{int(d['swarm'])}/{col}", float(d[col]), int(d["episode"])))
    return [r for r in rows if math.isfinite(r[1])]


def _report_metrics(m: Any) -> list[tuple[str, float, int]]:
    from edlc.feedback.summary import metrics_long

    rows = []
    for rec in metrics_long([m]).itertuples(index=False):
        value = float(rec.value)
        if math.isfinite(value):
            scope = rec.scope if rec.scope == "run" else f"{rec.scope}/{rec.key}"
            rows.append((_key(f"report/{scope}/{rec.metric}"), value, 0))
    return rows


@functools.cache
def git_commit() -> str | None:
    """The commit of edlc's source checkout, ``None`` when edlc is not run from one."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and re.fullmatch(r"[0-9a-f]{40}", commit) else None


def _tags(path: Path, sha: str, info: Any, upload: bool) -> dict[str, str]:
    from edlc import __version__

    scenario = (info.config.get("scenario") or {}).get("name", "")
    tags = {
        SHA_TAG: sha,
        "edlc.file": path.name,
        "edlc.design_digest": info.design_digest,
        "edlc.format": str(info.format),
        "edlc.version": str(info.versions.get("edlc", "")),
        "edlc.tracked_by": __version__,
        "edlc.scenario": str(scenario),
        "edlc.teachers": ",".join(str(t) for t in info.config.get("teachers") or []),
        "mlflow.runName": path.stem,
    }
    for kind in ("fork", "cut"):
        lineage = info.extra.get(kind)
        if isinstance(lineage, dict) and lineage.get("parent_sha256"):
            tags[f"edlc.{kind}.parent_sha256"] = str(lineage["parent_sha256"])
    if not upload:
        tags["edlc.mcap_uri"] = path.resolve().as_uri()
    commit = git_commit()
    if commit:
        tags["edlc.git_commit"] = commit
        tags["mlflow.source.git.commit"] = commit
    return tags


def _chunks(items: list[Any], size: int) -> Iterator[list[Any]]:
    for i in range(0, len(items), size):
        yield items[i : i + size]


def _experiment_id(client: Any, name: str) -> str:
    experiment = client.get_experiment_by_name(name)
    if experiment is not None:
        return str(experiment.experiment_id)
    return str(client.create_experiment(name))


def _existing(client: Any, experiment_id: str, sha: str) -> tuple[str | None, list[str]]:
    """``(finished run id or None, unfinished run ids)`` of the runs tagged with ``sha``."""
    runs = client.search_runs(
        [experiment_id], filter_string=f"tags.`{SHA_TAG}` = '{sha}'", max_results=50
    )
    finished = [r.info.run_id for r in runs if r.info.status == "FINISHED"]
    others = [r.info.run_id for r in runs if r.info.status != "FINISHED"]
    return (finished[0] if finished else None), others


def _log_one(client: Any, experiment_id: str, path: Path, upload: bool, plots: bool) -> TrackedRun:
    from mlflow.entities import Metric, Param

    from edlc.feedback.metrics import run_metrics
    from edlc.feedback.report import write_report
    from edlc.record import read_run

    sha = _sha256(path)
    done, unfinished = _existing(client, experiment_id, sha)
    if done is not None:
        return TrackedRun(path, sha, done, "tracked already")
    for run_id in unfinished:  # an earlier attempt that stopped half way
        client.delete_run(run_id)
    m = run_metrics(path, warn=False)
    info = read_run(path, topics=[], warn=False).info
    run = client.create_run(experiment_id, tags=_tags(path, sha, info, upload), run_name=path.stem)
    run_id = run.info.run_id
    params = [Param(k, str(v)) for k, v in sorted(run_params(info).items())]
    for part in _chunks(params, _MAX_PARAMS):
        client.log_batch(run_id, params=part)
    now = int(time.time() * 1000)
    metrics = [Metric(k, v, now, s) for k, v, s in _episode_metrics(m) + _report_metrics(m)]
    for part in _chunks(metrics, _MAX_METRICS):
        client.log_batch(run_id, metrics=part)
    with tempfile.TemporaryDirectory(prefix="edlc-track-") as tmp:
        index = write_report([m], Path(tmp) / "report", plots=plots)
        client.log_artifacts(run_id, str(index.parent), "report")
    if upload:
        client.log_artifact(run_id, str(path), "recording")
    client.set_terminated(run_id, "FINISHED")
    return TrackedRun(path, sha, run_id, "logged")


def track(
    targets: Sequence[str | os.PathLike[str]],
    *,
    tracking_uri: str | None = None,
    experiment: str | None = None,
    upload: bool = True,
    plots: bool = True,
    progress: Callable[[str], None] | None = None,
) -> TrackResult:
    """Log recorded runs to MLflow (see the module docs for what is logged).

    Args:
        targets: Run files, sweep folders or cycle ledgers (:func:`find_run_files`).
        tracking_uri: The MLflow tracking URI (default: MLflow's own, ``MLFLOW_TRACKING_URI``).
        experiment: The experiment's name (default ``MLFLOW_EXPERIMENT_NAME`` or ``edlc``);
            created when missing.
        upload: Upload the MCAP as an artifact (``False``: only its URI, tag ``edlc.mcap_uri``).
        plots: Put the report's plots in its page.
        progress: Told of each run.

    Returns:
        The :class:`TrackResult`; a server that cannot be reached or refuses a write is a
        warning in it (and the runs not logged are ``failed``), never an exception.

    Raises:
        TrackingError: MLflow is not installed, or a target is not a run, sweep or ledger.

    Example:
        >>> from edlc.lifecycle.tracking import track  # doctest: +SKIP
        >>> track(["runs/sweep"], tracking_uri="sqlite:///mlflow.db").describe()  # doctest: +SKIP
        "tracked in sqlite:///mlflow.db, experiment 'edlc': 21 logged, 0 tracked already"
    """
    files = find_run_files(targets)
    mlflow = _mlflow()
    name = experiment or os.environ.get("MLFLOW_EXPERIMENT_NAME") or DEFAULT_EXPERIMENT
    with _fast_failure():
        uri = tracking_uri or str(mlflow.get_tracking_uri())
        client = mlflow.tracking.MlflowClient(tracking_uri=uri)
        result = TrackResult(name, uri)
        try:
            experiment_id = _experiment_id(client, name)
        except Exception as exc:  # an unreachable server, a bad URI: nothing is logged
            result.warnings.append(f"tracking server {uri} not usable ({_why(exc)})")
            result.runs = [TrackedRun(f, "", None, "failed") for f in files]
            return result
        for path in files:
            try:
                tracked = _log_one(client, experiment_id, path, upload, plots)
            except EdlcError:
                raise
            except Exception as exc:  # the server went away, refused a write, ...
                result.warnings.append(f"{path}: not tracked ({_why(exc)})")
                result.runs.append(TrackedRun(path, "", None, "failed"))
                continue
            result.runs.append(tracked)
            if progress:
                progress(f"{tracked.status}: {path} (run {tracked.run_id})")
    return result


def _why(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"{type(exc).__name__}: {text[:300]}"


def track_quietly(
    targets: Sequence[str | os.PathLike[str]],
    warn: Callable[[str], None],
    **options: Any,
) -> TrackResult | None:
    """:func:`track` for the end of a run or sweep: every problem is a warning, never raised.

    ``warn`` gets each warning (and how to rerun); ``options`` are :func:`track`'s.
    """
    try:
        result = track(targets, **options)
    except Exception as exc:  # MLflow missing, a run that does not read: the run stays good
        warn(f"warning: not tracked: {_why(exc) if not isinstance(exc, EdlcError) else exc}")
        return None
    for text in result.warnings:
        warn(f"warning: {text}")
    if result.warnings:
        paths = " ".join(str(t) for t in targets)
        warn(f"warning: the runs are fine; track them later with: edlc track {paths}")
    return result
