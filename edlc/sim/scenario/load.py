"""Loading scenarios: a preset name or a TOML file (with ``base``), then dotted overrides."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from edlc.sim.scenario.model import Scenario, apply_overrides, validate_data
from edlc.sim.scenario.presets import resolve

if TYPE_CHECKING:  # pragma: no cover - typing only
    from collections.abc import Mapping
    from pathlib import Path

__all__ = ["load_scenario"]


def load_scenario(
    name_or_path: str | Path,
    overrides: Mapping[str, Any] | None = None,
    labels: Mapping[str, str] | None = None,
) -> Scenario:
    """Load a preset by name or a TOML file, then apply dotted overrides.

    A file may say ``base = "<preset or relative path>"`` to start from another scenario; its
    other keys override the base (tables merge key by key, arrays replace). Without ``name`` a
    file's scenario is named after the file.

    Args:
        name_or_path: A preset name (see ``PRESETS``) or a path to a ``.toml`` file.
        overrides: Dotted keys to values, applied last (e.g. from CLI flags).
        labels: How messages name an override key (e.g. ``--set damage.0.after_episode=3``);
            default ``override``.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: Unknown preset, unreadable or invalid file, or an invalid value.

    Example:
        >>> import edlc
        >>> sc = edlc.load_scenario("paper-catastrophic", {"episodes": 30, "robots": 20})
        >>> sc.robots, sc.damage[0].after_episode
        (20, 25)
    """
    data, source = resolve(name_or_path)
    overrides = dict(overrides or {})
    apply_overrides(data, overrides, labels)
    named = {k: (labels or {}).get(k, "override") for k in overrides}
    return validate_data(data, source, named)
