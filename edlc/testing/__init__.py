"""The test kit shipped with edlc: check your own leaves, worlds and runs as edlc's tests do.

(As py_trees ships ``py_trees.tests`` and Gymnasium ``check_env``.)

* :func:`check_world`: the reference and batched forms of a world's leaves agree, tick by tick;
* :func:`check_determinism`: a config gives the same MCAP bytes twice (and across CPU dispatch);
* :class:`ScriptWorld`, :func:`run_both` (:mod:`edlc.testing.scripted`): scripted leaves and a
  tick-table runner for both engines;
* :mod:`edlc.testing.fixtures`: stored fixture runs in a folder the caller names (record,
  re-simulate and compare, regenerate: ``edlc fixtures``);
* :mod:`edlc.testing.dispatch` (imported on its own: ``python -m edlc.testing.dispatch``): this
  machine's restricted-CPU-dispatch variants (the check that a
  recording does not depend on AVX-512, AVX2 or FMA code paths).

Example::

    import edlc.testing as t
    t.check_determinism("small", overrides={"robots": 3, "episodes": 2}, across_cpus=True)
"""

from edlc.testing.checks import CheckError, DeterminismReport, check_determinism, check_world
from edlc.testing.fixtures import FixtureSpec, check_fixture, load_specs, update_fixtures
from edlc.testing.scripted import ScriptWorld, run_both

__all__ = [
    "CheckError",
    "DeterminismReport",
    "FixtureSpec",
    "ScriptWorld",
    "check_determinism",
    "check_fixture",
    "check_world",
    "load_specs",
    "run_both",
    "update_fixtures",
]
