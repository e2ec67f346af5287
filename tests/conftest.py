"""Options of the whole suite: ``--fuzz-long`` runs the long fuzz profile (``tests/fuzz/``)."""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--fuzz-long",
        action="store_true",
        default=False,
        help="run the long fuzz profile (10,000 MCAP mutations, 1,000 input mutations)",
    )
