"""The registry's records and errors: versions, training runs, specs, one-line messages.

A :class:`VersionInfo` is what the registry knows about one immutable version (its manifest);
a :class:`RunRef` names one training run by path, SHA-256 and tick range. Specs are
``NAME`` or ``NAME@REF`` where ``REF`` is a version number, ``latest`` or an alias.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from edlc.errors import EdlcError

__all__ = [
    "DEFAULT_ALIAS",
    "AliasMove",
    "ImmutableVersionError",
    "RegistryCorruptError",
    "RegistryError",
    "RegistryLockedError",
    "RollbackError",
    "RunRef",
    "SpecError",
    "UnknownTeacherError",
    "UnknownVersionError",
    "VersionInfo",
    "check_alias",
    "check_name",
    "format_versions",
    "json_safe",
    "parse_spec",
]

_NAME = re.compile(r"\A[A-Za-z][A-Za-z0-9_.-]{0,63}\Z")  # \Z: "dp\n" is no name
_HEX64 = re.compile(r"^[0-9a-f]{64}$")
RESERVED_REFS = frozenset({"latest"})
DEFAULT_ALIAS = "deployed"


class RegistryError(EdlcError):
    """Base class of registry errors (one-line messages)."""


class UnknownTeacherError(RegistryError):
    """No teacher of that name is in the registry."""


class UnknownVersionError(RegistryError):
    """The teacher has no such version or alias."""


class SpecError(RegistryError):
    """A teacher spec, name, alias or version reference is malformed."""


class ImmutableVersionError(RegistryError):
    """An attempt to write into an existing (immutable) version, or to change its kind."""


class RollbackError(RegistryError):
    """An alias has no earlier target to roll back to."""


class RegistryCorruptError(RegistryError):
    """A registry file is unreadable or does not match its digest."""


class RegistryLockedError(RegistryError):
    """The registry lock could not be taken in time."""


def check_name(name: str) -> str:
    """Validate a teacher name (a letter, then letters, digits, ``_ . -``; at most 64)."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise SpecError(
            f"bad teacher name {name!r}: use a letter, then letters, digits, '_', "
            "'.' or '-' (at most 64)"
        )
    return name


def check_alias(alias: str) -> str:
    """Validate an alias name (like a teacher name, and not ``latest``)."""
    if not isinstance(alias, str) or not _NAME.match(alias) or alias in RESERVED_REFS:
        raise SpecError(
            f"bad alias {alias!r}: use a letter, then letters, digits, '_', '.' or "
            "'-' (not 'latest')"
        )
    return alias


def parse_spec(spec: str) -> tuple[str, int | str | None]:
    """Split ``NAME[@REF]`` into ``(name, ref)``; ``ref`` is an int, a string or ``None``.

    Raises:
        SpecError: On anything but ``NAME`` or ``NAME@REF``.
    """
    text = str(spec).strip()
    name, at, ref = text.partition("@")
    usage = (
        "expected NAME or NAME@REF (REF: a version number, 'latest' or an alias), "
        "e.g. dp@3, dp@deployed"
    )
    if not name or (at and not ref) or "@" in ref:
        raise SpecError(f"bad teacher spec {spec!r}: {usage}")
    try:
        check_name(name)
    except SpecError:
        raise SpecError(f"bad teacher spec {spec!r}: {usage}") from None
    if not at:
        return name, None
    if ref.isdigit():
        return name, int(ref)
    if ref not in RESERVED_REFS and not re.match(_NAME, ref):
        raise SpecError(f"bad teacher spec {spec!r}: {usage}")
    return name, ref


