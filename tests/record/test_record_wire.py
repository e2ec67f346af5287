"""The fast encoders give exactly the bytes of the generated classes' SerializeToString()."""

from __future__ import annotations

from typing import Any

import numpy as np
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from google.protobuf.descriptor import FieldDescriptor as FD
from google.protobuf.message_factory import GetMessageClass
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc.record import schemas as S
from edlc.record._foxglove import encode_point_cloud
from edlc.record._wire import MessageEncoder, encode_varint

_INT_RANGES = {
    FD.TYPE_UINT64: (0, 2**64 - 1),
    FD.TYPE_UINT32: (0, 2**32 - 1),
    FD.TYPE_INT32: (-(2**31), 2**31 - 1),
    FD.TYPE_SFIXED32: (-(2**31), 2**31 - 1),
    FD.TYPE_SFIXED64: (-(2**63), 2**63 - 1),
}
_NP = {
    FD.TYPE_SFIXED32: np.int32,
    FD.TYPE_SFIXED64: np.int64,
    FD.TYPE_DOUBLE: np.float64,
    FD.TYPE_BOOL: np.bool_,
    FD.TYPE_ENUM: np.int64,
}
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


def _scalar(f: Any) -> st.SearchStrategy:
    if f.type in _INT_RANGES:
        return st.integers(*_INT_RANGES[f.type])
    if f.type == FD.TYPE_DOUBLE:
        return floats
    if f.type == FD.TYPE_BOOL:
        return st.booleans()
    if f.type == FD.TYPE_ENUM:
        return st.sampled_from([v.number for v in f.enum_type.values])
    if f.type == FD.TYPE_STRING:
        return st.text(max_size=8)
    raise AssertionError(f.type)


def _values(descriptor: Any) -> st.SearchStrategy:
    fields = {}
    for f in descriptor.fields:
        if f.type == FD.TYPE_MESSAGE:
            fields[f.name] = st.lists(_values(f.message_type), max_size=3)
        elif f.is_repeated:
            fields[f.name] = st.lists(_scalar(f), max_size=6)
        else:
            fields[f.name] = _scalar(f)
    return st.fixed_dictionaries({}, optional=fields)


def _to_numpy(descriptor: Any, values: dict) -> dict:
    out = {}
    for name, v in values.items():
        f = descriptor.fields_by_name[name]
        if f.type == FD.TYPE_MESSAGE:
            enc = MessageEncoder(f.message_type)
            out[name] = [enc.encode(_to_numpy(f.message_type, item)) for item in v]
        elif f.is_repeated and f.type in _NP:
            out[name] = np.array(v, dtype=_NP[f.type])
        else:
            out[name] = v
    return out


def _build(cls: Any, values: dict) -> Any:
    msg = cls()
    for name, v in values.items():
        f = cls.DESCRIPTOR.fields_by_name[name]
        if f.type == FD.TYPE_MESSAGE:
            sub = GetMessageClass(f.message_type)
            getattr(msg, name).extend(_build(sub, item) for item in v)
        elif f.is_repeated:
            getattr(msg, name).extend(v)
        else:
            setattr(msg, name, v)
    return msg


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_message_encoder_matches_serialize(data: st.DataObject) -> None:
    cls = data.draw(st.sampled_from(sorted(S.OWN_SCHEMAS.values(), key=lambda c: c.__name__)))
    values = data.draw(_values(cls.DESCRIPTOR))
    got = MessageEncoder(cls.DESCRIPTOR).encode(_to_numpy(cls.DESCRIPTOR, values))
    assert got == _build(cls, values).SerializeToString()
    assert cls.FromString(got) == _build(cls, values)


@given(st.integers(0, 2**64 - 1))
def test_varint_matches_protobuf(value: int) -> None:
    from google.protobuf.internal.encoder import _VarintBytes

    assert encode_varint(value) == _VarintBytes(value)


@settings(max_examples=40, deadline=None)
@given(
    ns=st.integers(0, 2**62),
    xs=st.lists(st.floats(-1e6, 1e6, width=32), max_size=20),
    with_z=st.booleans(),
)
def test_point_cloud_matches_generated(ns: int, xs: list[float], with_z: bool) -> None:
    x = np.array(xs, dtype=np.float64)
    y = x[::-1].copy()
    z = x * 2 if with_z else None
    pts = np.zeros((len(x), 3), np.float32)
    pts[:, 0], pts[:, 1] = x, y
    if z is not None:
        pts[:, 2] = z
    ref = PointCloud(frame_id="world", point_stride=12, data=pts.tobytes())
    ref.timestamp.FromNanoseconds(ns)
    ref.pose.position.SetInParent()
    ref.pose.orientation.w = 1.0
    ref.fields.extend(
        PackedElementField(name=n, offset=4 * i, type=PackedElementField.FLOAT32)
        for i, n in enumerate("xyz")
    )
    assert encode_point_cloud(ns, x, y, z) == ref.SerializeToString()


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_positional_encoder_matches_serialize(data: st.DataObject) -> None:
    """``positional`` (the per-tick topics' encoders) gives the bytes of ``encode``, zeros and
    negative zeros included."""
    classes = sorted((*S.OWN_SCHEMAS.values(), S.TeacherMessage), key=lambda c: c.__name__)
    cls = data.draw(st.sampled_from(classes))
    values = data.draw(_values(cls.DESCRIPTOR))
    if data.draw(st.booleans()):  # zeros everywhere a zero is possible
        values = {k: [] if isinstance(v, list) else type(v)() for k, v in values.items()}
        values.update({k: -0.0 for k, v in values.items() if isinstance(v, float)})
    enc = MessageEncoder(cls.DESCRIPTOR)
    arrays = _to_numpy(cls.DESCRIPTOR, values)
    positional = enc.positional(*enc.names)
    got = positional(*(arrays.get(name) for name in enc.names))
    assert got == enc.encode(arrays) == _build(cls, values).SerializeToString()


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_teacher_message_encoder_matches_serialize(data: st.DataObject) -> None:
    """The hand-written ``edlc.TeacherMessage`` encoder (``/messages`` items), every field."""
    from edlc.record._teacher_message import encode_teacher_message

    fields = sorted(S.TeacherMessage.DESCRIPTOR.fields, key=lambda f: f.number)
    values = data.draw(st.fixed_dictionaries({f.name: _scalar(f) for f in fields}))
    if data.draw(st.booleans()):
        values["expected_reward"] = -0.0
    got = encode_teacher_message(*(values[f.name] for f in fields))
    assert got == _build(S.TeacherMessage, values).SerializeToString()
    assert got == MessageEncoder(S.TeacherMessage.DESCRIPTOR).encode(values)
