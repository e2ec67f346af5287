"""The shared codes (edlc.codes) are the protobuf enums' values; every part uses the one copy."""

from __future__ import annotations

from enum import IntEnum

import pytest
from google.protobuf.descriptor import EnumDescriptor

from edlc import codes
from edlc.codes import Activity, MessageKind, RewardKind, names
from edlc.record import schemas
from edlc.record.proto import codes_pb2, swarm_pb2, teachers_pb2

PINNED: list[tuple[type[IntEnum], EnumDescriptor, str]] = [
    (Activity, codes_pb2.DESCRIPTOR.enum_types_by_name["Activity"], "ACTIVITY_"),
    (RewardKind, swarm_pb2.DESCRIPTOR.enum_types_by_name["RewardKind"], "REWARD_KIND_"),
    (MessageKind, teachers_pb2.DESCRIPTOR.enum_types_by_name["MessageKind"], "MESSAGE_KIND_"),
]


@pytest.mark.parametrize(("enum", "proto", "prefix"), PINNED, ids=lambda x: getattr(x, "name", ""))
def test_each_code_is_its_proto_enum_value(
    enum: type[IntEnum], proto: EnumDescriptor, prefix: str
) -> None:
    assert proto.full_name == f"edlc.{enum.__name__}"
    in_proto = {v.name.removeprefix(prefix): v.number for v in proto.values}
    assert {m.name: m.value for m in enum} == in_proto
    assert [m.value for m in enum] == list(range(len(enum)))  # names() indexes by code


def test_names_are_lower_case_by_code() -> None:
    assert names(Activity) == ("idle", "home", "rescue", "return", "explore")
    assert names(RewardKind) == ("move", "pickup", "dropoff", "failure")
    assert names(MessageKind) == ("plan_request", "plan", "report")


def test_no_recorded_schema_depends_on_codes_proto() -> None:
    # codes.proto only names the activity codes: recorded schemas (their FileDescriptorSets) stay
    # byte for byte what they were.
    for cls in schemas.OWN_SCHEMAS.values():
        assert "edlc/record/proto/codes.proto" not in [
            d.name for d in cls.DESCRIPTOR.file.dependencies
        ]


def test_every_part_uses_the_one_copy() -> None:
    from edlc.replay.playback import ACTIVITY_NAMES
    from edlc.teachers.messages import MessageKind as TeachersMessageKind

    assert schemas.RewardKind is codes.RewardKind and schemas.MessageKind is codes.MessageKind
    assert TeachersMessageKind is codes.MessageKind
    assert names(Activity) == ACTIVITY_NAMES
