"""Random draws with the numbers of ``jax.random`` and fewer kernels: normal and uniform draws
and key splits (the turbulence, the environments' resets and their per-step keys).

Why not ``jax.random.normal`` itself: on the CPU, JAX lowers its Threefry-2x32 hash as a loop over
the hash's five groups of four rounds (which keeps the compile of large programs short), and that
loop is many kernel launches per draw, a cost the single-instance step pays on every env step (the
Dryden filter draws five numbers per env step). Written out, the 20 rounds of 32-bit integer
arithmetic are elementwise and XLA fuses them into one kernel. The hash (Salmon, Moraes, Dror &
Shaw, "Parallel random numbers: as easy as 1, 2, 3", SC '11, Threefry-2x32 with 20 rounds), the
counter layout (JAX's, with ``jax_threefry_partitionable``, its default) and the map from bits to
floats follow JAX's, so the draws equal ``jax.random.normal`` bit for bit (a test checks it); under
any other PRNG setting (another implementation, the former counter layout, a dtype other than
float32/float64) :func:`normal` calls ``jax.random.normal``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_KEY_PARITY = np.uint32(0x1BD11BDA)


def _rotate_left(v: jax.Array, r: int) -> jax.Array:
    return (v << np.uint32(r)) | (v >> np.uint32(32 - r))


def threefry2x32(key: jax.Array, x1: jax.Array, x2: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Threefry-2x32, 20 rounds, of the counter pairs ``(x1, x2)`` (uint32 arrays) under the
    key ``key`` (uint32, shape (2,)).

    The rounds are written out at trace time (a fixed 5 x 4, all elementwise), which XLA fuses
    into one kernel; a ``fori_loop`` costs a launch per operation and round group on the CPU.
    """
    k1, k2 = key[0], key[1]
    ks = (k1, k2, k1 ^ k2 ^ _KEY_PARITY)
    x1 = x1 + ks[0]
    x2 = x2 + ks[1]
    for group in range(5):
        for r in _ROTATIONS[group % 2]:
            x1 = x1 + x2
            x2 = _rotate_left(x2, r) ^ x1
        x1 = x1 + ks[(group + 1) % 3]
        x2 = x2 + ks[(group + 2) % 3] + np.uint32(group + 1)
    return x1, x2


def _threefry_key_data(key: jax.Array) -> jax.Array | None:
    """The uint32 (2,) key data where ``jax.random`` would hash with Threefry-2x32 in JAX's
    partitionable counter layout, else None."""
    if not getattr(jax.config, "jax_threefry_partitionable", True):
        return None
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        if "threefry2x32" not in str(jax.random.key_impl(key)):
            return None
        key = jax.random.key_data(key)
    elif jax.config.jax_default_prng_impl != "threefry2x32":
        return None
    if key.shape != (2,) or key.dtype != jnp.uint32:
        return None
    return key


def split(key: jax.Array, num: int = 2) -> jax.Array:
    """``jax.random.split(key, num)`` for raw uint32 keys, bit for bit, as one fused kernel (JAX
    lowers its split as the hash's loop, many launches on the CPU, which a Gymnasium env pays
    on every step). Other keys and settings go to ``jax.random.split``."""
    data = _threefry_key_data(key)
    if data is None or jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.split(key, num)
    hi, lo = threefry2x32(data, jnp.zeros((num,), jnp.uint32), jnp.arange(num, dtype=jnp.uint32))
    return jnp.stack([hi, lo], axis=-1)


def _unit_floats(data: jax.Array, n: int, dtype: np.dtype) -> jax.Array:
    """JAX's floats in [0, 1) of ``n`` draws under the key data (float32 or float64)."""
    hi, lo = threefry2x32(data, jnp.zeros((n,), jnp.uint32), jnp.arange(n, dtype=jnp.uint32))
    finfo = np.finfo(dtype)
    if dtype == np.float32:
        bits = hi ^ lo
        uint = np.uint32
    else:
        bits = (hi.astype(jnp.uint64) << np.uint64(32)) | lo.astype(jnp.uint64)
        uint = np.uint64
    # The top mantissa bits under the exponent of 1.0 give [1, 2), less one.
    one_bits = np.array(1.0, dtype).view(uint)
    mant = (bits >> uint(finfo.bits - finfo.nmant)) | one_bits
    return jax.lax.bitcast_convert_type(mant, dtype) - np.array(1.0, dtype)


def _canonical(dtype) -> np.dtype:
    # JAX's canonical dtype: None is its default float, float64 without x64 is float32.
    return np.dtype(jax.dtypes.canonicalize_dtype(float if dtype is None else dtype))


def uniform(key: jax.Array, n: int, dtype=None, minval=0.0, maxval=1.0) -> jax.Array:
    """``n`` uniform draws on [minval, maxval), equal to
    ``jax.random.uniform(key, (n,), dtype, minval, maxval)``."""
    dtype = _canonical(dtype)
    data = _threefry_key_data(key)
    if data is None or dtype not in (np.float32, np.float64):
        return jax.random.uniform(key, (n,), dtype, minval, maxval)
    lo = jnp.asarray(minval, dtype)
    hi = jnp.asarray(maxval, dtype)
    return jnp.maximum(lo, _unit_floats(data, n, dtype) * (hi - lo) + lo)


def normal(key: jax.Array, n: int, dtype=None) -> jax.Array:
    """``n`` standard-normal draws, equal to ``jax.random.normal(key, (n,), dtype)``.

    Args:
        key: a PRNG key (raw uint32 (2,) or typed).
        n: number of draws.
        dtype: float32 or float64 (others go to ``jax.random.normal``); None is JAX's default
            float, and float64 is float32 unless x64 is on (as in ``jax.random.normal``).

    Returns:
        Array of shape (n,).
    """
    dtype = _canonical(dtype)
    data = _threefry_key_data(key)
    if data is None or dtype not in (np.float32, np.float64):
        return jax.random.normal(key, (n,), dtype)
    floats = _unit_floats(data, n, dtype)
    # JAX's uniform on [nextafter(-1, 0), 1), then sqrt(2) erfinv(u).
    lo_v = np.nextafter(np.array(-1.0, dtype), np.array(0.0, dtype), dtype=dtype)
    hi_v = np.array(1.0, dtype)
    u = jnp.maximum(lo_v, floats * (hi_v - lo_v) + lo_v)
    return np.array(np.sqrt(2), dtype) * jax.lax.erf_inv(u)
