"""Session-wide fixtures: parameters and the (expensive) trimmer, each built once per session.

The trimmer runs in float64 and switches ``jax_enable_x64`` on globally (``Trimmer.__init__``);
the fixtures here switch it on only while they work and restore the previous setting, so a module
that does not ask for x64 keeps JAX's float32 default. Modules that trim or linearise in their
tests switch x64 on for themselves (a module-scoped fixture) and restore it on teardown. JAX keys
its jit caches on the x64 setting, so the trimmer compiled here is reused by every module that
calls it with x64 on.
"""

from __future__ import annotations

import atexit
import contextlib
import math
import os
import shutil
import tempfile

import jax
import jax.numpy as jnp
import pytest

from xv15gym.model.params import load_params

# CLI commands called in-process must not switch on the persistent compilation cache (a global
# JAX setting, writing to the user's cache folder) for the rest of the session.
os.environ.setdefault("XV15_JAX_CACHE", "0")

# The session's own persistent compilation cache, in a fresh temporary folder (nothing is read
# from an earlier run or the user's cache, so every run compiles what it tests at least once):
# a program compiled again under another jit wrapper, e.g. the same step built in another test
# module, is read back instead of compiled. XLA compiles are most of the run's time (programs
# that compile in over 1 s are stored). Set XV15_TEST_JAX_CACHE=0 to compile
# everything afresh. Set here, at import, ahead of any compile: JAX opens the cache at the
# first compile that finds a folder set and ignores later changes of the setting (so the CLI
# test that sets and restores it does not move this cache). An in-process `xv15 bench` (the slow
# contract test) then reads its compile time from this cache where the step is already in it.
# The folder is removed when the process exits (not at pytest_unconfigure: JAX keeps writing to
# the folder it opened for as long as the process runs).
if os.environ.get("XV15_TEST_JAX_CACHE", "1") != "0":
    _CACHE_DIR = tempfile.mkdtemp(prefix="xv15gym-test-jax-cache-")
    atexit.register(shutil.rmtree, _CACHE_DIR, ignore_errors=True)
    jax.config.update("jax_compilation_cache_dir", _CACHE_DIR)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


@contextlib.contextmanager
def x64_enabled():
    """Switch ``jax_enable_x64`` on globally inside the block, restoring the previous value."""
    previous = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", previous)


@pytest.fixture(scope="module")
def x64():
    """64-bit JAX for one test module (use with ``pytestmark = pytest.mark.usefixtures("x64")``),
    restoring the previous setting after it."""
    with x64_enabled():
        yield


@pytest.fixture(scope="session")
def params32():
    """The bundled aircraft in float32 (the RL/simulation dtype)."""
    return load_params(dtype=jnp.float32)


@pytest.fixture(scope="session")
def trimmer():
    """One ``Trimmer`` (CasADi rootfinder on the float64 JAX model) for the whole session."""
    from control_design.trim import Trimmer

    with x64_enabled():
        return Trimmer()


@pytest.fixture(scope="session")
def hover_trim(trimmer):
    """Hover at sea level, helicopter mode (nacelle 90 deg), flaps 40 deg, gross weight."""
    from control_design.trim import TrimCondition

    with x64_enabled():
        r = trimmer.trim(TrimCondition(airspeed=0.0, nacelle=math.pi / 2, flap=math.radians(40.0)))
    assert r.converged, f"hover trim failed: {r.message} (residual {r.residual:.2e})"
    return r
