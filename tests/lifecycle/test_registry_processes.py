"""Real processes: concurrent writers, and writers SIGKILLed in the middle of a write."""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time

import pytest
from lifecycle_helpers import dp_teacher, python

from edlc.lifecycle.registry import Registry
from edlc.lifecycle.registry.model import RegistryLockedError
from edlc.lifecycle.registry.store import PAUSE_ENV, TEMP_PREFIX


def _env(**extra: str) -> dict[str, str]:
    import os

    env = {k: v for k, v in os.environ.items() if k != PAUSE_ENV}
    env.update(extra)
    return env


WORKER = """
    import time
    from pathlib import Path
    from lifecycle_helpers import dp_teacher
    from edlc.lifecycle.registry import Registry
    reg = Registry({root!r}, created_by="worker-{w}")
    go = Path({go!r})
    while not go.exists():
        time.sleep(0.005)
    for k in range({k}):
        info = reg.register("dp", dp_teacher({w} * 100 + k), trainer={{"worker": {w}, "k": k}})
        reg.deploy("dp", info.version)
        reg.set_alias("dp", "candidate", "latest")
        if k % 2:
            reg.rollback("dp")
        print(info.version, flush=True)
"""


def check_consistent(reg: Registry) -> None:
    """Every file parses, aliases name existing versions, the stacks match the log."""
    numbers = reg.version_numbers("dp")
    assert numbers == list(range(1, len(numbers) + 1))
    for info in reg.versions("dp"):
        json.loads((info.path / "manifest.json").read_text())
        assert reg.load_teacher(info.spec).name
    for v in reg.aliases("dp").values():
        assert v in numbers
    tdir = reg.root / "teachers" / "dp"
    if (tdir / "aliases.json").exists():
        state = json.loads((tdir / "aliases.json").read_text())
        for stack in state["previous"].values():
            assert set(stack) <= set(numbers)
    if (tdir / "history.jsonl").exists():
        for line in (tdir / "history.jsonl").read_text().splitlines():
            json.loads(line)  # no torn or merged lines
    assert not [p for p in tdir.rglob(f"{TEMP_PREFIX}*")]


def test_concurrent_writers_get_distinct_versions_and_leave_a_consistent_registry(tmp_path):
    root, go = tmp_path / "reg", tmp_path / "go"
    n_workers, k = 3, 4
    children = [
        python(
            WORKER.format(root=str(root), go=str(go), w=w, k=k),
            env=_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for w in range(n_workers)
    ]
    time.sleep(0.5)  # let them all import and wait at the start line
    go.touch()
    got: list[int] = []
    for child in children:
        out, err = child.communicate(timeout=120)
        assert child.returncode == 0, err
        got += [int(x) for x in out.split()]
    assert sorted(got) == list(range(1, n_workers * k + 1))  # distinct numbers, none lost
    reg = Registry(root)
    check_consistent(reg)
    workers = {(i.trainer["worker"], i.trainer["k"]) for i in reg.versions("dp")}
    assert workers == {(w, j) for w in range(n_workers) for j in range(k)}
    log = reg.history("dp")
    # every move was logged once: per register a deploy and a candidate move, per odd k a rollback
    assert sum(m["action"] == "deploy" for m in log) == n_workers * k
    assert sum(m["action"] == "rollback" for m in log) == n_workers * (k // 2)
    # replaying the log gives the final aliases: no move was lost to a race
    final: dict[str, int] = {}
    for m in log:
        assert final.get(m["alias"]) == m["from"]
        final[m["alias"]] = m["to"]
    assert final == reg.aliases("dp")


def _paused_child(root, code: str, point: str):
    child = python(
        code, env=_env(**{PAUSE_ENV: f"{point}:60"}), stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    guard = threading.Timer(60, child.kill)
    guard.start()
    try:
        line = child.stderr.readline()
    finally:
        guard.cancel()
    assert line.strip() == f"edlc-registry-paused {point}", line
    return child


def _kill(child) -> None:
    child.send_signal(signal.SIGKILL)
    child.communicate(timeout=30)
    assert child.returncode == -signal.SIGKILL


BIG = """
    import numpy as np
    from edlc.teachers.artifacts import write_state
    from edlc.lifecycle.registry import Registry
    from lifecycle_helpers import dp_teacher
    state = dp_teacher(5).state_dict()
    state["ballast"] = np.arange(4_000_000, dtype=np.float64)  # a 32 MB artifact
    Registry({root!r}).register("dp", write_state(state))
"""


def test_killed_before_publishing_leaves_the_previous_state(tmp_path):
    root = tmp_path / "reg"
    reg = Registry(root)
    first = reg.register("dp", dp_teacher(0))
    reg.deploy("dp", 1)
    child = _paused_child(root, BIG.format(root=str(root)), "version-written")
    vdir = root / "teachers" / "dp" / "versions"
    temp = [p for p in vdir.iterdir() if p.name.startswith(TEMP_PREFIX)]
    assert len(temp) == 1 and (temp[0] / "manifest.json").exists()  # fully written, not visible
    assert reg.version_numbers("dp") == [1]
    # the paused writer holds the lock: other writers wait, then give up with a clear error
    with pytest.raises(RegistryLockedError, match="locked by another process"):
        Registry(root, lock_timeout=0.2).deploy("dp", 1)
    _kill(child)
    assert reg.version_numbers("dp") == [1]
    assert reg.get("dp", "latest") == first and reg.aliases("dp") == {"deployed": 1}
    assert reg.load_teacher("dp").plan().digest() == dp_teacher(0).plan().digest()
    nxt = reg.register("dp", dp_teacher(1))  # the lock was released by the kill
    assert nxt.version == 2
    assert not [p for p in vdir.iterdir() if p.name.startswith(TEMP_PREFIX)]
    check_consistent(reg)


def test_killed_while_moving_an_alias_keeps_the_old_target(tmp_path):
    root = tmp_path / "reg"
    reg = Registry(root)
    for s in range(2):
        reg.register("dp", dp_teacher(s))
    reg.deploy("dp", 1)
    code = f"""
        from edlc.lifecycle.registry import Registry
        Registry({str(root)!r}).deploy("dp", 2)
    """
    child = _paused_child(root, code, "aliases-written")
    _kill(child)
    assert reg.aliases("dp") == {"deployed": 1}
    assert [m["to"] for m in reg.history("dp")] == [1]
    assert reg.deploy("dp", 2).describe() == "deployed dp@2 (was dp@1)"
    assert reg.rollback("dp").version == 1
    check_consistent(reg)


@pytest.mark.parametrize("delay", [0.0, 0.02, 0.1])
def test_killed_at_any_moment_of_a_big_register_never_shows_half_a_version(tmp_path, delay):
    root = tmp_path / "reg"
    reg = Registry(root)
    reg.register("dp", dp_teacher(0))
    vdir = root / "teachers" / "dp" / "versions"
    child = python(
        BIG.format(root=str(root)), env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 60
    # wait until it writes (its temp directory appears), reading all the while
    while child.poll() is None and time.monotonic() < deadline:
        if any(p.name.startswith(TEMP_PREFIX) for p in vdir.iterdir()):
            break
        assert reg.version_numbers("dp") == [1]
    time.sleep(delay)
    child.kill()
    child.wait(timeout=30)
    numbers = reg.version_numbers("dp")
    assert numbers in ([1], [1, 2])  # all or nothing, wherever the kill landed
    for v in numbers:
        reg.read_artifact(reg.get("dp", v))  # complete and matching its digest
    reg.register("dp", dp_teacher(1))
    check_consistent(reg)
