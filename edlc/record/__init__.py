"""MCAP recording of runs: protobuf schemas, the recorder, the reader (to pandas), recovery.

- :class:`Recorder` writes one run: typed per-topic methods taking numpy arrays, the ``edlc.run``
  metadata record, attachments, flushes for crash safety; times are ``tick * dt_ns``.
- :func:`read_run` reads it back as a :class:`Run` (metadata, attachments, DataFrames per topic),
  also from a killed or truncated recording.
- :func:`recover` rewrites a damaged file into a complete one.

Topics (defaults; see :mod:`edlc.record.schemas`): ``/world/graph`` (edlc.GraphSnapshot),
``/world/events`` (edlc.WorldEvent), ``/swarm/state`` (edlc.SwarmState), ``/swarm/poses``
(foxglove.PointCloud), ``/rewards`` (edlc.RewardEvents), ``/messages`` (edlc.TeacherMessages),
``/episodes`` (edlc.EpisodeSummary), ``/teachers/<name>/model`` (edlc.TeacherModel),
``/xbt/trace`` (edlc.XbtTrace), ``/log`` (foxglove.Log).
"""

from typing import TYPE_CHECKING, Any

from edlc.record.errors import (
    IncompleteRecordingWarning,
    InvalidRecordError,
    NotMcapError,
    RecorderClosedError,
    RecordError,
    RecoverError,
    UnknownTopicError,
)
from edlc.record.recorder import Recorder, file_sha256, package_versions, sha256_digest
from edlc.record.schemas import (
    LogLevel,
    MessageKind,
    RewardKind,
    XbtStatus,
    model_topic,
    poses_topic,
)

if TYPE_CHECKING:
    from edlc.record.reader import AttachmentData, Run, RunInfo, TopicInfo, read_run
    from edlc.record.recover import RecoveryReport, recover

# The reader side needs pandas: imported on first use, so that recording stays light.
_LAZY = {
    "AttachmentData": "edlc.record.reader",
    "Run": "edlc.record.reader",
    "RunInfo": "edlc.record.reader",
    "TopicInfo": "edlc.record.reader",
    "read_run": "edlc.record.reader",
    "RecoveryReport": "edlc.record.recover",
    "recover": "edlc.record.recover",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'edlc.record' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = [
    "AttachmentData",
    "IncompleteRecordingWarning",
    "InvalidRecordError",
    "LogLevel",
    "MessageKind",
    "NotMcapError",
    "RecordError",
    "Recorder",
    "RecorderClosedError",
    "RecoverError",
    "RecoveryReport",
    "RewardKind",
    "Run",
    "RunInfo",
    "TopicInfo",
    "UnknownTopicError",
    "XbtStatus",
    "file_sha256",
    "model_topic",
    "package_versions",
    "poses_topic",
    "read_run",
    "recover",
    "sha256_digest",
]
