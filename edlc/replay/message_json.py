"""JSON-ready dicts of decoded protobuf messages (the ``edlc replay --json`` payloads)."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from edlc.record.decode import point_dtype

__all__ = ["message_fields"]


def _enum_names(enum: Any) -> dict[int, str]:
    prefix = re.sub(r"(?<!^)(?=[A-Z])", "_", enum.name).upper() + "_"
    return {
        v.number: (v.name[len(prefix) :] if v.name.startswith(prefix) else v.name).lower()
        for v in enum.values
    }


def _finite(values: list[float]) -> list[float | None]:
    return [v if math.isfinite(v) else None for v in values]


def _point_columns(cloud: Any) -> dict[str, list[float | None]] | None:
    """One list per point field, ``None`` for a layout that is not one (the bytes are kept)."""
    dt = point_dtype(cloud)
    if dt is None:
        return None
    data = cloud.data[: len(cloud.data) - len(cloud.data) % dt.itemsize]
    points = np.frombuffer(data, dtype=dt)
    return {name: _finite(points[name].astype(np.float64).tolist()) for name in dt.names or ()}


def message_fields(message: Any) -> dict[str, Any]:
    """Every field of a protobuf message as JSON-ready values.

    Repeated fields become lists, enums their lower-case names without the type prefix
    (``REWARD_KIND_MOVE`` -> ``"move"``), nested messages dicts, bytes hex strings and
    non-finite floats ``None``. A ``foxglove.PointCloud`` gets its points decoded into one list
    per field (``x``, ``y``, ``z``) instead of its ``data`` bytes (its bytes, as hex, when its
    layout is not one).

    Args:
        message: A decoded protobuf message.

    Returns:
        Field name -> value.
    """
    out: dict[str, Any] = {}
    for f in message.DESCRIPTOR.fields:
        if f.name == "data" and message.DESCRIPTOR.full_name == "foxglove.PointCloud":
            columns = _point_columns(message)
            if columns is not None:  # a bad layout: the bytes as they are (below)
                out.update(columns)
                continue
        value = getattr(message, f.name)
        repeated = f.is_repeated
        if f.type == f.TYPE_MESSAGE:
            if repeated:
                out[f.name] = [message_fields(v) for v in value]
            else:
                out[f.name] = message_fields(value) if message.HasField(f.name) else None
        elif f.type == f.TYPE_ENUM:
            names = _enum_names(f.enum_type)
            out[f.name] = [names.get(v, v) for v in value] if repeated else names.get(value, value)
        elif f.type == f.TYPE_BYTES:
            out[f.name] = [bytes(v).hex() for v in value] if repeated else bytes(value).hex()
        elif f.type in (f.TYPE_DOUBLE, f.TYPE_FLOAT):
            out[f.name] = _finite(list(value)) if repeated else _finite([value])[0]
        else:
            out[f.name] = list(value) if repeated else value
    return out
