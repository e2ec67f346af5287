"""Errors (and the one warning) of :mod:`edlc.record`.

All are :class:`~edlc.errors.EdlcError` subclasses with a one-line message naming the problem.
"""

from __future__ import annotations

from edlc.errors import EdlcError

__all__ = [
    "DamagedRecordingError",
    "IncompleteRecordingWarning",
    "InvalidRecordError",
    "NotMcapError",
    "RecordError",
    "RecorderClosedError",
    "RecoverError",
    "UnknownTopicError",
]


class RecordError(EdlcError):
    """Base class of the errors of :mod:`edlc.record`."""


class NotMcapError(RecordError):
    """The file is not an MCAP file (wrong magic bytes)."""

    def __init__(self, path: object, why: str | None = None) -> None:
        super().__init__(f"{path} is not an MCAP file" + (f" ({why})" if why else ""))
        self.path = path


class InvalidRecordError(RecordError, ValueError):
    """A value handed to the recorder cannot be recorded (e.g. arrays of different lengths)."""


class DamagedRecordingError(RecordError):
    """A recording cannot be read the way asked (a damaged record that cannot be stepped over).

    Raised where a file must be read whole and intact (e.g. to verify it); the tolerant readers
    (:func:`edlc.record.read_run`) skip the damage with a warning instead.
    """


class RecorderClosedError(RecordError):
    """A write was attempted on a recorder that is already closed."""


class UnknownTopicError(RecordError, LookupError):
    """A topic (or table of a topic) was asked for that the run does not contain."""

    def __str__(self) -> str:  # LookupError would quote the message
        return str(self.args[0]) if self.args else "unknown topic"


class RecoverError(RecordError):
    """``recover`` cannot write its output (same path as the input, output exists, ...)."""


class IncompleteRecordingWarning(UserWarning):
    """Issued by :func:`edlc.record.read_run` for a file without a valid summary (a killed run)."""
