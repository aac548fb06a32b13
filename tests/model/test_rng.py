"""Tests of xv15gym.model.rng: the turbulence's normal draws are jax.random.normal's numbers,
bit for bit, in one fused kernel instead of a loop."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.kernels import launches_per_call, parse_computations
from xv15gym.model import atmosphere as atm
from xv15gym.model import rng


def _keys(n: int):
    """Keys as a run meets them: seeds, and the split keys a shell hands each step."""
    seeds = [jax.random.PRNGKey(s) for s in (0, 1, 2, 12345, 2**31 - 1)]
    splits = list(jax.random.split(jax.random.PRNGKey(7), n - len(seeds)))
    return seeds + splits


def test_draws_equal_jax_random_normal_bit_for_bit_in_float32():
    f = jax.jit(lambda k: rng.normal(k, 5, jnp.float32))
    for key in _keys(200):
        ours = np.asarray(f(key)).view(np.uint32)
        ref = np.asarray(jax.random.normal(key, (5,), jnp.float32)).view(np.uint32)
        np.testing.assert_array_equal(ours, ref)


def test_draws_equal_jax_random_normal_under_vmap_and_for_typed_keys():
    keys = jax.random.split(jax.random.PRNGKey(3), 512)
    ours = jax.jit(jax.vmap(lambda k: rng.normal(k, 5, jnp.float32)))(keys)
    ref = jax.vmap(lambda k: jax.random.normal(k, (5,), jnp.float32))(keys)
    np.testing.assert_array_equal(np.asarray(ours), np.asarray(ref))
    typed = jax.random.key(11)
    np.testing.assert_array_equal(
        np.asarray(rng.normal(typed, 7, jnp.float32)),
        np.asarray(jax.random.normal(typed, (7,), jnp.float32)),
    )
    # And they are normal draws: mean and spread of 2,560 of them.
    z = np.asarray(ours).ravel()
    assert abs(z.mean()) < 0.08 and abs(z.std() - 1.0) < 0.05


def test_draws_equal_jax_random_normal_in_float64():
    with jax.enable_x64(True):
        for key in _keys(50):
            np.testing.assert_array_equal(
                np.asarray(rng.normal(key, 5, jnp.float64)),
                np.asarray(jax.random.normal(key, (5,), jnp.float64)),
            )


def test_the_default_dtype_and_float64_without_x64_follow_jax():
    """None is JAX's default float and float64 without x64 is float32, as in jax.random."""
    key = jax.random.PRNGKey(3)
    for dtype in (None, jnp.float64):
        z = rng.normal(key, 5, dtype)
        assert z.dtype == jnp.zeros(()).dtype and bool(jnp.all(jnp.isfinite(z)))
        with warnings.catch_warnings():
            # jax.random's own notice that float64 is truncated without x64 (the reference only).
            warnings.filterwarnings("ignore", "Explicitly requested dtype float64", UserWarning)
            ref = jax.random.normal(key, (5,), dtype) if dtype else jax.random.normal(key, (5,))
        np.testing.assert_array_equal(np.asarray(z), np.asarray(ref))
    state = atm.dryden_stationary(key)
    assert all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in state)


def test_the_former_counter_layout_defers_to_jax_random():
    key = jax.random.PRNGKey(4)
    with jax.threefry_partitionable(False):
        np.testing.assert_array_equal(
            np.asarray(rng.normal(key, 5, jnp.float32)),
            np.asarray(jax.random.normal(key, (5,), jnp.float32)),
        )


def test_other_dtypes_and_prng_implementations_defer_to_jax_random():
    key = jax.random.PRNGKey(5)
    np.testing.assert_array_equal(
        np.asarray(rng.normal(key, 5, jnp.float16)),
        np.asarray(jax.random.normal(key, (5,), jnp.float16)),
    )
    rbg = jax.random.key(5, impl="rbg")
    np.testing.assert_array_equal(
        np.asarray(rng.normal(rbg, 5, jnp.float32)),
        np.asarray(jax.random.normal(rbg, (5,), jnp.float32)),
    )


@pytest.mark.parametrize(
    "key, count, expected",
    [
        ((0, 0), (0, 0), (0x6B200159, 0x99BA4EFE)),
        ((0xFFFFFFFF, 0xFFFFFFFF), (0xFFFFFFFF, 0xFFFFFFFF), (0x1CB996FC, 0xBB002BE7)),
        ((0x13198A2E, 0x03707344), (0x243F6A88, 0x85A308D3), (0xC4923A9C, 0x483DF7A0)),
    ],
)
def test_threefry_matches_the_published_known_answers(key, count, expected):
    """Random123's known-answer vectors for Threefry-2x32 with 20 rounds (its kat_vectors file;
    JAX's own tests use the same three)."""
    x1, x2 = rng.threefry2x32(
        jnp.array(key, jnp.uint32),
        jnp.array([count[0]], jnp.uint32),
        jnp.array([count[1]], jnp.uint32),
    )
    assert (int(x1[0]), int(x2[0])) == expected


def test_a_draw_is_a_few_fused_kernels_not_a_loop():
    key = jax.random.PRNGKey(0)
    hlo = jax.jit(lambda k: rng.normal(k, 5, jnp.float32)).lower(key).compile().as_text()
    ref = jax.jit(lambda k: jax.random.normal(k, (5,), jnp.float32)).lower(key).compile()
    entry, comps = parse_computations(hlo)
    assert all(op != "while" for instrs in comps.values() for op, _ in instrs)
    assert launches_per_call(hlo) <= 3 < launches_per_call(ref.as_text())


@pytest.mark.parametrize("n", [1, 2, 5])
def test_sizes(n):
    key = jax.random.PRNGKey(9)
    np.testing.assert_array_equal(
        np.asarray(rng.normal(key, n, jnp.float32)),
        np.asarray(jax.random.normal(key, (n,), jnp.float32)),
    )


def test_split_and_uniform_equal_jax_random_bit_for_bit_in_fewer_launches():
    for key in _keys(50):
        np.testing.assert_array_equal(
            np.asarray(jax.jit(lambda k: rng.split(k, 3))(key)),
            np.asarray(jax.random.split(key, 3)),
        )
        for dt in (jnp.float32,):
            ours = jax.jit(lambda k, d=dt: rng.uniform(k, 4, d, -2.0, 3.0))(key)
            ref = jax.random.uniform(key, (4,), dt, -2.0, 3.0)
            np.testing.assert_array_equal(np.asarray(ours), np.asarray(ref))
    keys = jax.random.split(jax.random.PRNGKey(5), 64)
    np.testing.assert_array_equal(
        np.asarray(jax.jit(jax.vmap(rng.split))(keys)), np.asarray(jax.vmap(jax.random.split)(keys))
    )

    def launches(f):
        return launches_per_call(jax.jit(f).lower(keys[0]).compile().as_text())

    assert launches(lambda k: rng.split(k, 2)) < launches(lambda k: jax.random.split(k, 2)) / 4
