"""Retrain a teacher from recorded runs and register the result as a new version (with lineage).

:func:`retrain_runs` is what ``edlc retrain`` and :func:`edlc.lifecycle.cycle.run_cycle` do:
fold the samples recorded in runs into a teacher (:func:`edlc.feedback.retrain.retrain`), starting
from a registry version or from the teacher as the first run started it, then register the new
teacher with its parent, the runs it was trained from (digests) and its evaluation.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from edlc.feedback.retrain import RetrainResult, retrain
from edlc.lifecycle.registry import Registry, open_registry
from edlc.lifecycle.registry.model import VersionInfo

__all__ = ["retrain_runs"]


def retrain_runs(
    runs: Sequence[str | os.PathLike[str]],
    teacher: str,
    *,
    source: str | None,
    registry: Registry | str | os.PathLike[str] | None,
    name: str | None = None,
) -> tuple[RetrainResult, VersionInfo]:
    """Retrain a teacher from recorded runs and register it.

    Args:
        runs: Recorded runs (MCAP), folded in order.
        teacher: The teacher's name in the runs.
        source: Start from this registry version or alias (``3``, ``deployed``, or a full
            ``name@ref``); ``None``: the teacher as the first run started it.
        registry: The registry (or its folder; ``None``: the default one).
        name: Register under this name (default: ``teacher``).

    Returns:
        ``(retrain result, registered version)``.
    """
    reg = open_registry(registry)
    parent = parent_version = None
    if source is not None:
        spec = source if "@" in source else f"{teacher}@{source}"
        parent, info = reg.load(spec)
        parent_version = info.spec
    result = retrain([str(p) for p in runs], teacher, parent=parent, parent_version=parent_version)
    target = name or teacher
    parent_ref = None
    if result.parent_version and result.parent_version.split("@")[0] == target:
        parent_ref = int(result.parent_version.split("@")[1])
    info = reg.register(
        target,
        result.teacher,
        parent=parent_ref,
        trainer={
            "method": "offline fold of recorded samples",
            "from": result.parent_version,
            "episodes_folded": result.episodes_folded,
            "samples": result.samples,
        },
        runs=[r.to_dict() for r in result.runs],
        metrics=result.evaluation,
    )
    return result, info
