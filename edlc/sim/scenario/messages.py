"""Pydantic's error types in the words of edlc's one-line errors (scenario and physics tables)."""

from __future__ import annotations

__all__ = ["BOUNDS", "MESSAGES"]

MESSAGES = {
    "missing": "required",
    "extra_forbidden": "unknown field",
    "int_parsing": "must be an integer",
    "int_type": "must be an integer",
    "int_from_float": "must be an integer",
    "float_parsing": "must be a number",
    "float_type": "must be a number",
    "finite_number": "must be finite",
    "bool_parsing": "must be true or false",
    "bool_type": "must be true or false",
    "string_type": "must be a string",
    "string_too_short": "must not be empty",
    "model_type": "must be a table",
    "model_attributes_type": "must be a table",
    "dict_type": "must be a table",
    "tuple_type": "must be an array of tables",
    "list_type": "must be an array",
}
"""Error type -> what the value must be."""

BOUNDS = {
    "greater_than": ">",
    "greater_than_equal": ">=",
    "less_than": "<",
    "less_than_equal": "<=",
}
"""Bound error type -> its operator (``must be >= 1``)."""
