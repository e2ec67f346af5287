"""The batched kernels of the decorators.

negate, suppress_failure, when, until, repeat, retry and timeout; each mirrors the reference
closure of the same node, agent by agent.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from edlc.xbt.batched.base import FAILED, I64, INACTIVE, RUNNING, SUCCEEDED, Builder, Kernel
from edlc.xbt.batched.leaves import condition_caller
from edlc.xbt.nodes import Repeat, Retry, Timeout

__all__ = ["negate", "repeat", "retry", "suppress_failure", "timeout", "until", "when"]


def _child(b: Builder, i: int, depth: int) -> tuple[int, Kernel]:
    c = b.indexed.children[i][0]
    return c, b.build(c, depth)


def _mapped(b: Builder, i: int, depth: int, lut: list[int]) -> Kernel:
    _, child = _child(b, i, depth)
    table = np.array(lut, np.int8)  # new status by old status value

    def mapped(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cs, cr = child(ctx, agents)
        return table[cs], cr

    return mapped


def negate(b: Builder, i: int, depth: int) -> Kernel:
    """negate: SUCCEEDED <-> FAILED."""
    return _mapped(b, i, depth, [INACTIVE, FAILED, SUCCEEDED, RUNNING])


def suppress_failure(b: Builder, i: int, depth: int) -> Kernel:
    """suppress_failure: FAILED -> SUCCEEDED."""
    return _mapped(b, i, depth, [INACTIVE, SUCCEEDED, SUCCEEDED, RUNNING])


def when(b: Builder, i: int, depth: int) -> Kernel:
    """when: tick the child where the guard holds; elsewhere FAILED and halt a RUNNING child."""
    c, child = _child(b, i, depth)
    guard = condition_caller(b.leaves[i]["condition"], b.indexed.ids[i], False, b.validate)
    bank = b.bank(depth)
    running = bank.array(i, bool, False)  # the child was RUNNING after the last tick
    halt = bank.halter(c, b.indexed.end[c])
    st_buf, rw_buf = b.buffers()

    def run(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ok = guard(ctx, agents)
        k = len(agents)
        n_ok = np.count_nonzero(ok)
        if n_ok == k:
            cs, cr = child(ctx, agents)
            running[agents] = cs == RUNNING
            return cs, cr
        was = running[agents]
        if was.any():  # the guard turned false under a RUNNING child: halt it
            was &= ~ok
            if was.any():
                stopped = agents[was.nonzero()[0]]
                halt(stopped)
                running[stopped] = False
        st, rw = st_buf[:k], rw_buf[:k]
        st.fill(FAILED)
        rw.fill(0.0)
        if n_ok:
            on = ok.nonzero()[0]
            sub = agents[on]
            cs, cr = child(ctx, sub)
            st[on], rw[on] = cs, cr
            running[sub] = cs == RUNNING
        return st, rw

    return run


def until(b: Builder, i: int, depth: int) -> Kernel:
    """until: after a success, SUCCEEDED if the condition holds, else RUNNING (restart)."""
    _, child = _child(b, i, depth)
    cond = condition_caller(b.leaves[i]["condition"], b.indexed.ids[i], False, b.validate)
    st_buf, _ = b.buffers()

    def run(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cs, cr = child(ctx, agents)
        won = (cs == SUCCEEDED).nonzero()[0]
        if not len(won):
            return cs, cr
        st = st_buf[: len(agents)]
        st[:] = cs
        st[won[~cond(ctx, agents[won])]] = RUNNING
        return st, cr

    return run


def repeat(b: Builder, i: int, depth: int) -> Kernel:
    """repeat: RUNNING after each success but the ``times``-th; FAILED on failure."""
    return _counted(b, i, depth, counts=SUCCEEDED)


def retry(b: Builder, i: int, depth: int) -> Kernel:
    """retry: RUNNING after each failure but the ``times``-th; SUCCEEDED on success."""
    return _counted(b, i, depth, counts=FAILED)


def _counted(b: Builder, i: int, depth: int, counts: int) -> Kernel:
    _, child = _child(b, i, depth)
    node = b.indexed.nodes[i]
    assert isinstance(node, Repeat | Retry)
    times = node.times
    done = b.bank(depth).array(i, I64, 0)
    other = FAILED if counts == SUCCEEDED else SUCCEEDED
    st_buf, _ = b.buffers()

    def run(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cs, cr = child(ctx, agents)
        hit = (cs == counts).nonzero()[0]
        ended = cs == other
        st = cs
        if len(hit):
            ha = agents[hit]
            n_done = done[ha] + 1
            again = n_done < times
            done[ha] = np.where(again, n_done, 0)
            if again.any():
                st = st_buf[: len(agents)]
                st[:] = cs
                st[hit[again]] = RUNNING
        if ended.any():
            done[agents[ended]] = 0
        return st, cr

    return run


def timeout(b: Builder, i: int, depth: int) -> Kernel:
    """timeout: FAILED and the child halted when still RUNNING after ``ticks`` ticks of a run."""
    c, child = _child(b, i, depth)
    node = b.indexed.nodes[i]
    assert isinstance(node, Timeout)
    limit = node.ticks
    bank = b.bank(depth)
    ticks = bank.array(i, I64, 0)
    halt = bank.halter(c, b.indexed.end[c])
    st_buf, _ = b.buffers()

    def run(ctx: Any, agents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n_ticks = ticks[agents] + 1
        cs, cr = child(ctx, agents)
        going = cs == RUNNING
        fire = going & (n_ticks >= limit)
        ticks[agents] = np.where(going & ~fire, n_ticks, 0)
        if not fire.any():
            return cs, cr
        halt(agents[fire])
        st = st_buf[: len(agents)]
        st[:] = cs
        st[fire] = FAILED
        return st, cr

    return run
