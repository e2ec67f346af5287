"""Built-in scenarios and the resolution of preset names and TOML files (with ``base``).

Presets (values of the original experiment, design §5; ``small`` is a quick test size):

* ``paper-static``: 200 nodes, 50 robots, 100 episodes x 250 ticks, no damage.
* ``paper-catastrophic``: after episode 25, delete each edge with p 0.5, add each absent pair with
  p 0.1, cost noise N(0, 0.5), reconnect.
* ``paper-gradual``: after every 10th episode, p_delete 0.15, p_add 0.025, noise N(0, 0.25),
  reconnect.
* ``small``: 30 nodes, 5 robots, 10 episodes x 50 ticks, no damage.
* ``large``: the scale benchmark: 10,000 robots on 10,000 nodes, 500 victim sites, 10 episodes x
  250 ticks, no damage. The paper's density per node instead of per pair (``graph.degree = 20``:
  200,000 directed edges, not ~10M; ``teacher_map.extra_degree = 9``: the paper's 5% phantom
  pairs at 200 nodes, ~9 per node).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from edlc.sim.scenario.model import Scenario, ScenarioError, check_depth

__all__ = ["MAX_BASE_CHAIN", "PRESETS", "preset", "preset_names", "resolve"]

MAX_BASE_CHAIN = 32
"""Most scenario files a ``base =`` chain may pass through."""

PRESETS: dict[str, dict[str, Any]] = {
    "paper-static": {
        "name": "paper-static",
        "description": "Static world of the paper (Fig. 5): 200 nodes, 50 robots.",
    },
    "paper-catastrophic": {
        "name": "paper-catastrophic",
        "description": "Catastrophic damage after episode 25 (Fig. 6).",
        "damage": [
            {
                "after_episode": 25,
                "p_delete": 0.5,
                "p_add": 0.1,
                "cost_noise": 0.5,
                "reconnect": True,
            },
        ],
    },
    "paper-gradual": {
        "name": "paper-gradual",
        "description": "Gradual damage after every 10th episode (Fig. 7).",
        "damage": [
            {"every": 10, "p_delete": 0.15, "p_add": 0.025, "cost_noise": 0.25, "reconnect": True},
        ],
    },
    "small": {
        "name": "small",
        "description": "A quick test size: 30 nodes, 5 robots, 10 episodes x 50 ticks.",
        "nodes": 30,
        "robots": 5,
        "episodes": 10,
        "ticks": 50,
    },
    "large": {
        "name": "large",
        "description": "Scale benchmark: 10,000 nodes at 20 edges per node, 10,000 robots.",
        "nodes": 10_000,
        "robots": 10_000,
        "episodes": 10,
        "ticks": 250,
        "graph": {"degree": 20.0, "sites": 500},
        "teacher_map": {"extra_degree": 9.0},
    },
    "huge": {
        "name": "huge",
        "description": "Scale benchmark: 100,000 nodes at 20 edges per node, 100,000 robots.",
        "nodes": 100_000,
        "robots": 100_000,
        "episodes": 10,
        "ticks": 250,
        "graph": {"degree": 20.0, "sites": 500},
        "teacher_map": {"extra_degree": 9.0},
    },
}
"""Raw preset data (defaults of :class:`~edlc.sim.scenario.model.Scenario` fill the rest)."""


def preset_names() -> list[str]:
    """Names of the built-in presets."""
    return list(PRESETS)


def preset(name: str) -> Scenario:
    """A built-in preset as a validated scenario.

    Raises:
        ScenarioError: If there is no preset of that name.
    """
    return Scenario.model_validate(_preset_data(name))


def _preset_data(name: str) -> dict[str, Any]:
    if name not in PRESETS:
        raise ScenarioError(
            f"unknown scenario {name!r} (presets: {', '.join(PRESETS)}; or give a .toml file)"
        )
    return Scenario.model_validate(PRESETS[name]).to_dict()


def _merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _read_file(path: Path, seen: tuple[Path, ...]) -> dict[str, Any]:
    import tomllib

    label = path.name
    if path in seen:
        raise ScenarioError(f"{label}: base chain loops back to {label}")
    if len(seen) >= MAX_BASE_CHAIN:
        raise ScenarioError(
            f"{seen[0].name}: base chain longer than {MAX_BASE_CHAIN} files (at {label})"
        )
    if path.exists() and not path.is_file():
        kind = "a directory" if path.is_dir() else "not a regular file"
        raise ScenarioError(f"{path}: {kind}, not a scenario file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{label}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{label}: invalid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise ScenarioError(f"{label}: invalid TOML: nested too deeply") from None
    check_depth(data, label)  # before the merge below (recursive) and the model
    if not data:
        raise ScenarioError(f'{label}: empty scenario file (give at least base = "small")')
    base = data.pop("base", None)
    if base is None:
        merged = data
    elif not isinstance(base, str):
        raise ScenarioError(f"{label}: base: must be a preset name or a file path")
    elif base in PRESETS:
        merged = _merge(_preset_data(base), data)
    else:
        base_path = (path.parent / base).resolve()
        merged = _merge(_read_file(base_path, (*seen, path)), data)
    if "name" not in data:
        merged["name"] = path.stem
    return merged


def resolve(name_or_path: str | Path) -> tuple[dict[str, Any], str]:
    """Raw (unvalidated) scenario data and a source label for a preset name or a file path.

    Raises:
        ScenarioError: Unknown preset, missing or invalid file, or a looping ``base`` chain.
    """
    text = str(name_or_path)
    if text in PRESETS:
        return _preset_data(text), text
    path = Path(text)
    if path.suffix != ".toml" and not path.exists():
        _preset_data(text)  # raises the unknown-scenario error
    return _read_file(path.resolve(), ()), path.name
