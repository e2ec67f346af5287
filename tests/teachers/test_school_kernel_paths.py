"""The school kernels' paths the runs rarely take, against the rules written out in Python.

``note_reports`` with ``report_all`` (every sample to every teacher), samples that followed no
teacher and samples of robots that are not visiting; ``exp`` and ``log`` at the edges of their
domains; ``deliver`` for a student whose trust row is all zero. Run as Python by the kernels'
coverage run (``scripts/kernel-coverage``, ``EDLC_NO_JIT=1``) and compiled by the suite.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from test_school_kernels import _deliver_spec

from edlc import portable_math
from edlc.teachers import school_kernels as sk
from edlc.teachers.school import BASELINE_RATE, TRUST_RANGE


def _note_reports_spec(robots, s_robot, owner, teacher, plan, promises, used, promised, report_all):
    """The docstring of ``note_reports``, sample by sample: ``(reports, owned)``."""
    n_t = used.shape[1]
    reports = np.zeros((len(robots), n_t), np.int64)
    owned = [len(s_robot) if report_all else 0] * n_t
    visitor = {r: i for i, r in enumerate(robots)}
    for r, t in zip(s_robot, owner, strict=True):
        if t >= 0:  # the move followed teacher t: the student used t, with that plan's promises
            if not report_all:
                owned[t] += 1
            groups = [g for g in range(teacher.shape[1]) if teacher[r, g] == t]
            if groups:
                used[r, t] = True
                promised[r, t] = promises[plan[r, groups[0]]]
        if r in visitor:  # reported by a visitor: to t, or with report_all to every teacher
            if report_all:
                reports[visitor[r]] += 1
            elif t >= 0:
                reports[visitor[r], t] += 1
    return reports, np.asarray(owned, np.int64)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 6), st.booleans())
def test_note_reports_follows_its_rule(seed: int, n_t: int, n: int, report_all: bool) -> None:
    rng = np.random.default_rng(seed)
    slots = 5
    teacher = rng.integers(-1, n_t, (n, 2)).astype(np.int32)
    plan = np.where(teacher >= 0, rng.integers(0, slots, (n, 2)), -1).astype(np.int32)
    promises = rng.uniform(-10.0, 10000.0, (slots, 2))
    robots = np.sort(rng.choice(n, rng.integers(1, n + 1), replace=False)).astype(np.int64)
    k = int(rng.integers(0, 12))
    s_robot = rng.integers(0, n, k).astype(np.int32)  # (also robots that are not visiting)
    owner = rng.integers(-1, n_t, k).astype(np.int32)  # -1: the move followed no teacher
    used = rng.random((n, n_t)) < 0.3
    promised = rng.uniform(0.0, 5.0, (n, n_t, 2))
    want_used, want_promised = used.copy(), promised.copy()
    want_reports, want_owned = _note_reports_spec(
        robots.tolist(), s_robot.tolist(), owner.tolist(), teacher, plan, promises,
        want_used, want_promised, report_all,
    )  # fmt: skip
    where = np.full(n, -1, np.int64)
    reports = np.zeros((robots.size, n_t), np.int64)
    owned = np.full(n_t, 99, np.int64)  # (overwritten)
    trust = sk.Trust(
        np.ones((n, n_t)), np.full(n, np.nan), used, promised, np.zeros(n, np.int64),
        *TRUST_RANGE, BASELINE_RATE,
    )  # fmt: skip
    follows = sk.Follows(teacher, plan, np.full_like(plan, -1))
    sk.note_reports(
        robots, s_robot, owner, follows, promises, trust, report_all,
        sk.Reports(where, reports, owned),
    )  # fmt: skip
    np.testing.assert_array_equal(reports, want_reports)
    np.testing.assert_array_equal(owned, want_owned)
    np.testing.assert_array_equal(used, want_used)
    np.testing.assert_array_equal(promised, want_promised)
    assert (where == -1).all()  # the scratch is left as it came


EDGES = [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 5e-324, 709.8, 709.79, -745.2, -745.1]


def _same_float(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (
        a == b and math.copysign(1, a) == math.copysign(1, b)
    )


def test_compiled_exp_and_log_have_portable_maths_bits_at_the_edges() -> None:
    for x in EDGES:
        assert _same_float(sk.exp(x), portable_math.exp(x)), ("exp", x)
        assert _same_float(sk.log(x), portable_math.log(x)), ("log", x)
    assert math.isnan(sk.exp(math.nan)) and sk.exp(math.inf) == math.inf and sk.exp(-1e4) == 0.0
    assert sk.log(0.0) == -math.inf and math.isnan(sk.log(-1.0)) and math.isnan(sk.log(math.nan))


def test_deliver_leaves_an_all_zero_trust_row_as_it_is() -> None:
    # No teacher followed and no trust at all: nothing to judge, nothing to normalise by (the row's
    # maximum is 0); the tallies are reset as for any delivery.
    n, n_t = 3, 2
    state = {
        "delivered": np.array([10.0, 20.0, 30.0]),
        "damage": np.array([1.0, 2.0, 3.0]),
        "last": np.array([0, 5, 7]),
        "trust": np.array([[0.0, 0.0], [0.5, 1.0], [0.0, 0.0]]),
        "baseline": np.array([np.nan, 0.1, 0.2]),
        "used": np.array([[False, False], [True, False], [False, False]]),
        "promised": np.ones((n, n_t, 2)),
    }
    robots = np.array([0, 1, 2], np.int64)
    spec = {k: v.copy() for k, v in state.items()}
    columns = ("delivered", "damage", "last", "trust", "baseline", "used", "promised")
    want = _deliver_spec(robots.tolist(), *(spec[k] for k in columns[:2]), 60,
                         *(spec[k] for k in columns[2:]))  # fmt: skip
    obs = (np.zeros(n * n_t, np.int64), np.zeros(n * n_t, np.int64), np.zeros(n * n_t),
           np.zeros(n * n_t, np.int64))  # fmt: skip
    trust = sk.Trust(
        state["trust"], state["baseline"], state["used"], state["promised"], state["last"],
        *TRUST_RANGE, BASELINE_RATE,
    )  # fmt: skip
    got = sk.deliver(robots, state["delivered"], state["damage"], 60, trust, sk.Observations(*obs))
    assert list(zip(*(o[:got].tolist() for o in obs), strict=True)) == want == [(1, 0, 2.0, 55)]
    for key, value in state.items():
        np.testing.assert_array_equal(value, spec[key], err_msg=key)
    assert not state["trust"][[0, 2]].any()  # left at zero (not divided by a zero maximum)
    assert not state["delivered"].any() and not state["damage"].any()
