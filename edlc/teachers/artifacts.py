"""Teacher artifacts: a teacher's snapshot as deterministic ``.npz`` bytes, and back.

An artifact is the teacher's :meth:`~edlc.teachers.base.Teacher.state_dict` (its model and
settings: a flat dict of numpy arrays and scalars) written as an ``.npz`` archive that
``np.load(..., allow_pickle=False)`` reads. ``np.savez`` stamps every zip entry with the current
time, so the archive is written here with :mod:`zipfile` instead: entries sorted by key, a fixed
date (1980-01-01), fixed permissions and creator system, no compression (``ZIP_STORED``: the
bytes do not depend on the zlib version). The same teacher state therefore always gives the same
bytes, and the registry's content digest (SHA-256 of the bytes) identifies the content.

Teacher kinds (the state's ``kind`` entry) map to factories that rebuild a teacher from its
state; ``dp`` and ``oracle`` are built in, others can be added with :func:`register_teacher_kind`.

Example:
    >>> data, meta = teacher_to_artifact(teacher)           # doctest: +SKIP
    >>> same = teacher_from_artifact(data, meta)             # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from edlc.errors import EdlcError
from edlc.teachers.base import Teacher, scalar

__all__ = [
    "ARTIFACT_FORMAT",
    "ARTIFACT_MEDIA_TYPE",
    "ArtifactError",
    "artifact_digest",
    "artifact_kind",
    "coerce_artifact",
    "read_state",
    "register_teacher_kind",
    "teacher_from_artifact",
    "teacher_kinds",
    "teacher_to_artifact",
    "write_state",
]

ARTIFACT_FORMAT = 1
"""Version of the artifact layout described in :func:`teacher_to_artifact`'s ``meta``."""

ARTIFACT_MEDIA_TYPE = "application/x-npz"
"""Media type of artifact bytes (e.g. for MCAP attachments)."""

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip entry can carry
_ZIP_UNIX = 3  # ZipInfo.create_system for Unix (the default differs on Windows)


class ArtifactError(EdlcError):
    """Artifact bytes are not a teacher snapshot, or describe an unknown teacher kind."""


TeacherFactory = Callable[[Mapping[str, Any]], Teacher]
_KINDS: dict[str, TeacherFactory] = {}


def register_teacher_kind(kind: str, factory: TeacherFactory) -> None:
    """Make a teacher kind loadable from artifacts.

    Args:
        kind: The value of the ``kind`` entry in the teacher's ``state_dict``.
        factory: Builds a teacher from a state dict (usually: construct with the state's model,
            then ``load_state_dict(state)``).
    """
    _KINDS[str(kind)] = factory


def teacher_kinds() -> list[str]:
    """The teacher kinds artifacts can be loaded as, sorted."""
    return sorted(_KINDS)


def _dp_from_state(state: Mapping[str, Any]) -> Teacher:
    from edlc.sim.graph import NavGraph
    from edlc.teachers.dp import DPTeacher

    teacher = DPTeacher(NavGraph.from_arrays(state, "model."), name=str(scalar(state["name"])))
    teacher.load_state_dict(state)
    return teacher


def _oracle_from_state(state: Mapping[str, Any]) -> Teacher:
    from edlc.sim.graph import NavGraph
    from edlc.teachers.oracle import OracleTeacher

    teacher = OracleTeacher(NavGraph.from_arrays(state, "model."), name=str(scalar(state["name"])))
    teacher.load_state_dict(state)
    return teacher


def _braggart_from_state(state: Mapping[str, Any]) -> Teacher:
    from edlc.sim.graph import NavGraph
    from edlc.teachers.braggart import BraggartTeacher

    teacher = BraggartTeacher(
        NavGraph.from_arrays(state, "model."),
        name=str(scalar(state["name"])),
        promise=float(scalar(state["promise"])),
    )
    teacher.load_state_dict(state)
    return teacher


register_teacher_kind("dp", _dp_from_state)
register_teacher_kind("oracle", _oracle_from_state)
register_teacher_kind("braggart", _braggart_from_state)


def artifact_digest(data: bytes) -> str:
    """SHA-256 (hex) of artifact bytes: the registry's content digest."""
    return hashlib.sha256(data).hexdigest()


def _as_array(key: str, value: Any) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.hasobject:
        raise ArtifactError(f"state entry {key!r} is not a plain array (dtype {array.dtype})")
    return array


