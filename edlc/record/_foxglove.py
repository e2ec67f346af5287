"""Encoding of the viewer-facing Foxglove messages (``foxglove.PointCloud``, ``foxglove.Log``).

Robot positions are one ``foxglove.PointCloud`` per tick and swarm: ``x, y, z`` as float32
(point stride 12 bytes) in frame ``world``, packed from the arrays with one ``tobytes()``. Rerun's
MCAP loader maps it to ``Points3D``; Foxglove's 3D panel shows it directly. The constant part of
the message (frame, pose, fields) is encoded once; per tick only the timestamp and the data are
encoded, giving the same bytes as ``PointCloud.SerializeToString()``.
"""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

from edlc.record._wire import encode_varint

__all__ = ["POINT_DTYPE", "encode_log", "encode_point_cloud", "timestamp_bytes"]

POINT_DTYPE = np.dtype("<f4")
"""Element type of the point coordinates."""

_POINT_CLOUD_TEMPLATE = PointCloud(
    frame_id="world",
    pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)),
    point_stride=12,
    fields=[
        PackedElementField(name=name, offset=4 * i, type=PackedElementField.FLOAT32)
        for i, name in enumerate("xyz")
    ],
)
_TEMPLATES: dict[str, bytes] = {}
_TIMESTAMP_TAG = b"\x0a"  # field 1, length-delimited
_DATA_TAG = b"\x32"  # field 6, length-delimited


def timestamp_bytes(ns: int) -> bytes:
    """Encoding of a ``google.protobuf.Timestamp`` sub-message field (field 1) for ``ns``."""
    seconds, nanos = divmod(ns, 1_000_000_000)
    body = (b"\x08" + encode_varint(seconds) if seconds else b"") + (
        b"\x10" + encode_varint(nanos) if nanos else b""
    )
    return _TIMESTAMP_TAG + encode_varint(len(body)) + body


def _template(frame_id: str) -> bytes:
    raw = _TEMPLATES.get(frame_id)
    if raw is None:
        msg = PointCloud()
        msg.CopyFrom(_POINT_CLOUD_TEMPLATE)
        msg.frame_id = frame_id
        raw = _TEMPLATES[frame_id] = msg.SerializeToString(deterministic=True)
    return raw


def encode_point_cloud(
    ns: int, x: np.ndarray, y: np.ndarray, z: np.ndarray | None = None, frame_id: str = "world"
) -> bytes:
    """Encode a ``foxglove.PointCloud`` of the points ``(x, y, z)`` (z = 0 when not given).

    Args:
        ns: Timestamp in ns (``tick * dt_ns``).
        x: Point x coordinates.
        y: Point y coordinates (same length).
        z: Point z coordinates, or ``None`` for 0.
        frame_id: Coordinate frame.

    Returns:
        The message encoding.
    """
    n = len(x)
    pts = np.zeros((n, 3), dtype=POINT_DTYPE)
    pts[:, 0] = x
    pts[:, 1] = y
    if z is not None:
        pts[:, 2] = z
    data = pts.tobytes()
    if not data:
        return timestamp_bytes(ns) + _template(frame_id)
    return b"".join(
        (timestamp_bytes(ns), _template(frame_id), _DATA_TAG, encode_varint(len(data)), data)
    )


def encode_log(ns: int, level: int, message: str, name: str) -> bytes:
    """Encode a ``foxglove.Log`` message.

    Args:
        ns: Timestamp in ns.
        level: A ``foxglove.Log.Level`` value.
        message: The text.
        name: The logger name (e.g. ``edlc`` or ``world``).

    Returns:
        The message encoding.
    """
    msg = Log(level=level, message=message, name=name)  # type: ignore[arg-type]
    msg.timestamp.FromNanoseconds(ns)
    data: bytes = msg.SerializeToString(deterministic=True)
    return data
