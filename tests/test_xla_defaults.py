"""Tests of xv15gym.runtime.xla_cpu_defaults: the XLA:CPU flags set when xv15gym is imported.

Each case runs in a fresh Python process without XLA_FLAGS of its own (this process set them
when it imported xv15gym, and XLA read them long ago)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from xv15gym.runtime import XLA_CPU_FLAGS

_PROBE = """
import json, os, sys, types
{pre}
import xv15gym
{post}
import jax, jax.numpy as jnp
y = float(jax.jit(lambda v: jnp.exp(v) * 2.0)(jnp.arange(3.0))[1])
print(json.dumps({{"flags": os.environ.get("XLA_FLAGS"), "y": y}}))
"""


def _probe(pre: str = "", post: str = "", **env) -> dict:
    base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "XV15_XLA_DEFAULTS")}
    out = subprocess.run(
        [sys.executable, "-c", _PROBE.format(pre=pre, post=post)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
        env={**base, **env},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_xv15gym_sets_the_flags_and_jax_accepts_them():
    r = _probe()
    assert r["flags"] == " ".join(XLA_CPU_FLAGS)
    assert abs(r["y"] - 2.0 * 2.718281828) < 1e-5  # XLA started with them and computes


def test_the_users_flags_are_kept_and_their_choice_of_the_option_stands():
    other = "--xla_cpu_enable_fast_math=false"
    r = _probe(XLA_FLAGS=other)
    assert r["flags"] == " ".join([other, *XLA_CPU_FLAGS])
    own = "--xla_cpu_use_fusion_emitters=true"
    assert _probe(XLA_FLAGS=own)["flags"] == own


def test_nothing_is_set_when_asked_not_to_or_too_late_or_on_another_jaxlib():
    assert _probe(XV15_XLA_DEFAULTS="0")["flags"] is None
    # JAX's backends already exist: XLA has read its flags; setting them now would mislead.
    assert _probe("import jax.numpy as jnp; jnp.ones(1)")["flags"] is None
    # A jaxlib release the flags were not checked with (XLA aborts on a flag it does not know).
    fake = "import jaxlib.version as real; m = types.ModuleType('jaxlib.version'); "
    fake += "m.__version__ = '0.99.0'; sys.modules['jaxlib.version'] = m"
    assert _probe(fake, "sys.modules['jaxlib.version'] = real")["flags"] is None
