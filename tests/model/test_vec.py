"""Tests of xv15gym.model.vec: the float32 atan2 against the float64 library function."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from xv15gym.model.vec import atan2

# jnp.arctan2 in float32 is itself off by up to 2.4e-7 rad on these samples; the elementwise
# form may be as far off, not more.
F32_TOL = 3e-7


@pytest.fixture(scope="module")
def samples():
    """Points in every octant over nine decades of magnitude, plus the axes."""
    rng = np.random.default_rng(7)
    n = 100_000
    y = rng.normal(size=n) * 10.0 ** rng.uniform(-5, 4, n)
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-5, 4, n)
    axes = np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0], [2.0, 2.0], [-2.0, -2.0]])
    return np.concatenate([y, axes[:, 0]]), np.concatenate([x, axes[:, 1]])


def test_float32_matches_the_library_function_in_every_octant(samples):
    y, x = samples
    y32, x32 = y.astype(np.float32), x.astype(np.float32)
    got = np.asarray(jax.jit(atan2)(jnp.asarray(y32), jnp.asarray(x32)), np.float64)
    want = np.arctan2(y32.astype(np.float64), x32.astype(np.float64))
    assert got.dtype == np.float64 and np.all(np.isfinite(got))
    assert np.max(np.abs(got - want)) < F32_TOL
    # Each octant and both half-planes are reached.
    assert np.all(np.histogram(want, bins=8, range=(-math.pi, math.pi))[0] > 1000)


def test_float32_special_values():
    y = jnp.asarray([0.0, 1.0, -1.0, 0.0, 1.0, -1.0, 3.0], jnp.float32)
    x = jnp.asarray([0.0, 0.0, 0.0, -1.0, -1.0, -1.0, 1.0e-30], jnp.float32)
    got = np.asarray(atan2(y, x), np.float64)
    want = [0.0, math.pi / 2, -math.pi / 2, math.pi, 3 * math.pi / 4, -3 * math.pi / 4, math.pi / 2]
    np.testing.assert_allclose(got, want, atol=F32_TOL)


def test_float32_derivative_is_that_of_atan2():
    for y, x in [(0.3, 0.7), (-2.0, 0.5), (0.4, -3.0), (-1e-3, -1e-3)]:
        gy, gx = jax.grad(atan2, argnums=(0, 1))(jnp.float32(y), jnp.float32(x))
        r2 = x * x + y * y
        assert float(gy) == pytest.approx(x / r2, rel=1e-5)
        assert float(gx) == pytest.approx(-y / r2, rel=1e-5)


def test_float64_is_the_library_function(samples):
    y, x = samples
    with jax.enable_x64(True):
        got = np.asarray(atan2(jnp.asarray(y), jnp.asarray(x)))
        want = np.asarray(jnp.arctan2(jnp.asarray(y), jnp.asarray(x)))
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, want)
