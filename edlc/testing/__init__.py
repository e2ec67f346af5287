"""A test kit shipped with edlc: helpers for checking worlds, runs and machines.

* :mod:`edlc.testing.dispatch`: restricted-CPU-dispatch variants of this machine (the check that
  a recording does not depend on AVX-512, AVX2 or FMA code paths).
"""
