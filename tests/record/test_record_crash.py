"""Crash safety: a killed recording and truncated files read up to the last flush, never crash."""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from record_synth import write_run

from edlc.record import IncompleteRecordingWarning, NotMcapError, Recorder, read_run, recover
from edlc.record.scan import MAGIC

HERE = Path(__file__).parent


def _killed_run(path: Path, flushes: int = 3) -> list[int]:
    """Start a long recording in a child process, SIGKILL it after `flushes` flushes."""
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(HERE)!r})
        from pathlib import Path
        from record_synth import write_run
        write_run(Path({str(path)!r}), seed=7, episodes=100000, tick_delay=0.002,
                  on_flush=lambda tick: print(tick, flush=True))
    """)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    guard = threading.Timer(120, child.kill)  # never hang the suite if the child stalls
    guard.start()
    try:
        lines = [child.stdout.readline() for _ in range(flushes)]
    finally:
        guard.cancel()
    child.send_signal(signal.SIGKILL)
    rest, _ = child.communicate(timeout=30)
    assert child.returncode == -signal.SIGKILL
    return [int(x) for x in lines + rest.split() if x.strip()]


def test_sigkilled_recording_reads_and_recovers_up_to_the_last_flush(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    flushed = _killed_run(path)
    last = flushed[-1]
    with pytest.warns(IncompleteRecordingWarning):
        run = read_run(path)
    assert not run.complete
    assert any("incomplete" in w for w in run.warnings)
    write_run(tmp_path / "reference.mcap", seed=7, episodes=len(flushed) + 2)
    # Everything up to the last flush is there (maybe more, if the child flushed once more
    # before it died), and every row read equals what was written.
    assert run.last_tick is not None and run.last_tick >= last
    state = run.frame("/swarm/state")
    assert set(range(last + 1)) <= set(state.tick.unique())
    ref = read_run(tmp_path / "reference.mcap")
    upto = run.last_tick
    for topic in ("/swarm/state", "/rewards", "/episodes", "/swarm/poses"):
        got = run.frame(topic)
        want = ref.frame(topic)
        want = want[want.tick <= upto].reset_index(drop=True)
        assert got.reset_index(drop=True).equals(want), topic
    episodes = run.frame("/episodes")
    assert len(episodes[episodes.tick <= last]) == 2 * len(flushed)  # 2 teachers per episode
    # recover gives a complete file with the same content.
    fixed = tmp_path / "fixed.mcap"
    report = recover(path, fixed)
    assert report.messages == sum(i.count for i in run.topics.values())
    assert report.last_tick == run.last_tick and not report.input_complete
    again = read_run(fixed)
    assert again.complete and again.warnings == []
    assert again.frame("/swarm/state").equals(state)
    assert again.config == run.config and set(again.attachments) == set(run.attachments)
    assert again.metadata["edlc.recovered"]["messages"] == str(report.messages)


class FullFile(tuple):
    """(bytes, flush sizes by tick, messages by topic) with a short repr for hypothesis."""

    def __repr__(self) -> str:
        return f"FullFile({len(self[0])} bytes)"


@pytest.fixture(scope="module")
def full_file(tmp_path_factory: pytest.TempPathFactory) -> FullFile:
    path = tmp_path_factory.mktemp("cut") / "full.mcap"
    flush_sizes: dict[int, int] = {}
    write_run(
        path,
        seed=2,
        episodes=4,
        robots=3,
        on_flush=lambda tick: flush_sizes.__setitem__(tick, path.stat().st_size),
    )
    full = read_run(path)
    msgs = {t: full.messages(t) for t in full.topics}
    return FullFile((path.read_bytes(), flush_sizes, msgs))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fraction=st.floats(0.0, 1.0, exclude_max=True))
def test_truncated_file_never_crashes_and_keeps_every_flushed_tick(
    full_file: FullFile, fraction: float
) -> None:
    data, flush_sizes, full_msgs = full_file
    cut = int(len(data) * fraction)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "cut.mcap"
        p.write_bytes(data[:cut])
        if cut < len(MAGIC):  # nothing of a run survived: not an MCAP file, a clean error
            with pytest.raises(NotMcapError, match="too short"):
                read_run(p, warn=False)
            with pytest.raises(NotMcapError):
                recover(p, Path(d) / "fixed.mcap")
            assert not (Path(d) / "fixed.mcap").exists()
            return
        run = read_run(p, warn=False)
        assert not run.complete and run.warnings
        for topic in run.topics:
            run.frame(topic)  # decodes without error
            got = run.messages(topic)
            assert got == full_msgs[topic][: len(got)], topic  # an exact prefix
        flushed = [t for t, size in flush_sizes.items() if size <= cut]
        if flushed:
            assert run.last_tick is not None and run.last_tick >= max(flushed)
            ticks = set(run.frame("/swarm/state").tick)
            assert set(range(max(flushed) + 1)) <= ticks
        report = recover(p, Path(d) / "fixed.mcap")
        assert read_run(Path(d) / "fixed.mcap").complete
        assert report.messages == sum(i.count for i in run.topics.values())


def test_cut_inside_the_summary_loses_nothing(full_file: FullFile, tmp_path: Path) -> None:
    data, _, full_msgs = full_file
    p = tmp_path / "nosummary.mcap"
    p.write_bytes(data[:-40])
    run = read_run(p, warn=False)
    assert not run.complete and run.data_complete
    assert {t: len(run.messages(t)) for t in run.topics} == {
        t: len(m) for t, m in full_msgs.items()
    }
    assert "no message is missing" in run.warnings[-1]
    assert recover(p, tmp_path / "f.mcap").lost is False


def test_not_mcap_and_empty_files(tmp_path: Path) -> None:
    bad = tmp_path / "notes.txt"
    bad.write_text("hello, this is not MCAP\n")
    with pytest.raises(NotMcapError, match=r"notes\.txt is not an MCAP file"):
        read_run(bad)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(NotMcapError, match=r"empty\.mcap is not an MCAP file \(0 bytes"):
        read_run(empty, warn=False)
    just_magic = tmp_path / "magic.mcap"
    just_magic.write_bytes(MAGIC)  # killed right after opening: an (empty) incomplete run
    run = read_run(just_magic, warn=False)
    assert not run.complete and run.ticks == 0 and run.topics == {}


def test_flushes_make_data_readable_while_still_recording(tmp_path: Path) -> None:
    live = tmp_path / "live.mcap"
    rec = Recorder(live, dt_ns=10, flush_every_ticks=5, flush_on_episode=False)
    for t in range(12):
        rec.log(t, f"tick {t}")
    run = read_run(live, warn=False)  # the recorder is still open: no summary yet
    assert not run.complete and run.frame("/log")["tick"].tolist() == list(range(11))
    rec.close()
    assert read_run(live).frame("/log")["tick"].tolist() == list(range(12))

    by_episode = tmp_path / "episodes.mcap"
    z = np.zeros(2, dtype=np.int32)
    with Recorder(by_episode, dt_ns=10) as rec:  # default: flush when a new episode starts
        for t in range(7):
            rec.swarm_state(
                t, episode=t // 3, node=z, target=z, carrying=z, teacher=z, reward=z, activity=z
            )
        assert read_run(by_episode, warn=False).last_tick == 5
        rec.flush()
        assert read_run(by_episode, warn=False).last_tick == 6
