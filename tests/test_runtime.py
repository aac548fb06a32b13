"""Tests of xv15gym.runtime: JAX's CPU runtime placed on one core for single-aircraft shells.

Each case runs in a fresh Python process: the runtime's placement is fixed when JAX creates its
backends, which this test process did long ago."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity"), reason="CPU affinity is a Linux facility"
)

_PROBE = """
import json, os, warnings
from xv15gym.runtime import one_core_runtime, runtime_threads_on
before = sorted(os.sched_getaffinity(0))
cpu = one_core_runtime({arg})
import jax, jax.numpy as jnp
y = jax.jit(lambda v: jnp.sin(v) * 2.0)(jnp.arange(4.0))
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    again = one_core_runtime()
pinned = [c for c in before if runtime_threads_on(c)]
print(json.dumps({{
    "cpu": cpu, "on_one_core": None if cpu is None else runtime_threads_on(cpu), "pinned": pinned,
    "before": before, "after": sorted(os.sched_getaffinity(0)), "y": float(y[1]),
    "again": again, "warned": [str(x.message) for x in w],
}}))
"""


def _probe(arg: str = "", **env) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE.format(arg=arg)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
        env={**os.environ, **env},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_runtime_threads_run_on_one_core_and_the_caller_keeps_its_cpus():
    r = _probe()
    assert r["cpu"] in r["before"]
    assert r["on_one_core"] is True
    assert r["after"] == r["before"]  # the calling thread got its CPUs back
    assert r["y"] == pytest.approx(2.0 * 0.8414709848, rel=1e-6)  # JAX still computes
    # Once JAX's backends exist, a second call does nothing and says why.
    assert r["again"] is None and any("already exist" in m for m in r["warned"])


def test_a_chosen_core_is_used_and_a_foreign_one_refused():
    cpus = sorted(os.sched_getaffinity(0))
    r = _probe(arg=str(cpus[-1]))
    assert r["cpu"] == cpus[-1] and r["on_one_core"] is True
    with pytest.raises(subprocess.CalledProcessError) as exc:
        _probe(arg=str(max(cpus) + 4096))
    assert "is not one of this process's" in exc.value.stderr


def test_the_environment_switch_leaves_the_runtime_alone():
    r = _probe(XV15_ONE_CORE="0")
    assert r["cpu"] is None and r["after"] == r["before"]
    if len(r["before"]) > 1:  # the pool's worker may run on any of the process's CPUs
        assert r["pinned"] == []
