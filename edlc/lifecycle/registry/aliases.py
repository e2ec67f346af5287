"""A teacher's aliases on disk: ``aliases.json`` (targets + rollback stacks) and its move log.

``aliases.json`` is the one source of truth: ``{"format": 1, "aliases": {alias: version},
"previous": {alias: [older targets, oldest first]}}``, replaced atomically on every move, so a
move and its rollback entry are written together. ``history.jsonl`` is an append-only audit log
(one JSON line per move, written after ``aliases.json`` under the same lock); if a writer is
killed between the two, the log misses that last move, never the other way round.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from edlc.lifecycle.registry import store
from edlc.lifecycle.registry.model import AliasMove, RegistryCorruptError, strict_int

__all__ = ["AliasState", "read_aliases", "read_history", "write_aliases"]

ALIASES_FILE = "aliases.json"
HISTORY_FILE = "history.jsonl"


@dataclass
class AliasState:
    """Alias targets and rollback stacks of one teacher (mutable working copy).

    Attributes:
        aliases: Alias -> version.
        previous: Alias -> earlier targets, oldest first (the rollback stack).
    """

    aliases: dict[str, int] = field(default_factory=dict)
    previous: dict[str, list[int]] = field(default_factory=dict)

    def move(self, name: str, alias: str, target: int, action: str) -> AliasMove:
        """Point ``alias`` at ``target``, pushing its old target (no change if it is the same)."""
        old = self.aliases.get(alias)
        if old != target:
            self.aliases[alias] = target
            if old is not None:
                self.previous.setdefault(alias, []).append(old)
        return AliasMove(name, alias, target, old, action)

    def pop(self, name: str, alias: str) -> AliasMove | None:
        """Move ``alias`` back to its last earlier target; ``None`` if it has none."""
        stack = self.previous.get(alias)
        if alias not in self.aliases or not stack:
            return None
        old = self.aliases[alias]
        self.aliases[alias] = stack.pop()
        return AliasMove(name, alias, self.aliases[alias], old, "rollback")

    def to_json(self) -> dict[str, Any]:
        """The ``aliases.json`` content."""
        return {
            "format": 1,
            "aliases": dict(sorted(self.aliases.items())),
            "previous": {k: list(v) for k, v in sorted(self.previous.items()) if v},
        }


def read_aliases(teacher_dir: Path) -> AliasState:
    """Read a teacher's ``aliases.json`` (empty state if there is none).

    Raises:
        RegistryCorruptError: If the file is not valid.
    """
    path = Path(teacher_dir) / ALIASES_FILE
    data = store.read_json(path, {})
    try:
        return AliasState(
            aliases={str(k): strict_int(v, k) for k, v in data.get("aliases", {}).items()},
            previous={
                str(k): [strict_int(x, k) for x in v] for k, v in data.get("previous", {}).items()
            },
        )
    except (AttributeError, TypeError, ValueError):
        raise RegistryCorruptError(f"{path}: malformed aliases file") from None


def write_aliases(teacher_dir: Path, state: AliasState, move: AliasMove, by: str) -> None:
    """Replace ``aliases.json`` atomically, then log the move (call under the registry lock)."""
    teacher_dir = Path(teacher_dir)
    store.clean_temp(teacher_dir)
    store.write_json(teacher_dir / ALIASES_FILE, state.to_json(), pause_point="aliases-written")
    store.append_jsonl(
        teacher_dir / HISTORY_FILE,
        {
            "alias": move.alias,
            "action": move.action,
            "from": move.previous,
            "to": move.version,
            "time": datetime.now(UTC).isoformat(timespec="seconds"),
            "by": by,
        },
    )


def read_history(teacher_dir: Path, alias: str | None = None) -> list[dict[str, Any]]:
    """Logged alias moves, oldest first, optionally of one alias (torn lines skipped)."""
    moves = store.read_jsonl(Path(teacher_dir) / HISTORY_FILE)
    return [m for m in moves if isinstance(m, dict) and alias in (None, m.get("alias"))]
