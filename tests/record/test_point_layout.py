"""Point layouts of ``foxglove.PointCloud``: checked in one place, a bad one never a traceback.

A damaged position message (found by the fuzzer: ``point_stride`` of 4.3e9) gave ``ValueError:
integer won't fit into a C int`` in ``edlc replay --json``; the tables and the JSON records now
share :func:`~edlc.record.decode.point_dtype`.
"""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc.record.decode import MAX_POINT_STRIDE, point_dtype
from edlc.replay.message_json import message_fields

F32 = PackedElementField.NumericType.FLOAT32


def cloud(stride: int, offsets: tuple[int, ...] = (0, 4, 8), names: str = "xyz") -> PointCloud:
    fields = [
        PackedElementField(name=n, offset=o, type=F32) for n, o in zip(names, offsets, strict=False)
    ]
    pts = np.arange(6, dtype="<f4")
    return PointCloud(frame_id="world", point_stride=stride, fields=fields, data=pts.tobytes())


def test_the_written_layout_decodes() -> None:
    fields = message_fields(cloud(12))
    assert fields["x"] == [0.0, 3.0] and fields["y"] == [1.0, 4.0] and fields["z"] == [2.0, 5.0]


@pytest.mark.parametrize(
    ("stride", "offsets", "names"),
    [
        (0, (0, 4, 8), "xyz"),
        (2**32 - 1, (0, 4, 8), "xyz"),  # the fuzzer's case (4.3e9)
        (MAX_POINT_STRIDE + 1, (0, 4, 8), "xyz"),
        (12, (0, 4, 10), "xyz"),  # z runs past the stride
        (12, (0, 4, 8), "xxz"),  # a name twice
    ],
)
def test_a_bad_layout_is_none_and_its_bytes_are_kept(stride, offsets, names) -> None:
    message = cloud(stride, offsets, names)
    assert point_dtype(message) is None
    fields = message_fields(message)
    assert fields["data"] == bytes(message.data).hex() and "x" not in fields


@settings(max_examples=200, deadline=None)
@given(
    stride=st.integers(0, 2**32 - 1),
    offsets=st.lists(st.integers(0, 2**32 - 1), min_size=1, max_size=3),
)
def test_any_layout_gives_a_dtype_that_fits_or_none(stride: int, offsets: list[int]) -> None:
    message = cloud(stride, tuple(offsets), "xyz"[: len(offsets)])
    dt = point_dtype(message)
    if dt is not None:
        assert 0 < dt.itemsize <= MAX_POINT_STRIDE
        assert all(dt.fields[n][1] + 4 <= dt.itemsize for n in dt.names)
    message_fields(message)  # never raises
