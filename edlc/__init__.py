"""edlc: run, record, replay and improve experiments with adaptive robot swarms.

The package follows the Ensemble Development Life Cycle: robots run Extended Behaviour Trees
(:mod:`edlc.xbt`) in simulated worlds (:mod:`edlc.sim`), learn from teachers
(:mod:`edlc.teachers`), every run is recorded to MCAP (:mod:`edlc.record`), analysed and used
for retraining (:mod:`edlc.feedback`) and redeployed through a versioned registry
(:mod:`edlc.lifecycle`).

The names a notebook needs are here, each loaded when first asked for (PEP 562), so that
``import edlc`` and ``edlc --help`` stay fast (``docs/python.md``)::

    import edlc

    result = edlc.simulate("small", episodes=2)       # -> runs/small-dp-s0.mcap
    run = edlc.read_run(result.path)                  # pandas frames per topic
    run.frame("/episodes")

* :func:`simulate`: run a scenario (a preset name, file, :class:`Scenario` or
  :class:`RunConfig`) with overrides and record it (:func:`edlc.lifecycle.face.simulate`);
* :func:`read_run`: a recorded run, its topics as pandas frames (:func:`edlc.record.read_run`);
* :func:`export`: runs or a sweep folder as Parquet datasets, a topic each
  (:func:`edlc.record.export.export`, ``edlc export``);
* :func:`read_dataset`: a topic of such a dataset as a ``pyarrow.dataset.Dataset``, or pandas
  with a filter (:func:`edlc.record.dataset.read_dataset`);
* :func:`fork`: continue a recorded run from a tick with changes
  (:func:`edlc.lifecycle.face.fork`);
* :func:`load_scenario`, :class:`Scenario`: scenarios (:mod:`edlc.sim.scenario`);
* :class:`RunConfig`: a whole run (:class:`edlc.experiment.RunConfig`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from edlc.experiment import RunConfig
    from edlc.lifecycle.face import fork, simulate
    from edlc.record import read_run
    from edlc.record.dataset import read_dataset
    from edlc.record.export import export
    from edlc.sim.scenario import Scenario, load_scenario

__all__ = [
    "RunConfig",
    "Scenario",
    "__version__",
    "export",
    "fork",
    "load_scenario",
    "read_dataset",
    "read_run",
    "simulate",
]


def _face(name: str) -> Any:
    """The face's name ``name`` (imported here, on first use; plain imports, no strings)."""
    if name in ("simulate", "fork"):
        from edlc.lifecycle import face

        return getattr(face, name)
    if name == "read_run":
        from edlc.record import read_run

        return read_run
    if name == "read_dataset":
        from edlc.record.dataset import read_dataset

        return read_dataset
    if name == "export":
        from edlc.record.export import export

        return export
    if name in ("load_scenario", "Scenario"):
        from edlc.sim import scenario

        return getattr(scenario, name)
    if name == "RunConfig":
        from edlc.experiment import RunConfig

        return RunConfig
    raise AttributeError(f"module 'edlc' has no attribute {name!r}")


def __getattr__(name: str) -> Any:
    """``edlc.__version__`` and the face's names, imported when first asked for.

    ``importlib.metadata`` costs 45-60 ms at start-up (it parses the package's metadata) and the
    face's names load numpy, pandas and the engine, which ``edlc --help`` does not need.
    """
    if name == "__version__":
        from edlc._version import version

        return version()
    value = _face(name)
    globals()[name] = value  # asked once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
