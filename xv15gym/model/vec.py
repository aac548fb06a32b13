"""Small-vector algebra written as elementwise expressions.

On the CPU, XLA makes a separate kernel of every reduction and every ``dot``; a flight model
built of 3-vectors then spends most of its time launching kernels. Sums over short, static axes
written as explicit additions fuse with their neighbours instead. Results equal the ``jnp``
forms to rounding.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import lax

Array = jnp.ndarray


def small_sum(x: Array, axis: int = -1) -> Array:
    """Sum over a short static axis as explicit additions."""
    n = x.shape[axis]
    out = lax.index_in_dim(x, 0, axis=axis, keepdims=False)
    for i in range(1, n):
        out = out + lax.index_in_dim(x, i, axis=axis, keepdims=False)
    return out


def set_component(v: Array, index: int, value) -> Array:
    """``v.at[..., index].set(value)`` for a component of the last axis, as a select: it fuses
    with its neighbours, where an indexed update (a scatter once vmapped) is a kernel launch of
    its own on the CPU. ``value`` broadcasts against ``v[..., index]``."""
    mask = np.arange(v.shape[-1]) == index
    return jnp.where(mask, jnp.expand_dims(jnp.asarray(value, v.dtype), -1), v)


def dot3(a: Array, b: Array) -> Array:
    """Dot product over the last axis (length 3), broadcasting the others."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def norm3(a: Array, eps2: float = 0.0) -> Array:
    """Euclidean norm over the last axis (length 3), with ``eps2`` added under the root."""
    return jnp.sqrt(dot3(a, a) + eps2)


def mat_vec(m: Array, v: Array) -> Array:
    """m @ v for small matrices (..., n, k) @ (..., k)."""
    return small_sum(m * v[..., None, :], axis=-1)


def rows_mat(r: Array, m: Array) -> Array:
    """r @ m for a stack of row vectors r (..., n) and a matrix m (n, k)."""
    return small_sum(r[..., :, None] * m, axis=-2)


# Single-precision arctangent on |t| <= tan(pi/8) (the minimax polynomial of Cephes' atanf,
# S. L. Moshier; relative error about 1e-7, the precision of float32).
_ATAN_F32 = (8.05374449538e-2, -1.38776856032e-1, 1.99777106478e-1, -3.33329491539e-1)
_TAN_PI_8 = 0.41421356237309503


def atan2(y: Array, x: Array) -> Array:
    """``jnp.arctan2`` for float64; for float32 the same function as elementwise arithmetic.

    XLA on the CPU evaluates float32 ``atan2`` one element at a time, a large share of the
    blade-element rotor's cost; this form vectorises and fuses with its neighbours. Octant
    reduction to |t| <= 1, then to |t| <= tan(pi/8) by atan(t) = pi/4 + atan((t - 1)/(t + 1)).
    Agrees with ``jnp.arctan2`` in float32 to a few units in the last place
    (tests/model/test_vec.py); returns 0 at the origin as it does.
    """
    if jnp.result_type(y, x) != jnp.float32:
        return jnp.arctan2(y, x)
    ax, ay = jnp.abs(x), jnp.abs(y)
    swap = ay > ax
    num = jnp.where(swap, ax, ay)
    den = jnp.where(swap, ay, ax)
    t = num / jnp.where(den > 0.0, den, 1.0)  # in [0, 1]
    big = t > _TAN_PI_8
    t = jnp.where(big, (t - 1.0) / (t + 1.0), t)
    z = t * t
    c0, c1, c2, c3 = _ATAN_F32
    a = (((c0 * z + c1) * z + c2) * z + c3) * z * t + t
    a = jnp.where(big, a + 0.25 * jnp.pi, a)
    a = jnp.where(swap, 0.5 * jnp.pi - a, a)
    a = jnp.where(x < 0.0, jnp.pi - a, a)
    return jnp.where(y < 0.0, -a, a)


# XLA:CPU fuses a concatenate with at most this many operands into one kernel.
_CONCAT_FUSION_MAX = 8


def assemble(parts) -> Array:
    """``jnp.concatenate`` of scalars and vectors (scalars as length-1 pieces), built as
    concatenates of at most eight operands each: runs of scalars are stacked first, and wide
    joins nest. Plain ``jnp.stack`` of a dozen scalars is several kernels on the CPU."""
    pieces: list[Array] = []
    run: list[Array] = []

    def flush():
        for i in range(0, len(run), _CONCAT_FUSION_MAX):
            pieces.append(jnp.stack(run[i : i + _CONCAT_FUSION_MAX]))
        run.clear()

    for p in parts:
        p = jnp.asarray(p)
        if p.ndim == 0:
            run.append(p)
        else:
            flush()
            pieces.append(p.reshape(-1))
    flush()
    while len(pieces) > _CONCAT_FUSION_MAX:
        pieces = [
            jnp.concatenate(pieces[i : i + _CONCAT_FUSION_MAX])
            for i in range(0, len(pieces), _CONCAT_FUSION_MAX)
        ]
    return jnp.concatenate(pieces) if len(pieces) > 1 else pieces[0]
