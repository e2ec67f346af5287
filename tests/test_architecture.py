"""The architecture holds: no hidden imports, one copy of the designs, codes tied to the format.

The layers and the "never" pairs themselves are import-linter contracts in ``pyproject.toml``
(``lint-imports``, run by ``.ci/run``; it sees function-local imports too). What no import
scanner sees is a module named in a string, so that is checked here.
"""

from __future__ import annotations

import re
from pathlib import Path

import edlc

PACKAGE = Path(edlc.__file__).parent
STRING_IMPORT = re.compile(r"""(import_module|__import__)\(\s*f?["']edlc[."']""")


def test_no_module_of_ours_is_imported_by_a_string():
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{n}"
        for path in PACKAGE.rglob("*.py")
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if STRING_IMPORT.search(line)
    ]
    assert found == []


def test_the_string_import_check_can_fail():
    assert STRING_IMPORT.search('mod = importlib.import_module("edlc.sim.rescue")')
    assert STRING_IMPORT.search("__import__('edlc.xbt')")


def test_no_top_level_experiment_modules_and_no_prefix_packages():
    top = {p.name for p in PACKAGE.glob("*.py")}
    assert not {n for n in top if n.startswith("experiment")}
    assert not list(PACKAGE.rglob("registry_*.py")) and not list(PACKAGE.rglob("sweep_*.py"))


def test_the_bundled_designs_exist_once():
    designs = sorted(p.name for p in PACKAGE.rglob("rescue*.json"))
    assert designs == ["rescue-q.json", "rescue.json"]
    repo = PACKAGE.parent / "datasets" / "xbt"
    if repo.exists():
        assert not list(repo.glob("rescue*.json")), "datasets/xbt must not copy the bundled designs"
