"""The fuzz profiles: quick by default (a few hundred cases), long with ``--fuzz-long``.

``pytest tests/fuzz --fuzz-long -n 2`` runs the long profile (10,000 MCAP mutations, 1,000 input
mutations, 150 through the CLI) in blocks spread over the workers.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

QUICK = {"mcap": 240, "input": 150, "cli": 12}
LONG = {"mcap": 10_000, "input": 1_000, "cli": 150}
CASE_SECONDS = 20
"""Time bound of one case: more is a hang."""


BLOCK = {"mcap": 120, "input": 150, "cli": 6}
"""Cases per test item (the blocks of a profile run in parallel under ``pytest -n``)."""


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """Split each profile into blocks of seeds: ``(kind)_block`` = ``(first seed, count)``."""
    counts = LONG if metafunc.config.getoption("--fuzz-long") else QUICK
    for kind in counts:
        name = f"{kind}_block"
        if name in metafunc.fixturenames:
            size = BLOCK[kind]
            blocks = [(s, min(size, counts[kind] - s)) for s in range(0, counts[kind], size)]
            metafunc.parametrize(name, blocks, ids=[f"seeds{a}-{a + n - 1}" for a, n in blocks])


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
