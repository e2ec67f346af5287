"""Same bytes on every CPU: portable math, and whole runs under restricted CPU dispatch.

numpy's float64 kernels (exp, log, arctan2, complex * and abs, ...) and glibc's libm differ in the
last bit between CPUs; the recorded and decision paths use :mod:`edlc.portable_math` instead. The
subprocess test re-runs small but rich runs with numpy's AVX-512 (and AVX2/FMA, and libm's FMA)
code paths switched off and asserts the MCAP bytes do not change.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from edlc import portable_math as pm
from edlc.testing.dispatch import variants

FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)


def ulps(a: float, b: float) -> float:
    if a == b:
        return 0.0
    return abs(a - b) / math.ulp(b)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-745.0, max_value=709.0))
def test_exp_is_accurate_and_scalar_equals_array(x):
    assert ulps(pm.exp(x), math.exp(x)) <= 2 or math.exp(x) < 1e-300
    assert pm.exp(x) == pm.exp_array(np.array([x]))[0]


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=5e-324, allow_infinity=False))
def test_log_is_accurate_and_scalar_equals_array(x):
    assert ulps(pm.log(x), math.log(x)) <= 4
    assert pm.log(x) == pm.log_array(np.array([x]))[0]


def test_special_values():
    assert pm.exp(-1000.0) == 0.0 and pm.exp(1000.0) == math.inf and math.isnan(pm.exp(math.nan))
    assert pm.log(0.0) == -math.inf and pm.log(math.inf) == math.inf and math.isnan(pm.log(-1.0))
    assert pm.power(0.0, 0.6) == 0.0 and pm.power(3.0, 0.0) == 1.0
    assert abs(pm.power(2.0, 0.6) - 2.0**0.6) <= 2 * math.ulp(2.0**0.6)
    assert list(pm.exp_array(np.array([-1000.0, 1000.0]))) == [0.0, math.inf]


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6))
def test_atan2_is_accurate_in_every_quadrant(y, x):
    got = pm.atan2_array(np.array([y]), np.array([x]))[0]
    assert abs(got - math.atan2(y, x)) <= 8 * math.ulp(max(abs(math.atan2(y, x)), 1e-300))


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e5, 1e5))
def test_sin_cos_are_accurate(x):
    s, c = pm.sin_cos_array(np.array([x]))
    assert abs(s[0] - math.sin(x)) <= 4e-16 and abs(c[0] - math.cos(x)) <= 4e-16


@settings(max_examples=200, deadline=None)
@given(
    FINITE.filter(lambda v: abs(v) < 1e150),
    FINITE.filter(lambda v: abs(v) < 1e150),
    FINITE.filter(lambda v: abs(v) < 1e150),
    FINITE.filter(lambda v: abs(v) < 1e150),
)
def test_complex_product_and_modulus_are_the_textbook_formulas(a, b, c, d):
    z, w = np.array([complex(a, b)]), np.array([complex(c, d)])
    p = pm.cmul(z, w)[0]
    assert p.real == a * c - b * d and p.imag == a * d + b * c
    assert pm.cabs(z)[0] == math.sqrt(a * a + b * b)


def test_standard_normal_has_the_right_moments():
    x = pm.standard_normal(np.random.default_rng(0), 200_000)
    assert abs(x.mean()) < 0.01 and abs(x.std() - 1) < 0.01
    assert abs(np.mean(np.abs(x) > 1.96) - 0.05) < 0.003


# -- whole runs under restricted dispatch ----------------------------------------------------------
CONFIGS = {
    "mix-noise-crossover": dict(
        teachers=["oracle", "dp-red", "braggart"],
        mix=True,
        overrides={
            "robots": 10,
            "nodes": 36,
            "episodes": 6,
            "ticks": 50,
            "seed": 11,
            "students.crossover": True,
            "channel.noise": 0.05,
            "students.report_all": True,
        },
    ),
    "damage-cost-noise": dict(
        teachers=["oracle", "dp-black"],
        overrides={
            "robots": 10,
            "nodes": 36,
            "episodes": 6,
            "ticks": 50,
            "seed": 12,
            "damage": [
                {"after_episode": 2, "p_delete": 0.4, "p_add": 0.1, "cost_noise": 0.5},
                {"after_episode": 4, "p_delete": 0.2, "p_add": 0.1, "cost_noise": 0.3},
            ],
        },
    ),
    "physics": dict(
        teachers=["dp"],
        overrides={
            "world": "physics",
            "robots": 10,
            "nodes": 30,
            "episodes": 3,
            "ticks": 40,
            "seed": 13,
        },
    ),
    "rl-q": dict(
        teachers=["dp"],
        overrides={
            "robots": 10,
            "nodes": 30,
            "episodes": 4,
            "ticks": 50,
            "seed": 14,
            "students.controller": "q",
        },
    ),
}

CHILD = """
import hashlib, io, json, sys
from edlc.experiment import RunConfig, run
from edlc.sim.scenario import load_scenario
from edlc.testing.dispatch import active_targets
configs = json.loads(sys.argv[1])
out = {"active": active_targets()}
for name, c in configs.items():
    buf = io.BytesIO()
    sc = load_scenario("small", c["overrides"])
    run(RunConfig(scenario=sc, teachers=tuple(c["teachers"]), mix=c.get("mix", False)), buf)
    out[name] = hashlib.sha256(buf.getvalue()).hexdigest()
print(json.dumps(out))
"""


def _digests(env: dict[str, str]) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(CONFIGS)],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def reference() -> dict:
    return _digests({})


VARIANTS = variants()


@pytest.mark.skipif(not VARIANTS, reason="this CPU has no AVX2/AVX-512 dispatch to switch off")
@pytest.mark.parametrize("variant", VARIANTS, ids=[v.name for v in VARIANTS])
def test_runs_are_the_same_bytes_with_cpu_dispatch_restricted(variant, reference):
    got = _digests(variant.env)
    assert not set(variant.disabled) & set(got.pop("active")), "the restriction did not apply"
    reference = {k: v for k, v in reference.items() if k != "active"}
    assert got == reference


def test_in_process_run_matches_a_fresh_process(reference):
    """The digests are a function of the config alone (not of import order or earlier runs)."""
    from edlc.experiment import RunConfig, run
    from edlc.sim.scenario import load_scenario

    c = CONFIGS["mix-noise-crossover"]
    buf = io.BytesIO()
    run(
        RunConfig(
            scenario=load_scenario("small", c["overrides"]), teachers=tuple(c["teachers"]), mix=True
        ),
        buf,
    )
    assert hashlib.sha256(buf.getvalue()).hexdigest() == reference["mix-noise-crossover"]
