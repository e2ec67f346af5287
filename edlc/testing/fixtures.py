"""Stored fixture runs: small recordings whose re-simulation must match them message for message.

A fixture folder (the repository's is ``datasets/fixtures/``; every function takes the folder, so
the kit works from any install) holds ``fixtures.toml``, which defines each fixture (scenario,
overrides, teachers); its recording is ``<name>.mcap`` with the ``edlc info --json`` summary beside
it (``<name>.info.json``).
Any change of behaviour (a world rule, a teacher, the XBT engine, the recorder) makes
:func:`check_fixture` report the fixture, topic and first differing tick; :func:`update_fixtures`
regenerates them on purpose and says what changed.
"""

from __future__ import annotations

import io
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from edlc.errors import EdlcError
from edlc.experiment import RunConfig, run
from edlc.experiment.verify import first_difference, verify_run
from edlc.sim.scenario import load_scenario

__all__ = [
    "FixtureSpec",
    "check_fixture",
    "load_specs",
    "record_fixture",
    "select_specs",
    "stable_summary",
    "update_fixtures",
]


@dataclass(frozen=True)
class FixtureSpec:
    """One fixture: the run to record."""

    name: str
    scenario: str
    teachers: tuple[str, ...]
    overrides: dict[str, Any]
    mix: bool = False
    trace_xbt: bool = False

    def config(self) -> RunConfig:
        """The :class:`~edlc.experiment.RunConfig` of this fixture."""
        sc = load_scenario(self.scenario, self.overrides)
        return RunConfig(
            scenario=sc, teachers=self.teachers, mix=self.mix, trace_xbt=self.trace_xbt
        )


def load_specs(folder: Path) -> list[FixtureSpec]:
    """The fixtures defined in ``folder/fixtures.toml``.

    Raises:
        EdlcError: The file is missing or not valid TOML.
    """
    path = folder / "fixtures.toml"
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise EdlcError(f"{path}: {exc}") from None
    except RecursionError:
        raise EdlcError(f"{path}: invalid TOML: nested too deeply") from None
    return [_spec(path, name, d) for name, d in data.items()]


def _spec(path: Path, name: str, d: Any) -> FixtureSpec:
    """One ``[name]`` table of ``fixtures.toml``, checked field by field."""
    where = f"{path}: [{name}]"
    if not isinstance(d, dict):
        raise EdlcError(f"{where}: must be a table")
    unknown = sorted(set(d) - {"scenario", "teachers", "overrides", "mix", "trace_xbt"})
    if unknown:
        raise EdlcError(f"{where}: unknown key {unknown[0]!r}")
    for key in ("scenario", "teachers"):
        if key not in d:
            raise EdlcError(f"{where}: {key} is required")
    teachers = d["teachers"]
    if not isinstance(d["scenario"], str):
        raise EdlcError(f"{where}: scenario must be a preset name or a file")
    if (
        not isinstance(teachers, list)
        or not teachers
        or not all(isinstance(t, str) for t in teachers)
    ):
        raise EdlcError(f"{where}: teachers must be a non-empty array of names")
    if not isinstance(d.get("overrides", {}), dict):
        raise EdlcError(f"{where}: overrides must be a table")
    for key in ("mix", "trace_xbt"):
        if not isinstance(d.get(key, False), bool):
            raise EdlcError(f"{where}: {key} must be true or false")
    return FixtureSpec(
        name=name,
        scenario=d["scenario"],
        teachers=tuple(teachers),
        overrides=dict(d.get("overrides", {})),
        mix=d.get("mix", False),
        trace_xbt=d.get("trace_xbt", False),
    )


def record_fixture(spec: FixtureSpec) -> bytes:
    """Record the fixture's run into memory."""
    buffer = io.BytesIO()
    run(spec.config(), buffer)
    return buffer.getvalue()


def check_fixture(spec: FixtureSpec, folder: Path) -> str | None:
    """Re-simulate a fixture from its stored recording; ``None`` if identical, else what differs.

    The stored file's own configuration is used (what ``edlc replay --verify`` does), and the
    result is compared message by message (metadata such as package versions may differ).
    """
    path = folder / f"{spec.name}.mcap"
    if not path.is_file():
        return f"fixture {spec.name}: {path} is missing (run `edlc fixtures update`)"
    result = verify_run(path)
    if result.ok:
        return None
    return f"fixture {spec.name}: {result.difference.describe()}"  # type: ignore[union-attr]


def select_specs(folder: Path, names: list[str] | None = None) -> list[FixtureSpec]:
    """The fixtures of ``folder`` named ``names`` (all when ``None``), in file order.

    Raises:
        EdlcError: A name that is no fixture of ``folder/fixtures.toml``.
    """
    specs = load_specs(folder)
    known = [spec.name for spec in specs]
    unknown = [name for name in names or () if name not in known]
    if unknown:
        raise EdlcError(
            f"no fixture {', '.join(map(repr, unknown))} in {folder / 'fixtures.toml'}"
            f" (known: {', '.join(known)})"
        )
    return [spec for spec in specs if not names or spec.name in names]


def update_fixtures(folder: Path, names: list[str] | None = None) -> list[str]:
    """Regenerate fixtures (all, or ``names``); return one line per fixture saying what changed."""
    from edlc.record.info import run_summary  # pandas: only when regenerating

    lines = []
    for spec in select_specs(folder, names):
        data = record_fixture(spec)
        path = folder / f"{spec.name}.mcap"
        if path.is_file():
            old = path.read_bytes()
            dt_ns = round(spec.config().scenario.dt * 1e9)
            diff, _, _ = first_difference(old, data, dt_ns)
            status = "unchanged" if diff is None else f"changed: {diff.describe()}"
        else:
            status = "new"
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_bytes(data)
        tmp.replace(path)
        summary = run_summary(path)
        info = path.with_suffix(".info.json")
        info.write_text(json.dumps(stable_summary(summary), indent=2, sort_keys=True) + "\n")
        lines.append(f"{spec.name}: {status} ({len(data):,} bytes)")
    return lines


def stable_summary(summary: Any) -> Any:
    """The parts of ``edlc info --json`` that do not depend on library versions or paths."""
    drop = {"file", "versions", "size", "size_bytes", "path", "bytes"}
    if isinstance(summary, dict):
        return {k: stable_summary(v) for k, v in summary.items() if k not in drop}
    if isinstance(summary, list):
        return [stable_summary(v) for v in summary]
    return summary
