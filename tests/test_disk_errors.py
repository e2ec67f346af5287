"""A full disk, a read-only folder, permission denied: one line naming the file and what was kept.

The disks are real: a small tmpfs (``mount`` needs root; the tests are skipped with the reason
otherwise), remounted read-only for the read-only cases, and a folder of mode 555 for permission
denied (as root, in a process whose capabilities no longer override file permissions).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.experiment import RunConfig, run
from edlc.record import IncompleteRecordingWarning, read_run
from edlc.record.output import OutputError, partial_files
from edlc.sim.scenario import load_scenario

EDLC = Path(sys.executable).with_name("edlc")
runner = CliRunner()
FULL = re.compile(
    r"error: (?P<final>\S+): no space left on device; the recording up to episode (?P<n>\d+) is "
    r"in (?P<partial>\S+\.partial); recover it with: edlc recover (?P=partial) -o (?P<to>\S+)"
)


@pytest.fixture
def mount_disk(tmp_path: Path) -> Iterator[Callable[..., Path]]:
    """``mount_disk(size)``: a new tmpfs of ``size`` bytes; unmounted after the test."""
    mounted: list[Path] = []

    def mount(size: int) -> Path:
        disk = tmp_path / f"disk{len(mounted)}"
        disk.mkdir()
        try:
            done = subprocess.run(
                ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(disk)],
                capture_output=True,
                text=True,
            )
        except FileNotFoundError:
            pytest.skip("no mount command here: cannot make a small disk")
        if done.returncode != 0:
            why = " ".join(done.stderr.split()) or f"exit {done.returncode}"
            pytest.skip(f"cannot mount a small tmpfs here (needs root): {why}")
        mounted.append(disk)
        return disk

    yield mount
    for disk in mounted:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def read_only(disk: Path) -> None:
    done = subprocess.run(["mount", "-o", "remount,ro", str(disk)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot remount {disk} read-only: {' '.join(done.stderr.split())}")


def fill(disk: Path, leave: int) -> None:
    """Fill ``disk`` up to ``leave`` free bytes."""
    free = shutil.disk_usage(disk).free
    with open(disk / "filler", "wb") as f:
        f.write(b"\0" * max(free - leave, 0))


def one_line(result) -> str:
    assert result.exit_code == 1, result.output
    (line,) = result.stderr.splitlines()
    return line


def simulate(*args: str):
    return runner.invoke(app, ["simulate", "-s", "small", "-q", *args])


def read_partial(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteRecordingWarning)
        return read_run(path)


def test_a_full_disk_is_one_line_and_the_episodes_written_are_recoverable(
    mount_disk, tmp_path
) -> None:
    disk = mount_disk(300_000)
    final = disk / "full.mcap"
    done = subprocess.run(
        [str(EDLC), "simulate", "-s", "small", "--episodes", "40", "-o", str(final), "-q"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 1, done.stderr
    (line,) = done.stderr.splitlines()
    match = FULL.fullmatch(line)
    assert match, line
    assert match["final"] == str(final) and match["to"] == str(final)
    saved = int(match["n"])
    assert 1 <= saved < 40
    partial = Path(match["partial"])
    assert partial_files(final) == [partial] and not final.exists()
    assert not final.with_name("full.mcap.lock").exists()
    kept = read_partial(partial)  # readable as it is
    assert set(range(1, saved + 1)) <= set(kept.frame("/episodes")["episode"])
    fixed = tmp_path / "fixed.mcap"  # on a disk with room
    result = runner.invoke(app, ["recover", str(partial), "-o", str(fixed)])
    assert result.exit_code == 0, result.output
    rec = read_run(fixed)
    assert rec.complete and rec.episodes >= saved
    # the same episodes as a run that had the room
    full = run(RunConfig(scenario=load_scenario("small", {"episodes": saved})), tmp_path / "r.mcap")
    rewards = rec.frame("/episodes").set_index("episode")["reward"]
    assert [rewards[e] for e in range(1, saved + 1)] == pytest.approx(full.rewards("dp"))


def test_a_full_disk_keeps_the_earlier_file(mount_disk) -> None:
    disk = mount_disk(300_000)
    final = disk / "x.mcap"
    assert simulate("--episodes", "1", "-o", str(final)).exit_code == 0
    good = final.read_bytes()
    match = FULL.fullmatch(one_line(simulate("--episodes", "40", "-o", str(final))))
    assert match, match
    assert final.read_bytes() == good
    assert match["to"] == str(disk / "x-recovered.mcap")  # not over the earlier good file


def test_a_disk_without_room_for_one_episode_keeps_nothing(mount_disk) -> None:
    disk = mount_disk(200_000)
    final = disk / "x.mcap"
    (disk / "x.mcap").write_bytes(b"an earlier file")
    fill(disk, 4096)
    line = one_line(simulate("--episodes", "3", "-o", str(final)))
    assert line == (
        f"error: {final}: no space left on device; no episode was complete: nothing was kept "
        f"({final} is as it was)"
    )
    assert final.read_bytes() == b"an earlier file"
    assert not partial_files(final) and not final.with_name("x.mcap.lock").exists()


def test_recover_and_report_on_a_full_disk_leave_the_earlier_files(mount_disk, tmp_path) -> None:
    source = tmp_path / "run.mcap"
    run(RunConfig(scenario=load_scenario("small", {"episodes": 2})), source)
    disk = mount_disk(400_000)
    out = disk / "fixed.mcap"
    out.write_bytes(b"an earlier file")
    report = disk / "report"
    report.mkdir()
    (report / "index.html").write_text("an earlier report")
    fill(disk, 8192)
    line = one_line(runner.invoke(app, ["recover", str(source), "-o", str(out), "--force"]))
    assert line == (
        f"error: {out}: no space left on device; nothing was written ({out} is as it was)"
    )
    assert out.read_bytes() == b"an earlier file"
    line = one_line(runner.invoke(app, ["report", str(source), "--out", str(report)]))
    assert re.fullmatch(
        rf"error: {re.escape(str(report))}/\S+: no space left on device; "
        r"the report is not complete \(its index.html was not written\)",
        line,
    ), line
    assert (report / "index.html").read_text() == "an earlier report"
    assert not [p for p in disk.rglob("*") if p.name.endswith(".tmp")]  # no temp files left


def test_a_read_only_folder_is_one_line_and_nothing_is_touched(mount_disk, tmp_path) -> None:
    source = tmp_path / "run.mcap"
    run(RunConfig(scenario=load_scenario("small", {"episodes": 1})), source)
    disk = mount_disk(400_000)
    (disk / "x.mcap").write_bytes(b"an earlier file")
    read_only(disk)
    final = disk / "x.mcap"
    line = one_line(simulate("--episodes", "1", "-o", str(final)))
    assert line == (
        f"error: {final}: cannot write in {disk}: read-only file system; nothing was written "
        f"({final} is as it was)"
    )
    line = one_line(simulate("--episodes", "1", "-o", str(disk / "new" / "y.mcap")))
    assert line == (
        f"error: {disk / 'new' / 'y.mcap'}: cannot write in {disk / 'new'}: read-only file "
        "system; nothing was written"
    )
    line = one_line(runner.invoke(app, ["recover", str(source), "-o", str(disk / "z.mcap")]))
    assert line == (
        f"error: {disk / 'z.mcap'}: cannot write in {disk}: read-only file system; "
        "nothing was written"
    )
    line = one_line(runner.invoke(app, ["report", str(source), "--out", str(disk / "report")]))
    assert "read-only file system" in line and str(disk / "report") in line
    assert final.read_bytes() == b"an earlier file"
    assert sorted(p.name for p in disk.iterdir()) == ["x.mcap"]


def test_the_run_api_raises_the_one_line_error(mount_disk) -> None:
    disk = mount_disk(200_000)
    read_only(disk)
    with pytest.raises(OutputError, match="read-only file system; nothing was written"):
        run(RunConfig(scenario=load_scenario("small", {"episodes": 1})), disk / "x.mcap")


def test_permission_denied_is_one_line(tmp_path) -> None:
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o555)
    command = [str(EDLC), "simulate", "-s", "small", "--episodes", "1", "-q"]
    command += ["-o", str(folder / "x.mcap")]
    if os.geteuid() == 0:  # root writes anywhere: drop the capabilities that allow it
        setpriv = shutil.which("setpriv")
        if setpriv is None:
            pytest.skip("running as root without setpriv: permissions cannot be tested")
        command = [setpriv, "--bounding-set=-dac_override,-dac_read_search", *command]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    finally:
        folder.chmod(0o755)
    if done.returncode == 0:
        pytest.skip("this process may write into a folder of mode 555: cannot test it here")
    assert done.returncode == 1, done.stderr
    assert done.stderr.splitlines() == [
        f"error: {folder / 'x.mcap'}: cannot write in {folder}: permission denied; "
        "nothing was written"
    ]
    assert list(folder.iterdir()) == []
