"""world_registry: the rescue leaves by world name, for ``edlc xbt check --world graph``."""

from __future__ import annotations

from pathlib import Path

import pytest

from edlc.errors import EdlcError
from edlc.sim.worlds import world_registry
from edlc.xbt.check import check
from edlc.xbt.io import load

ROOT = Path(__file__).resolve().parents[2]
DATASETS = ROOT / "datasets" / "xbt"
BUNDLED = ROOT / "edlc" / "data" / "xbt"  # the only copy of the designs
RESCUE_NAMES = {
    ("condition", "at_home"),
    ("condition", "carrying"),
    ("condition", "victim_located"),
    ("action", "home_visit"),
    ("action", "drop_off"),
    ("action", "pick_up"),
    ("action", "target_home"),
    ("action", "target_victim"),
    ("action", "go_learn"),
    ("key", "node_target"),
    ("action", "go"),
    ("generator", "candidate_edges"),
    ("key", "current_node"),
}


def test_the_graph_world_registers_exactly_the_documented_names_in_both_forms() -> None:
    registry = world_registry("graph")
    assert {(s.kind, s.name) for s in registry.specs()} == RESCUE_NAMES
    assert all(s.doc and s.fn is not None and s.batched is not None for s in registry.specs())
    readme = (DATASETS / "README.md").read_text()
    for _, name in RESCUE_NAMES:
        assert f"| `{name}` |" in readme


@pytest.mark.parametrize("name", ["rescue.json", "rescue.toml", "rescue-q.json"])
def test_rescue_trees_check_clean_against_the_graph_world(name: str) -> None:
    assert (
        check(
            load((DATASETS if name.endswith(".toml") else BUNDLED) / name), world_registry("graph")
        )
        == []
    )


def test_unknown_world() -> None:
    with pytest.raises(EdlcError, match=r"unknown world 'moon' \(known: graph\)"):
        world_registry("moon")
