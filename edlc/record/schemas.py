"""The recording schemas: message classes, topics, stable enum codes and FileDescriptorSets.

Own messages (package ``edlc``) are generated from ``edlc/record/proto/*.proto``; viewer-facing
topics use the Foxglove protobuf schemas (``foxglove.PointCloud`` for robot positions,
``foxglove.Log`` for events). Every schema is stored in the MCAP file as a complete
``FileDescriptorSet`` (the file and all its dependencies), so any protobuf-aware MCAP tool
(mcap-protobuf-support, Foxglove, Rerun) decodes the messages without our code.
"""

from __future__ import annotations

from enum import IntEnum
from functools import cache
from typing import Any

from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from mcap_protobuf.schema import build_file_descriptor_set

from edlc.codes import MessageKind, RewardKind
from edlc.record.proto.swarm_pb2 import RewardEvents, SwarmState
from edlc.record.proto.teachers_pb2 import (
    EpisodeSummary,
    SampleBatch,
    TeacherMessage,
    TeacherMessages,
    TeacherModel,
)
from edlc.record.proto.world_pb2 import GraphSnapshot, WorldEvent
from edlc.record.proto.xbt_pb2 import XbtTrace

__all__ = [
    "EPISODES_TOPIC",
    "EVENTS_TOPIC",
    "FORMAT_VERSION",
    "GRAPH_TOPIC",
    "LOG_TOPIC",
    "MESSAGES_TOPIC",
    "OWN_SCHEMAS",
    "REWARDS_TOPIC",
    "RUN_METADATA",
    "SAMPLES_TOPIC",
    "STATE_TOPIC",
    "TRACE_TOPIC",
    "EpisodeSummary",
    "GraphSnapshot",
    "Log",
    "LogLevel",
    "MessageKind",
    "PointCloud",
    "RewardEvents",
    "RewardKind",
    "SampleBatch",
    "SwarmState",
    "TeacherMessage",
    "TeacherMessages",
    "TeacherModel",
    "WorldEvent",
    "XbtStatus",
    "XbtTrace",
    "file_descriptor_set",
    "model_topic",
    "poses_topic",
    "schema_name",
]

FORMAT_VERSION = "1"
"""Version of the edlc recording layout (stored in the ``edlc.run`` metadata as ``format``)."""

RUN_METADATA = "edlc.run"
"""Name of the MCAP metadata record that describes the run."""

GRAPH_TOPIC = "/world/graph"
EVENTS_TOPIC = "/world/events"
STATE_TOPIC = "/swarm/state"
REWARDS_TOPIC = "/rewards"
MESSAGES_TOPIC = "/messages"
EPISODES_TOPIC = "/episodes"
SAMPLES_TOPIC = "/samples"
TRACE_TOPIC = "/xbt/trace"
LOG_TOPIC = "/log"

OWN_SCHEMAS: dict[str, Any] = {
    cls.DESCRIPTOR.full_name: cls
    for cls in (
        GraphSnapshot,
        WorldEvent,
        SwarmState,
        RewardEvents,
        TeacherMessages,
        EpisodeSummary,
        TeacherModel,
        SampleBatch,
        XbtTrace,
    )
}
"""Schema name (e.g. ``edlc.SwarmState``) -> generated message class, for the own schemas."""


class XbtStatus(IntEnum):
    """Status of an XBT node in a trace (``edlc.XbtStatus``; same values as ``edlc.xbt.Status``)."""

    INACTIVE = 0
    SUCCEEDED = 1
    FAILED = 2
    RUNNING = 3


class LogLevel(IntEnum):
    """Level of a ``foxglove.Log`` message."""

    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


def poses_topic(swarm: int = 0) -> str:
    """Topic of the positions of a swarm: ``/swarm/poses`` for swarm 0, else ``/swarm/<k>/poses``.

    Args:
        swarm: Index of the swarm.

    Returns:
        The topic name.
    """
    return "/swarm/poses" if swarm == 0 else f"/swarm/{swarm}/poses"


def model_topic(teacher: str) -> str:
    """Topic of a teacher's model snapshots: ``/teachers/<name>/model``.

    Args:
        teacher: Teacher name.

    Returns:
        The topic name.
    """
    return f"/teachers/{teacher}/model"


def schema_name(message_class: Any) -> str:
    """Full protobuf name of a message class (the MCAP schema name), e.g. ``edlc.SwarmState``."""
    return str(message_class.DESCRIPTOR.full_name)


@cache
def _fds_bytes(message_class: Any) -> bytes:
    data: bytes = build_file_descriptor_set(message_class).SerializeToString(deterministic=True)
    return data


def file_descriptor_set(message_class: Any) -> bytes:
    """Serialized ``FileDescriptorSet`` of a message class: its file and every dependency.

    Args:
        message_class: A generated protobuf message class.

    Returns:
        The bytes stored as the MCAP schema data (encoding ``protobuf``).
    """
    return _fds_bytes(message_class)
