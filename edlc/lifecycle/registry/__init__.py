"""The teacher registry: immutable versions, movable aliases, lineage, deploy and rollback.

On disk (root: ``--registry``, else ``$EDLC_REGISTRY``, else ``./.edlc/registry``)::

    <root>/registry.json                               {"format": 1}
    <root>/.lock                                       flock target of every writer
    <root>/teachers/<name>/versions/<N>/artifact.npz   the teacher snapshot (read-only)
    <root>/teachers/<name>/versions/<N>/manifest.json  parent, trainer, runs, metrics, digest
    <root>/teachers/<name>/aliases.json                alias -> version, + rollback stacks
    <root>/teachers/<name>/history.jsonl               audit log of every alias move

Versions are numbered 1, 2, ... per teacher name under the lock, written into a temp
directory and made visible by one rename; they are never written into again (files are mode
0444 and every read checks the artifact against its digest). Aliases (``deployed``,
``candidate``, ...) move; each move pushes the old target onto the alias's rollback stack in
``aliases.json`` (one atomic replace), and :meth:`Registry.rollback` pops it.

Registering content identical to an existing version (same digest) still makes a new version
(its manifest records other training runs and settings); ``same_content_as`` names the first
version with that digest.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from edlc import __version__ as EDLC_VERSION
from edlc.lifecycle.registry import aliases as alias_io
from edlc.lifecycle.registry import store
from edlc.lifecycle.registry.model import (
    DEFAULT_ALIAS,
    AliasMove,
    RegistryCorruptError,
    RegistryError,
    RollbackError,
    RunRef,
    SpecError,
    UnknownTeacherError,
    UnknownVersionError,
    VersionInfo,
    check_alias,
    check_name,
    format_versions,
    json_safe,
    parse_spec,
)
from edlc.record.output import refused_writes
from edlc.teachers.artifacts import (
    ArtifactError,
    artifact_digest,
    coerce_artifact,
    teacher_from_artifact,
)
from edlc.teachers.base import Teacher

__all__ = [
    "DEFAULT_ALIAS",
    "DEFAULT_ROOT",
    "REGISTRY_ENV",
    "AliasMove",
    "Registry",
    "open_registry",
    "registry_root",
]

DEFAULT_ROOT = Path(".edlc/registry")
REGISTRY_ENV = "EDLC_REGISTRY"
FORMAT = 1

Ref = int | str


def registry_root(path: str | os.PathLike[str] | None = None) -> Path:
    """The registry root: ``path``, else ``$EDLC_REGISTRY``, else ``./.edlc/registry``."""
    if path is not None and str(path):
        return Path(path)
    env = os.environ.get(REGISTRY_ENV, "")
    return Path(env) if env else DEFAULT_ROOT


def open_registry(registry: Registry | str | os.PathLike[str] | None = None) -> Registry:
    """A :class:`Registry` from itself, a root path, or ``None`` (env, then the default root)."""
    return registry if isinstance(registry, Registry) else Registry(registry)


class Registry:
    """A teacher registry rooted at a directory (created on the first write).

    Args:
        root: The registry directory; ``None``: :func:`registry_root` (env, then default).
        lock_timeout: Seconds a writer waits for the lock before :class:`RegistryLockedError`.
        created_by: Default ``created_by`` of new versions (default ``user@host``).

    Readers take no lock: every file they read is replaced atomically and versions appear by
    rename, so a read sees a consistent state while another process writes.
    """

    def __init__(
        self,
        root: str | os.PathLike[str] | None = None,
        *,
        lock_timeout: float = 60.0,
        created_by: str | None = None,
    ) -> None:
        self.root = registry_root(root)
        if self.root.exists() and not self.root.is_dir():
            raise RegistryError(f"{self.root}: a file, not a registry folder")
        self.created_by = created_by or store.default_creator()
        self._lock = store.RegistryLock(self.root, lock_timeout)

    def __repr__(self) -> str:
        return f"Registry({str(self.root)!r})"

    def _teacher_dir(self, name: str) -> Path:
        return self.root / "teachers" / name

    def _versions_dir(self, name: str) -> Path:
        return self._teacher_dir(name) / "versions"

    def lock(self) -> store.RegistryLock:
        """The registry's writer lock (a reentrant context manager), e.g. to check-then-deploy."""
        return self._lock

    def _check_format(self) -> None:
        meta = store.read_json(self.root / "registry.json", {})
        if not isinstance(meta, dict) or int(meta.get("format", FORMAT)) > FORMAT:
            raise RegistryCorruptError(f"registry {self.root}: unsupported format {meta!r}")

    def _init_root(self) -> None:
        self._check_format()
        if not (self.root / "registry.json").exists():
            store.write_json(self.root / "registry.json", {"format": FORMAT})

    def names(self) -> list[str]:
        """Teacher names that have at least one version, sorted."""
        base = self.root / "teachers"
        if not base.is_dir():
            return []
        return sorted(p.name for p in base.iterdir() if self._numbers(p.name))

    def _numbers(self, name: str) -> list[int]:
        vdir = self._versions_dir(name)
        try:
            entries = list(vdir.iterdir())
        except (FileNotFoundError, NotADirectoryError):
            return []
        return sorted(int(p.name) for p in entries if p.name.isdigit() and p.is_dir())

    def _known(self, name: str) -> list[int]:
        check_name(name)
        numbers = self._numbers(name)
        if not numbers:
            names = self.names()
            has = f"has: {', '.join(names)}" if names else "is empty"
            raise UnknownTeacherError(f"unknown teacher {name!r} (registry {self.root} {has})")
        return numbers

    def version_numbers(self, name: str) -> list[int]:
        """The version numbers of a teacher, ascending."""
        return self._known(name)

    def versions(self, name: str) -> list[VersionInfo]:
        """Every version of a teacher, ascending."""
        return [self._read(name, v) for v in self._known(name)]

    def aliases(self, name: str) -> dict[str, int]:
        """Alias -> version of a teacher, sorted by alias."""
        self._known(name)
        return dict(sorted(self._alias_state(name).aliases.items()))

    def history(self, name: str, alias: str | None = None) -> list[dict[str, Any]]:
        """The logged alias moves of a teacher (oldest first), optionally of one alias."""
        self._known(name)
        return alias_io.read_history(self._teacher_dir(name), alias)

    def _alias_state(self, name: str) -> alias_io.AliasState:
        return alias_io.read_aliases(self._teacher_dir(name))

    def _describe(self, name: str, numbers: Iterable[int]) -> str:
        aliases = self._alias_state(name).aliases
        shown = ", ".join(f"{a}->{v}" for a, v in sorted(aliases.items())) or "none"
        return f"versions: {format_versions(numbers)}; aliases: {shown}"

    def _read(self, name: str, version: int) -> VersionInfo:
        vdir = self._versions_dir(name) / str(version)
        data = store.read_json(vdir / "manifest.json")
        if data is None:
            raise RegistryCorruptError(f"{vdir}: manifest.json is missing")
        info = VersionInfo.from_manifest(data, vdir)
        if (info.name, info.version) != (name, version):
            raise RegistryCorruptError(f"{vdir}: manifest says {info.spec}")
        return info

    def _number(self, name: str, ref: Ref | None) -> int:
        numbers = self._known(name)
        if ref is None:
            return self._alias_state(name).aliases.get(DEFAULT_ALIAS, numbers[-1])
        if isinstance(ref, bool):
            raise SpecError(f"bad version reference {ref!r}")
        if isinstance(ref, str) and ref.strip().isdigit():
            ref = int(ref)
        if isinstance(ref, int):
            if ref not in numbers:
                raise UnknownVersionError(
                    f"{name} has no version {ref} ({self._describe(name, numbers)})"
                )
            return ref
        if not isinstance(ref, str):
            raise SpecError(f"bad version reference {ref!r}: a number, 'latest' or an alias")
        if ref == "latest":
            return numbers[-1]
        aliases = self._alias_state(name).aliases
        if ref not in aliases:
            raise UnknownVersionError(
                f"{name} has no version or alias {ref!r} ({self._describe(name, numbers)})"
            )
        return aliases[ref]

    def get(self, name: str, ref: Ref = "latest") -> VersionInfo:
        """One version by number, ``"latest"`` or alias name.

        Raises:
            UnknownTeacherError: No such teacher (the message lists the registry's teachers).
            UnknownVersionError: No such version or alias (the message lists what exists).
        """
        return self._read(name, self._number(name, ref))

    def resolve(self, spec: str) -> VersionInfo:
        """The version a spec names: ``NAME@REF``, or ``NAME`` = ``deployed`` if set, else latest.

        Raises:
            SpecError: Bad spec syntax.
        """
        name, ref = parse_spec(spec)
        return self._read(name, self._number(name, ref))

    def read_artifact(self, info: VersionInfo) -> bytes:
        """The artifact bytes of a version, checked against its content digest.

        Raises:
            RegistryCorruptError: If the file is missing or its bytes do not match the digest.
        """
        try:
            data = info.artifact_path.read_bytes()
        except FileNotFoundError:
            raise RegistryCorruptError(
                f"{info.spec}: artifact {info.artifact_path} is missing"
            ) from None
        if artifact_digest(data) != info.digest:
            raise RegistryCorruptError(
                f"{info.spec}: artifact {info.artifact_path} does not match its digest "
                "(modified after registration)"
            )
        return data

    def load(self, spec: str) -> tuple[Teacher, VersionInfo]:
        """The teacher a spec names, and its version (for the run's record of versions used).

        The teacher gets the attributes ``registry_version`` (``"name@N"``) and
        ``registry_digest`` (the content digest), which a run records.
        """
        info = self.resolve(spec)
        try:
            teacher = teacher_from_artifact(self.read_artifact(info), info.artifact_meta)
        except ArtifactError as exc:
            raise RegistryCorruptError(f"{info.spec}: {exc}") from None
        teacher.registry_version = info.spec  # type: ignore[attr-defined]
        teacher.registry_digest = info.digest  # type: ignore[attr-defined]
        return teacher, info

    def load_teacher(self, spec: str) -> Teacher:
        """The teacher a spec names: ``"dp@3"``, ``"dp@deployed"``, ``"dp"`` (see ``resolve``)."""
        return self.load(spec)[0]

    def lineage(self, name: str, version: Ref) -> list[VersionInfo]:
        """The chain of versions from the root ancestor to ``version`` (inclusive), with runs."""
        chain = [self.get(name, version)]
        seen = {chain[0].version}
        while chain[-1].parent is not None:
            parent = chain[-1].parent
            if parent in seen or parent >= chain[-1].version:
                raise RegistryCorruptError(f"{chain[-1].spec}: bad parent {parent}")
            seen.add(parent)
            chain.append(self._read(name, parent))
        return chain[::-1]

    def register(
        self,
        name: str,
        source: Teacher | bytes | tuple[bytes, Mapping[str, Any]],
        *,
        parent: Ref | None = None,
        trainer: Mapping[str, Any] | None = None,
        runs: Iterable[RunRef | Mapping[str, Any]] = (),
        metrics: Mapping[str, Any] | None = None,
        created_by: str | None = None,
    ) -> VersionInfo:
        """Add a new immutable version of a teacher (numbered max + 1 under the lock).

        Args:
            name: Teacher name (created on its first version).
            source: A teacher, artifact bytes, or ``(bytes, meta)`` from
                :func:`~edlc.teachers.artifacts.teacher_to_artifact`.
            parent: The version it was trained from (number, ``latest`` or alias).
            trainer: Trainer settings (JSON data).
            runs: Training runs (:class:`RunRef` or ``{path, sha256, tick_range}``).
            metrics: Offline metrics (JSON data; non-finite floats stored as strings).
            created_by: Who registers it (default: the registry's ``created_by``).

        Returns:
            The new version. Identical content (same digest) still gets a new version; its
            ``same_content_as`` names the first version with that digest.

        Raises:
            RegistryError: Bad name, unknown parent, or a kind differing from the teacher's
                earlier versions.
        """
        check_name(name)
        data, meta = coerce_artifact(source)
        run_refs = tuple(RunRef.coerce(r) for r in runs)
        trainer_data = json_safe(dict(trainer or {}))
        metrics_data = json_safe(dict(metrics or {}))
        with self._lock:
            self._init_root()
            vdir = self._versions_dir(name)
            vdir.mkdir(parents=True, exist_ok=True)
            store.clean_temp(vdir)
            store.clean_temp(self._teacher_dir(name))
            numbers = self._numbers(name)
            parent_no = None if parent is None else self._number(name, parent)
            earlier = [self._read(name, v) for v in numbers]
            if earlier and earlier[-1].kind != meta["kind"]:
                raise RegistryError(
                    f"{name} holds {earlier[-1].kind!r} teachers "
                    f"({self._describe(name, numbers)}); refusing a {meta['kind']!r} artifact: "
                    "use another name"
                )
            same = next((e.version for e in earlier if e.digest == meta["digest"]), None)
            version = (numbers[-1] if numbers else 0) + 1
            info = VersionInfo(
                name=name,
                version=version,
                kind=meta["kind"],
                parent=parent_no,
                digest=meta["digest"],
                trainer=trainer_data,
                runs=run_refs,
                metrics=metrics_data,
                edlc_version=EDLC_VERSION,
                created=datetime.now(UTC).isoformat(timespec="seconds"),
                created_by=created_by or self.created_by,
                same_content_as=same,
                artifact_meta=meta,
                path=vdir / str(version),
            )
            dest = vdir / str(version)
            with refused_writes(dest, f"version {version} was not published"):
                tmp = store.make_temp_dir(vdir, str(version))
                try:
                    store.write_new_file(tmp / "artifact.npz", data)
                    store.write_new_file(
                        tmp / "manifest.json", store.dumps_json(info.to_manifest())
                    )
                    store.publish_dir(tmp, dest, pause_point="version-written")
                except BaseException:  # e.g. a full disk: the space of the half version back
                    if tmp.exists():
                        shutil.rmtree(tmp, ignore_errors=True)
                    raise
        return info

    def set_alias(self, name: str, alias: str, version: Ref, *, action: str = "set") -> AliasMove:
        """Point ``alias`` at a version (number, ``latest`` or alias).

        The old target goes onto the alias's rollback stack. Setting an alias to the version it
        already names changes and logs nothing.
        """
        check_alias(alias)
        with self._lock:
            target = self._number(name, version)
            state = self._alias_state(name)
            move = state.move(name, alias, target, action)
            if move.changed:
                alias_io.write_aliases(self._teacher_dir(name), state, move, self.created_by)
        return move

    def deploy(self, name: str, version: Ref = "latest", alias: str = DEFAULT_ALIAS) -> AliasMove:
        """Move ``alias`` (default ``deployed``) to a version (number, ``latest`` or alias)."""
        return self.set_alias(name, alias, version, action="deploy")

    def rollback(self, name: str, alias: str = DEFAULT_ALIAS) -> AliasMove:
        """Move ``alias`` back to the target it had before its last move.

        Earlier targets form a stack: repeated rollbacks walk back through them.

        Raises:
            RollbackError: If the alias does not exist or is at its first target.
        """
        check_alias(alias)
        with self._lock:
            numbers = self._known(name)
            state = self._alias_state(name)
            move = state.pop(name, alias)
            if move is None:
                current = state.aliases.get(alias)
                if current is None:
                    raise RollbackError(
                        f"{name} has no alias {alias!r} to roll back "
                        f"({self._describe(name, numbers)})"
                    )
                raise RollbackError(
                    f"{name}: alias {alias!r} has no earlier target to roll back "
                    f"to ({name}@{current} is the first version it pointed at)"
                )
            alias_io.write_aliases(self._teacher_dir(name), state, move, self.created_by)
        return move
