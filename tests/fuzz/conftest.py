"""The fuzz profiles: quick by default (a few hundred cases), long with ``--fuzz-long``."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

QUICK = {"mcap": 240, "input": 150, "cli": 12}
LONG = {"mcap": 10_000, "input": 1_000, "cli": 150}
CASE_SECONDS = 20
"""Time bound of one case: more is a hang."""


@pytest.fixture(scope="session")
def profile(request: pytest.FixtureRequest) -> dict[str, int]:
    """How many cases of each kind to run."""
    return LONG if request.config.getoption("--fuzz-long") else QUICK


class Hang(Exception):
    """A case ran over its time bound."""


@contextmanager
def time_bound(seconds: int = CASE_SECONDS) -> Iterator[None]:
    """Raise :class:`Hang` if the block runs longer than ``seconds``."""

    def alarm(signum, frame):
        raise Hang(f"over {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
