"""The Python face (issue 29): ``import edlc`` names, lazily; ``docs/python.md`` runs as written."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import edlc

REPO = Path(__file__).resolve().parents[1]
FACE = [
    "RunConfig",
    "Scenario",
    "export",
    "fork",
    "load_scenario",
    "read_dataset",
    "read_run",
    "simulate",
]


def test_the_face_is_lazy_documented_and_listed():
    code = (
        "import sys, edlc; heavy = [m for m in ('numpy', 'pandas', 'edlc.experiment') "
        "if m in sys.modules]; print(heavy); edlc.simulate; print('numpy' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split("\n")
    assert out[0] == "[]" and out[1] == "True"  # nothing heavy until a name is used
    assert set(FACE) <= set(edlc.__all__) and set(FACE) <= set(dir(edlc))
    for name in FACE:
        value = getattr(edlc, name)
        assert value.__doc__ and ("Example" in value.__doc__ or name in ("Scenario", "RunConfig"))
    assert "import edlc" in edlc.__doc__


def test_docs_python_md_runs(tmp_path):
    text = (REPO / "docs" / "python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 4
    script = tmp_path / "walkthrough.py"
    script.write_text("\n".join(blocks))
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "runs/small-dp-s0.mcap" in done.stdout
    assert (tmp_path / "runs" / "cat-oracle.mcap").exists()


def test_readme_shows_the_face():
    assert 'edlc.simulate("small", episodes=2)' in (REPO / "README.md").read_text()
