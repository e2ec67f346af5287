"""Headless screenshots of the Rerun viewer for the tests: skipped where no GPU adapter runs."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app

_ICD_FOLDERS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d")


def skip_without_vulkan() -> None:
    """Skip the test on Linux without a Vulkan driver (the viewer renders with wgpu)."""
    if sys.platform.startswith("linux") and not any(
        p for d in _ICD_FOLDERS for p in Path(d).glob("*.json")
    ):
        pytest.skip("no Vulkan driver (e.g. apt-get install mesa-vulkan-drivers)")


def screenshot(run: Path, png: Path, *args: str) -> None:
    """``edlc replay RUN --screenshot PNG [args]``; skipped when the viewer finds no adapter."""
    skip_without_vulkan()
    r = CliRunner().invoke(app, ["replay", str(run), "--screenshot", str(png), *args])
    if r.exit_code != 0 and re.search(r"adapter|vulkan|wgpu", r.stderr, re.IGNORECASE):
        pytest.skip(f"no graphics adapter for the headless viewer: {r.stderr.strip()}")
    assert r.exit_code == 0, r.output
