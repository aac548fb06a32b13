"""A box space for the functional core, in JAX (the interface gymnax's spaces offer).

gymnax-style trainers (rejax, PureJaxRL loops) read ``shape``, ``low``, ``high`` and ``dtype`` of
a continuous space and call ``sample(key)`` and ``contains(x)`` under ``jit``. The core does not
depend on gymnax itself, whose releases pin Gymnasium below 1.4; this is the small part of its
interface that such trainers use. The Gymnasium shells convert it with :meth:`Box.to_gymnasium`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


class Box:
    """A box of continuous values: ``low <= x <= high`` elementwise, of ``shape``."""

    def __init__(self, low, high, shape: tuple[int, ...], dtype=jnp.float32):
        self.shape = tuple(shape)
        self.dtype = dtype
        self.low = np.broadcast_to(np.asarray(low, dtype=np.float32), self.shape)
        self.high = np.broadcast_to(np.asarray(high, dtype=np.float32), self.shape)

    def __repr__(self) -> str:
        return f"Box(shape={self.shape}, low={self.low.min():g}.., high=..{self.high.max():g})"

    def sample(self, key: jax.Array) -> jax.Array:
        """A uniform sample (bounded dimensions), standard normal where a bound is infinite."""
        lo, hi = jnp.asarray(self.low), jnp.asarray(self.high)
        finite = jnp.isfinite(lo) & jnp.isfinite(hi)
        k1, k2 = jax.random.split(key)
        u = jax.random.uniform(k1, self.shape, self.dtype)
        n = jax.random.normal(k2, self.shape, self.dtype)
        return jnp.where(
            finite, jnp.where(finite, lo, 0.0) + u * jnp.where(finite, hi - lo, 1.0), n
        )

    def contains(self, x: jax.Array) -> jax.Array:
        x = jnp.asarray(x)
        return (x.shape == self.shape) & jnp.all(x >= self.low) & jnp.all(x <= self.high)

    def to_gymnasium(self):
        """The same box as a ``gymnasium.spaces.Box`` (float32)."""
        from gymnasium import spaces

        return spaces.Box(self.low, self.high, shape=self.shape, dtype=np.float32)
