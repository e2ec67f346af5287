from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from typing import ClassVar as _ClassVar

DESCRIPTOR: _descriptor.FileDescriptor

class Activity(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    ACTIVITY_IDLE: _ClassVar[Activity]
    ACTIVITY_HOME: _ClassVar[Activity]
    ACTIVITY_RESCUE: _ClassVar[Activity]
    ACTIVITY_RETURN: _ClassVar[Activity]
    ACTIVITY_EXPLORE: _ClassVar[Activity]
ACTIVITY_IDLE: Activity
ACTIVITY_HOME: Activity
ACTIVITY_RESCUE: Activity
ACTIVITY_RETURN: Activity
ACTIVITY_EXPLORE: Activity
