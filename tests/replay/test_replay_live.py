"""``edlc simulate --rerun``: the run streamed to Rerun while it runs equals the ``--rrd`` export.

Headless: the live stream goes to an ``.rrd`` sink (``--rerun-save``), fed by the same code path as
``--rerun`` (spawn) and ``--rerun-connect``. Both files are compacted with the bundled ``rerun``
CLI and printed row by row; the recordings must be the same rows (ids aside), and the blueprints
the same views.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app

runner = CliRunner()
RERUN = Path(sys.executable).parent / "rerun"


def _content(rrd: Path, tmp: Path) -> tuple[str, list[str]]:
    """(the recording's rows, the blueprint's view names) of an .rrd, ids and times removed."""
    compact = tmp / f"{rrd.stem}-compact.rrd"
    subprocess.run(
        [str(RERUN), "rrd", "optimize", str(rrd), "-o", str(compact), "--max-rows", "1000000",
         "--max-size", "1GiB"],
        check=True, capture_output=True,
    )  # fmt: skip
    text = subprocess.run(
        [str(RERUN), "rrd", "print", "-vvv", str(compact)],
        check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    stores = text.split("StoreInfo {")[1:]
    recording = [s for s in stores if "Recording," in s.split("\n", 4)[2]]
    blueprint = [s for s in stores if "Blueprint," in s.split("\n", 4)[2]]
    assert len(recording) == 1 and len(blueprint) == 1
    rows = re.sub(r"\b(row|chunk|rec)_[0-9A-Fa-f]+", "", recording[0])
    # the views: class and display name of each ViewBlueprint row
    views = sorted(
        re.findall(r"┆ \[(2D|TimeSeries|TextLog|Graph)\]\s*┆ \[([^\]]*)\]", blueprint[0])
    )
    return rows, views


@pytest.mark.parametrize("args", [["-s", "small", "--episodes", "3"],
                                  ["-s", "paper-catastrophic", "--episodes", "3", "--robots", "4",
                                   "--nodes", "30", "--ticks", "25", "-t", "oracle,dp",
                                   "--set", "damage.0.after_episode=1"],
                                  ["-s", "small", "--episodes", "2", "--robots", "4", "--ticks",
                                   "15", "--engine", "batched", "--trace-xbt"]])  # fmt: skip
def test_the_live_stream_equals_the_export(tmp_path: Path, args: list[str]) -> None:
    run, live, export = tmp_path / "run.mcap", tmp_path / "live.rrd", tmp_path / "export.rrd"
    r = runner.invoke(app, ["simulate", *args, "-q", "-o", str(run), "--rerun-save", str(live)])
    assert r.exit_code == 0, r.output
    assert run.is_file() and live.is_file()  # the MCAP file is written as usual
    r = runner.invoke(app, ["replay", str(run), "--rrd", str(export)])
    assert r.exit_code == 0, r.output
    live_rows, live_views = _content(live, tmp_path)
    export_rows, export_views = _content(export, tmp_path)
    assert live_rows == export_rows
    assert live_views == export_views and len(live_views) >= 3  # the world view, plots, logs
    assert ("Graph", "XBT design (xbt/tree)") in live_views  # the tree panel
    assert "/xbt/tree/swarm0" in live_rows


def test_spawning_a_viewer_without_a_display_is_one_line(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    r = runner.invoke(app, ["simulate", "-s", "small", "-q", "-o", str(tmp_path / "x.mcap"),
                            "--rerun"])  # fmt: skip
    assert r.exit_code == 1
    assert r.stderr.splitlines() == [
        "error: cannot start the Rerun viewer: no display (DISPLAY is not set); use "
        "--rerun-connect URL or, after the run, edlc replay RUN --rrd OUT.rrd"
    ]
    assert not (tmp_path / "x.mcap").exists()  # refused before the run