def format_versions(versions: Iterable[int]) -> str:
    """Compact ranges: ``[1, 2, 3, 5]`` -> ``"1-3, 5"``; empty -> ``"none"``."""
    items = sorted(set(versions))
    if not items:
        return "none"
    parts: list[str] = []
    start = prev = items[0]
    for v in [*items[1:], None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        parts.append(str(start) if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ", ".join(parts)


def json_safe(value: Any) -> Any:
    """A copy as strict JSON data: numpy scalars unwrapped, non-finite floats as strings.

    ``nan``/``inf``/``-inf`` become ``"nan"``/``"inf"``/``"-inf"`` (strict JSON has no such
    numbers); tuples become lists; mapping keys become strings.

    Raises:
        SpecError: For values that are not JSON data.
    """
    if (
        hasattr(value, "item")
        and not isinstance(value, str | bytes)
        and getattr(value, "ndim", 0) == 0
    ):
        value = value.item()
    if isinstance(value, bool) or value is None or isinstance(value, str | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if hasattr(value, "tolist"):
        return json_safe(value.tolist())
    raise SpecError(f"not JSON data: {type(value).__name__}")


@dataclass(frozen=True)
class RunRef:
    """One training run of a version: the run file, its SHA-256 and the ticks used.

    Attributes:
        path: Path of the run (as given; usually relative to the project).
        sha256: SHA-256 (hex) of the run file's bytes.
        tick_range: ``(first, last)`` ticks of the run that were used (inclusive).
    """

    path: str
    sha256: str
    tick_range: tuple[int, int]

    def __post_init__(self) -> None:
        sha = str(self.sha256).lower()
        if not _HEX64.match(sha):
            raise SpecError(f"run {self.path}: sha256 must be 64 hex digits")
        try:
            a, b = (int(x) for x in self.tick_range)
        except (TypeError, ValueError):
            raise SpecError(f"run {self.path}: tick_range must be two integers [a, b]") from None
        if not 0 <= a <= b:
            raise SpecError(f"run {self.path}: tick_range must satisfy 0 <= a <= b, got [{a}, {b}]")
        object.__setattr__(self, "path", str(self.path))
        object.__setattr__(self, "sha256", sha)
        object.__setattr__(self, "tick_range", (a, b))

    @classmethod
    def from_file(cls, path: str | Path, tick_range: tuple[int, int]) -> RunRef:
        """A reference to a run file, hashing its bytes."""
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        return cls(str(path), h.hexdigest(), tick_range)

    @classmethod
    def coerce(cls, value: RunRef | Mapping[str, Any]) -> RunRef:
        """A :class:`RunRef` from itself or a ``{path, sha256, tick_range}`` mapping."""
        if isinstance(value, RunRef):
            return value
        try:
            return cls(value["path"], value["sha256"], tuple(value["tick_range"]))
        except (KeyError, TypeError):
            raise SpecError("a training run needs path, sha256 and tick_range [a, b]") from None

    def to_dict(self) -> dict[str, Any]:
        """``{"path", "sha256", "tick_range": [a, b]}``."""
        return {"path": self.path, "sha256": self.sha256, "tick_range": list(self.tick_range)}


@dataclass(frozen=True)
class VersionInfo:
    """One immutable registry version (its manifest) and where it lives.

    Attributes:
        name: Teacher name.
        version: Version number (1, 2, ...).
        kind: Teacher kind (``dp``, ``oracle``, ...).
        parent: Parent version of the same teacher, ``None`` for a root.
        digest: Content digest: SHA-256 (hex) of the artifact bytes.
        trainer: Trainer settings (how this version was made).
        runs: Training runs that made it from the parent.
        metrics: Offline metrics.
        edlc_version: Package version that registered it.
        created: UTC time of registration (ISO 8601; not part of the content digest).
        created_by: Who or what registered it.
        same_content_as: An earlier version with the same digest, if any.
        artifact_meta: The artifact description (see
            :func:`~edlc.teachers.artifacts.teacher_to_artifact`).
        path: The version directory.
    """

    name: str
    version: int
    kind: str
    parent: int | None
    digest: str
    trainer: Mapping[str, Any] = field(default_factory=dict)
    runs: tuple[RunRef, ...] = ()
    metrics: Mapping[str, Any] = field(default_factory=dict)
    edlc_version: str = ""
    created: str = ""
    created_by: str = ""
    same_content_as: int | None = None
    artifact_meta: Mapping[str, Any] = field(default_factory=dict)
    path: Path | None = field(default=None, compare=False)

    @property
    def spec(self) -> str:
        """``name@version``."""
        return f"{self.name}@{self.version}"

    @property
    def artifact_path(self) -> Path:
        """The artifact file."""
        if self.path is None:
            raise RegistryError(f"{self.spec} has no location")
        return self.path / "artifact.npz"

    def to_manifest(self) -> dict[str, Any]:
        """The manifest (JSON data) written as ``manifest.json``."""
        return {
            "format": 1,
            "name": self.name,
            "version": self.version,
            "kind": self.kind,
            "parent": self.parent,
            "digest": self.digest,
            "trainer": json_safe(dict(self.trainer)),
            "runs": [r.to_dict() for r in self.runs],
            "metrics": json_safe(dict(self.metrics)),
            "edlc_version": self.edlc_version,
            "created": self.created,
            "created_by": self.created_by,
            "same_content_as": self.same_content_as,
            "artifact": json_safe(dict(self.artifact_meta)),
        }

    @classmethod
    def from_manifest(cls, data: Mapping[str, Any], path: Path | None = None) -> VersionInfo:
        """Parse a manifest (raises :class:`RegistryCorruptError` if it is malformed)."""
        try:
            if not isinstance(data, Mapping):
                raise TypeError("not a JSON object")
            return cls(
                name=strict_str(data["name"], "name"),
                version=strict_int(data["version"], "version"),
                kind=strict_str(data["kind"], "kind"),
                parent=None if data.get("parent") is None else strict_int(data["parent"], "parent"),
                digest=strict_str(data["digest"], "digest"),
                trainer=dict(data.get("trainer") or {}),
                runs=tuple(RunRef.coerce(r) for r in data.get("runs") or ()),
                metrics=dict(data.get("metrics") or {}),
                edlc_version=str(data.get("edlc_version", "")),
                created=str(data.get("created", "")),
                created_by=str(data.get("created_by", "")),
                same_content_as=(
                    None
                    if data.get("same_content_as") is None
                    else strict_int(data["same_content_as"], "same_content_as")
                ),
                artifact_meta=dict(data.get("artifact") or {}),
                path=path,
            )
        except (KeyError, TypeError, ValueError, SpecError) as exc:
            where = f"{path / 'manifest.json'}: " if path is not None else ""
            raise RegistryCorruptError(f"{where}malformed manifest ({exc})") from None


def strict_int(value: Any, name: str) -> int:
    """A stored integer: an int, not a bool, a float or a string of digits."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name}: {value!r} is not an integer")
    return value


def strict_str(value: Any, name: str) -> str:
    """A stored string: a str, not a number."""
    if not isinstance(value, str):
        raise TypeError(f"{name}: {value!r} is not a string")
    return value


@dataclass(frozen=True)
class AliasMove:
    """One alias move (deploy, set, rollback).

    Attributes:
        name: Teacher name.
        alias: The alias moved.
        version: Its new target.
        previous: Its old target (``None`` if it did not exist).
        action: ``deploy``, ``set`` or ``rollback``.
    """

    name: str
    alias: str
    version: int
    previous: int | None
    action: str

    @property
    def changed(self) -> bool:
        """Whether the alias points elsewhere now."""
        return self.version != self.previous

    def describe(self) -> str:
        """E.g. ``deployed dp@3 (was dp@2)`` or ``rolled back dp to dp@2 (was dp@3)``."""
        was = "none" if self.previous is None else f"{self.name}@{self.previous}"
        where = "" if self.alias == DEFAULT_ALIAS else f" as {self.alias}"
        if self.action == "rollback":
            return f"rolled back {self.name}{where} to {self.name}@{self.version} (was {was})"
        verb = "deployed" if self.alias == DEFAULT_ALIAS else "set"
        tail = "unchanged" if not self.changed else f"was {was}"
        return f"{verb} {self.name}@{self.version}{where} ({tail})"
