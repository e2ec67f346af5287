"""Options and fixtures of the whole suite.

``--fuzz-long`` runs the long fuzz profile (``tests/fuzz/``); ``here`` is a fresh working folder.
"""

from __future__ import annotations

from pathlib import Path

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--fuzz-long",
        action="store_true",
        default=False,
        help="run the long fuzz profile (10,000 MCAP mutations, 1,000 input mutations)",
    )


@pytest.fixture
def here(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh folder that is the working folder for the test (where the CLI writes)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path
