"""Teachers from a recording's attachments: how a run re-simulates without the registry.

Every run attaches the artifact of each teacher as it was at the start (``teachers/<spec>.npz``).
:class:`AttachedTeachers` offers the registry's ``load_teacher`` over those attachments, so
``edlc replay --verify`` rebuilds registry teachers exactly as the run had them, even when the
registry has moved on or is not on this machine.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from edlc.errors import EdlcError
from edlc.teachers.artifacts import teacher_from_artifact

__all__ = ["AttachedTeachers"]


class AttachedTeachers:
    """A read-only, registry-like view over ``teachers/<spec>.npz`` attachments.

    Args:
        attachments: Attachment name -> attachment (with a ``data`` attribute, as in
            :attr:`edlc.record.Run.attachments`).
    """

    def __init__(self, attachments: Mapping[str, Any]) -> None:
        self._data = {
            name.removeprefix("teachers/").removesuffix(".npz"): getattr(a, "data", a)
            for name, a in attachments.items()
            if name.startswith("teachers/")
        }

    def specs(self) -> list[str]:
        """The teacher specs with an attached artifact."""
        return sorted(self._data)

    def load_teacher(self, spec: str) -> Any:
        """The teacher attached for ``spec`` (its registry version recorded as in the run)."""
        try:
            data = self._data[spec]
        except KeyError:
            known = ", ".join(self.specs()) or "none"
            raise EdlcError(
                f"the recording has no artifact for teacher {spec!r} (has: {known})"
            ) from None
        teacher = teacher_from_artifact(data)
        teacher.registry_version = spec  # type: ignore[attr-defined]
        return teacher
