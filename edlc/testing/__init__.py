"""A test kit shipped with edlc: helpers for checking worlds, runs and machines.

* :mod:`edlc.testing.fixtures`: stored fixture runs (``fixtures.toml`` plus recordings) in a
  folder the caller names: record, re-simulate and compare, regenerate (``edlc fixtures``).
* :mod:`edlc.testing.dispatch`: restricted-CPU-dispatch variants of this machine (the check that
  a recording does not depend on AVX-512, AVX2 or FMA code paths).
"""
