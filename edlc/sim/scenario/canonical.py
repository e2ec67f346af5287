"""The canonical TOML of a scenario: the exact text recorded into every run.

Every run stores ``Scenario.to_toml()`` as its ``scenario.toml`` attachment, and
``Scenario.digest()`` hashes it, so this writer fixes bytes that recordings already hold: scalars
first (an empty table inline, ``physics = {}``), then the tables and arrays of tables
(``[[damage]]``) in field order, arrays of scalars on one line, strings as JSON escapes them.
``tomli-w`` lays out the same data differently (empty tables as a trailing ``[physics]``, arrays
one element per line, short arrays of tables inline), which would change every recorded run and
every scenario digest; hence this small writer, which :func:`tomllib.loads` reads back exactly.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any

__all__ = ["dump_toml"]

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: str) -> str:
    return key if _BARE.match(key) else _string(key)


def _string(text: str) -> str:
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _inline(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, list):
        return "[" + ", ".join(_inline(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_inline(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def dump_toml(data: Mapping[str, Any], prefix: str = "") -> str:
    """The canonical TOML text of plain data (no ``None``): scalars first, then the tables.

    Args:
        data: Plain dicts, lists and scalars (``Scenario.to_dict()`` with ``None`` dropped).
        prefix: Dotted table path of ``data`` (for nested tables; empty at the top).

    Returns:
        The text, ending in one newline.

    Raises:
        TypeError: A value TOML cannot hold (never for a validated scenario).
    """
    lines: list[str] = []
    for key, value in data.items():
        if (not isinstance(value, dict) or not value) and not _is_table_array(value):
            lines.append(f"{_key(key)} = {_inline(value)}")
    for key, value in data.items():
        path = f"{prefix}{_key(key)}"
        if isinstance(value, dict) and value:
            body = dump_toml(value, path + ".")
            lines.extend(["", f"[{path}]", body.rstrip("\n")])
        elif _is_table_array(value):
            for item in value:
                body = dump_toml(item, path + ".")
                lines.extend(["", f"[[{path}]]", body.rstrip("\n")])
    return "\n".join(lines).lstrip("\n") + "\n"
