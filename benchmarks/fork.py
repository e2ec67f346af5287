"""Fork benchmark: fork a recorded paper run at its last episode, from a snapshot and from tick 0.

Records ``paper-static`` (100 episodes, 50 robots, the DP teacher; ``--episodes N`` to change),
then forks it at the first tick of the last episode with no change, twice:

* from the nearest snapshot (what ``edlc replay --fork-at`` does): the snapshot restored, the
  parent's messages before it copied, the rest re-simulated;
* from tick 0 (snapshots ignored): the whole prefix re-simulated.

Both forks must equal the parent message for message. Also timed: restoring the state at the fork
tick alone (snapshot load + the ticks after it, unrecorded) against re-simulating to it from tick 0
(unrecorded), and the snapshots' share of the file. The last line is JSON.

Usage: ``.venv/bin/python benchmarks/fork.py [--episodes N]``
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from edlc.experiment import RunConfig, run
from edlc.experiment import fork as fork_module
from edlc.experiment.fork import fork
from edlc.experiment.loop import Simulation
from edlc.experiment.snapshot import SNAPSHOT_PREFIX, restore
from edlc.experiment.verify import iter_messages
from edlc.record import read_run
from edlc.sim.scenario import load_scenario


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    return [(topic, t, data) for topic, _, t, data in iter_messages(path)]


def main(argv: list[str]) -> None:
    episodes = int(argv[argv.index("--episodes") + 1]) if "--episodes" in argv else 100
    sc = load_scenario("paper-static", {"episodes": episodes})
    config = RunConfig(scenario=sc)
    run(RunConfig(scenario=load_scenario("small", {"episodes": 1})), None)  # compile first
    with tempfile.TemporaryDirectory() as tmp:
        parent = Path(tmp) / "parent.mcap"
        started = time.perf_counter()
        run(config, parent)
        record_s = time.perf_counter() - started
        at = (episodes - 1) * sc.ticks  # the first tick of the last episode
        recorded = read_run(parent, topics=[], warn=False)
        snaps = {n: a for n, a in recorded.attachments.items() if n.startswith(SNAPSHOT_PREFIX)}
        size = parent.stat().st_size
        snap_bytes = sum(len(a.data) for a in snaps.values())

        started = time.perf_counter()
        fork(parent, at, Path(tmp) / "snap.mcap")
        fork_snapshot_s = time.perf_counter() - started

        real = fork_module._nearest_snapshot
        fork_module._nearest_snapshot = lambda *args: None
        try:
            started = time.perf_counter()
            fork(parent, at, Path(tmp) / "resim.mcap")
            fork_resim_s = time.perf_counter() - started
        finally:
            fork_module._nearest_snapshot = real
        reference = _messages(parent)
        same = (
            _messages(Path(tmp) / "snap.mcap") == reference == _messages(Path(tmp) / "resim.mcap")
        )

        # the state at the fork tick alone: restore + the ticks after the snapshot, unrecorded
        best = real(recorded, at, sc.ticks)
        assert best is not None
        started = time.perf_counter()
        sim = Simulation(config)
        start, _ = restore(sim, best[1])
        stop = dataclass_replace_episodes(config, (at // sc.ticks))
        sim.config = stop
        sim.play(None, None, start_episode=start)
        restore_s = time.perf_counter() - started
        started = time.perf_counter()
        Simulation(stop).play(None, None)
        resim_s = time.perf_counter() - started
    row = {
        "benchmark": "fork",
        "episodes": episodes,
        "fork_tick": at,
        "record_seconds": round(record_s, 2),
        "fork_from_snapshot_seconds": round(fork_snapshot_s, 2),
        "fork_from_tick0_seconds": round(fork_resim_s, 2),
        "fork_speedup": round(fork_resim_s / fork_snapshot_s, 1),
        "restore_state_seconds": round(restore_s, 3),
        "resimulate_state_seconds": round(resim_s, 2),
        "restore_speedup": round(resim_s / restore_s, 1),
        "snapshot_episode": best[0],
        "snapshots": len(snaps),
        "snapshot_bytes": snap_bytes,
        "file_bytes": size,
        "snapshot_share": round(snap_bytes / size, 4),
        "forks_equal_parent": same,
    }
    print(
        f"fork at tick {at}: from snapshot {fork_snapshot_s:.1f} s, from tick 0 "
        f"{fork_resim_s:.1f} s; state restore {restore_s:.2f} s vs re-simulation {resim_s:.1f} s; "
        f"{len(snaps)} snapshots = {snap_bytes / size:.1%} of the file"
    )
    print(json.dumps(row))


def dataclass_replace_episodes(config: RunConfig, episodes: int) -> RunConfig:
    """The config cut to ``episodes`` (to play exactly up to the fork tick)."""
    import dataclasses

    return dataclasses.replace(
        config, scenario=config.scenario.with_overrides({"episodes": episodes})
    )


if __name__ == "__main__":
    main(sys.argv[1:])