def write_state(state: Mapping[str, Any]) -> bytes:
    """Write a flat state dict as deterministic ``.npz`` bytes (entries sorted by key).

    Raises:
        ArtifactError: If a key is not a non-empty string or a value needs pickling.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as archive:
        for key in sorted(state):
            if not isinstance(key, str) or not key or "/" in key:
                raise ArtifactError(f"state key {key!r} must be a non-empty string without '/'")
            entry = io.BytesIO()
            np.lib.format.write_array(entry, _as_array(key, state[key]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_STORED
            info.create_system = _ZIP_UNIX
            info.external_attr = 0o100644 << 16
            archive.writestr(info, entry.getvalue())
    return buf.getvalue()


def read_state(data: bytes) -> dict[str, Any]:
    """Read ``.npz`` bytes into a dict of arrays (0-d arrays stay arrays; see ``scalar``).

    Raises:
        ArtifactError: If the bytes are not an ``.npz`` archive of plain arrays.
    """
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            return {key: archive[key] for key in archive.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        detail = " ".join(str(exc).split())
        raise ArtifactError(f"not a teacher artifact (.npz): {detail}") from None


def teacher_to_artifact(teacher: Teacher) -> tuple[bytes, dict[str, Any]]:
    """Serialise a teacher's snapshot to artifact bytes.

    Args:
        teacher: Any teacher whose ``state_dict`` has a ``kind`` entry and only plain arrays and
            scalars.

    Returns:
        ``(data, meta)``: the ``.npz`` bytes (the same teacher state always gives the same bytes)
        and a JSON-serialisable description: ``format``, ``kind``, ``teacher_name``,
        ``media_type``, ``size``, ``digest`` (SHA-256 of ``data``), ``entries`` (sorted keys) and,
        when the teacher has a model, ``model_digest``, ``n_nodes``, ``n_edges``.

    Raises:
        ArtifactError: If the state lacks ``kind`` or holds values that need pickling.
    """
    state = teacher.state_dict()
    if "kind" not in state:
        raise ArtifactError(f"teacher {teacher.name!r}: state_dict has no 'kind' entry")
    data = write_state(state)
    meta: dict[str, Any] = {
        "format": ARTIFACT_FORMAT,
        "kind": str(scalar(state["kind"])),
        "teacher_name": str(teacher.name),
        "media_type": ARTIFACT_MEDIA_TYPE,
        "size": len(data),
        "digest": artifact_digest(data),
        "entries": sorted(state),
    }
    model = getattr(teacher, "model", None)
    if model is not None and hasattr(model, "digest"):
        meta.update(model_digest=model.digest(), n_nodes=model.n_nodes, n_edges=model.n_edges)
    return data, meta


def artifact_kind(data: bytes) -> tuple[str, dict[str, Any]]:
    """The ``kind`` of artifact bytes and their state (raises :class:`ArtifactError`)."""
    state = read_state(data)
    if "kind" not in state:
        raise ArtifactError("not a teacher artifact: no 'kind' entry")
    return str(scalar(state["kind"])), state


def teacher_from_artifact(data: bytes, meta: Mapping[str, Any] | None = None) -> Teacher:
    """Rebuild a teacher from artifact bytes.

    Args:
        data: Bytes made by :func:`teacher_to_artifact`.
        meta: Its description; when given, its ``kind`` and ``digest`` (if present) are checked
            against the bytes.

    Returns:
        A teacher whose ``state_dict`` equals the one that was serialised.

    Raises:
        ArtifactError: Bad bytes, a digest or kind mismatch, or an unknown teacher kind.
    """
    if meta is not None and meta.get("digest") and meta["digest"] != artifact_digest(data):
        raise ArtifactError("artifact bytes do not match their digest (corrupted or modified)")
    kind, state = artifact_kind(data)
    if meta is not None and meta.get("kind") not in (None, kind):
        raise ArtifactError(
            f"artifact holds a {kind!r} teacher, its description says {meta['kind']!r}"
        )
    factory = _KINDS.get(kind)
    if factory is None:
        raise ArtifactError(f"unknown teacher kind {kind!r} (known: {', '.join(teacher_kinds())})")
    try:
        return factory(state)
    except KeyError as exc:
        raise ArtifactError(f"{kind} teacher artifact lacks {exc.args[0]!r}") from None


def coerce_artifact(source: Any) -> tuple[bytes, dict[str, Any]]:
    """Artifact bytes and their description from a teacher, bytes, or ``(bytes, meta)``.

    The description is recomputed from the bytes (``kind``, ``size``, ``digest``, ``entries``);
    other entries of a given ``meta`` are kept.

    Raises:
        ArtifactError: If the source is none of these, the bytes are not an artifact, or
            ``meta`` names another kind.
    """
    extra: Mapping[str, Any] = {}
    if isinstance(source, tuple) and len(source) == 2 and isinstance(source[0], bytes | bytearray):
        data, extra = bytes(source[0]), dict(source[1] or {})
    elif isinstance(source, bytes | bytearray):
        data = bytes(source)
    elif hasattr(source, "state_dict"):
        data, extra = teacher_to_artifact(source)
    else:
        raise ArtifactError(
            f"not a teacher or artifact: {type(source).__name__} (give a teacher or .npz bytes)"
        )
    kind, state = artifact_kind(data)
    meta = dict(extra)
    if meta.get("kind") not in (None, kind):
        raise ArtifactError(f"artifact holds a {kind!r} teacher, its meta says {meta['kind']!r}")
    name = state.get("name")
    meta.update(
        kind=kind,
        size=len(data),
        digest=artifact_digest(data),
        entries=sorted(state),
    )
    meta.setdefault("format", ARTIFACT_FORMAT)
    meta.setdefault("media_type", ARTIFACT_MEDIA_TYPE)
    if name is not None:
        meta.setdefault("teacher_name", str(name.item() if hasattr(name, "item") else name))
    return data, meta
