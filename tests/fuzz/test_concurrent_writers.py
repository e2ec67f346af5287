"""Writers of one output path, as real ``edlc`` processes at once: they never collide.

The policy (``edlc.record.output``): a run holds its path's lock while it writes its own partial
file; a second run of the same ``-o`` is refused at once with one line naming the first one's
pid; the complete file is renamed into place in one step. So ``same.mcap`` is always either the
earlier complete file or a new complete one, never a mix and never a half run, whatever the
timing: killed writers included.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.experiment import RunConfig, run
from edlc.record import read_run
from edlc.record.output import OutputBusyError, OutputLock, partial_files
from edlc.sim.scenario import load_scenario

EDLC = Path(sys.executable).with_name("edlc")
BUSY = re.compile(
    r"error: another run is writing (?P<path>\S+) \(pid (?P<pid>\d+)\); use another -o "
    r"or wait for it to finish"
)


def simulate(out: Path, episodes: int, *, seed: int = 0) -> subprocess.Popen[str]:
    """``edlc simulate`` of the small preset into ``out``, started now."""
    args = ["simulate", "-s", "small", "--episodes", str(episodes), "--seed", str(seed)]
    return subprocess.Popen(
        [str(EDLC), *args, "-o", str(out), "-q"],
        cwd=out.parent,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for(check, seconds: float = 60.0) -> None:
    deadline = time.monotonic() + seconds
    while not check():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {seconds} s")
        time.sleep(0.02)


def finish(proc: subprocess.Popen[str]) -> tuple[int, str]:
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def complete_episodes(path: Path) -> int:
    rec = read_run(path)
    assert rec.complete, f"{path} is not a complete recording"
    return rec.episodes


def earlier_file(path: Path) -> bytes:
    """A complete earlier recording at ``path`` (made in this process: quicker)."""
    run(RunConfig(scenario=load_scenario("small", {"episodes": 1, "seed": 5})), path)
    return path.read_bytes()


def test_a_second_run_is_refused_and_a_killed_one_replaces_nothing(tmp_path) -> None:
    same = tmp_path / "same.mcap"
    good = earlier_file(same)
    writer = simulate(same, 100_000)  # runs until it is killed
    try:
        wait_for(lambda: len(partial_files(same)) == 1 or writer.poll() is not None)
        assert writer.poll() is None, finish(writer)
        code, err = finish(simulate(same, 2))
        assert code == 1
        (line,) = err.splitlines()
        match = BUSY.fullmatch(line)
        assert match, line
        assert match["path"] == str(same) and int(match["pid"]) == writer.pid
        (partial,) = partial_files(same)
        assert re.fullmatch(r"same\.mcap\.\d+-[0-9a-f]{4}\.partial", partial.name)
        wait_for(lambda: partial.stat().st_size > 2 * len(good))  # a few episodes flushed
    finally:
        writer.kill()
        writer.wait(timeout=30)
    assert same.read_bytes() == good  # a complete file is never replaced by an incomplete one
    assert partial_files(same) == [partial]
    assert same.with_name("same.mcap.lock").exists()  # left by the killed run, with its pid
    # `edlc recover` takes the partial file by its new name
    fixed = tmp_path / "fixed.mcap"
    result = CliRunner().invoke(app, ["recover", str(partial), "-o", str(fixed)])
    assert result.exit_code == 0, result.output
    assert complete_episodes(fixed) >= 2
    # the killed run's lock died with it: the next run of the path is not refused, and when it
    # is complete it replaces the earlier file and removes the killed run's partial
    assert finish(simulate(same, 2)) == (0, "")
    assert complete_episodes(same) == 2 and same.read_bytes() != good
    assert not partial_files(same) and not same.with_name("same.mcap.lock").exists()


def test_runs_started_together_leave_one_complete_file(tmp_path) -> None:
    same = tmp_path / "same.mcap"
    good = earlier_file(same)
    procs = [simulate(same, 3) for _ in range(2)]
    results = [finish(p) for p in procs]
    assert any(code == 0 for code, _ in results), results
    for proc, (code, err) in zip(procs, results, strict=True):
        if code == 0:
            assert err == ""
            continue
        (line,) = err.splitlines()  # refused, naming a run that was writing then
        match = BUSY.fullmatch(line)
        assert code == 1 and match, (code, err)
        assert int(match["pid"]) in {p.pid for p in procs if p is not proc}
    assert complete_episodes(same) == 3  # readable and whole: never interleaved bytes
    assert same.read_bytes() != good
    assert not partial_files(same) and not same.with_name("same.mcap.lock").exists()


def test_the_lock_refuses_a_second_holder_in_another_process(tmp_path) -> None:
    same = tmp_path / "same.mcap"
    with OutputLock(same) as lock:
        assert lock.held
        other = subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys; from edlc.record.output import OutputLock, OutputBusyError\n"
                "try:\n    OutputLock(sys.argv[1]).acquire()\n"
                "except OutputBusyError as e:\n    print(e)\n",
                str(same),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert other.stdout.strip() == (
            f"another run is writing {same} (pid {os.getpid()}); use another -o "
            "or wait for it to finish"
        )
        with pytest.raises(OutputBusyError):  # and a second holder in this process
            OutputLock(same).acquire()
    assert not same.with_name("same.mcap.lock").exists()
    with OutputLock(same) as again:  # free again
        assert again.held
