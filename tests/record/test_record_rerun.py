"""The bundled ``rerun`` CLI converts a recording; the robot poses become a Points3D entity."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from record_synth import write_run

RERUN = Path(sys.executable).parent / "rerun"


def _rerun(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(RERUN), *args], capture_output=True, text=True, timeout=120, check=False
    )


def test_rerun_converts_the_recording_with_robot_poses(tmp_path: Path) -> None:
    assert RERUN.exists(), f"rerun CLI not found at {RERUN} (rerun-sdk is a dependency)"
    mcap, rrd = tmp_path / "run.mcap", tmp_path / "run.rrd"
    write_run(mcap, seed=9)
    conv = _rerun(
        "mcap",
        "convert",
        str(mcap),
        "-o",
        str(rrd),
        "--timeline-type",
        "duration",
        "--application-id",
        "edlc",
    )
    assert conv.returncode == 0, conv.stderr
    assert not re.search(r"\b(ERROR|WARN)\b", conv.stderr), conv.stderr
    assert _rerun("rrd", "verify", str(rrd)).returncode == 0
    printed = _rerun("rrd", "print", str(rrd))
    assert printed.returncode == 0, printed.stderr
    rows = {}
    for line in printed.stdout.splitlines():
        m = re.search(r"with (\d+) rows .* - (/\S+) - data columns: \[(.*)\]", line)
        if m:
            rows.setdefault((m.group(2), "Points3D:positions" in m.group(3)), []).append(
                int(m.group(1))
            )
    # One Points3D row per tick on each poses entity (18 ticks, two swarms).
    assert sum(rows[("/swarm/poses", True)]) == 18
    assert sum(rows[("/swarm/1/poses", True)]) == 18
    # The log became a TextLog; own schemas are carried as reflected protobuf structs.
    assert "TextLog:text" in printed.stdout and "edlc.SwarmState:message" in printed.stdout
