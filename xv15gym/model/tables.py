"""Uniform-grid lookup tables for the GTRS data.

The GTRS tables (CR-166536 Rev A, App. B) are piecewise linear on non-uniform breakpoints. A
``searchsorted`` lookup per call is slow under XLA on the CPU, so at load time (numpy, once) each
table is resampled onto a *uniform* grid whose step divides every breakpoint spacing. Multilinear
interpolation on that grid is then identical to multilinear interpolation on the printed
breakpoints (a multilinear function restricted to a sub-cell is multilinear), and a lookup at run
time is index arithmetic: no search, no branches. Where no common step exists within the size
budget, the finest allowed uniform grid is used and a warning says so (none of the bundled
tables needs it); tables merged into one (``make_merged_table``) must share a grid exactly, or
the merge raises.

Lookups clamp to the table edges (GTRS practice: tables are held constant beyond their range).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from xv15gym.model.pytree import pytree_dataclass
from xv15gym.model.vec import small_sum

Array = jnp.ndarray

_MAX_POINTS_PER_AXIS = 3601


@pytree_dataclass
class Table:
    """A multilinear table on a uniform grid.

    Attributes:
        x0: first grid point of each axis, shape (ndim,).
        inv_dx: reciprocal grid step of each axis, shape (ndim,).
        values: table values, shape (n_1, ..., n_ndim).
    """

    x0: Array
    inv_dx: Array
    values: Array


def lookup(table: Table, *coords: Array) -> Array:
    """Clamped multilinear interpolation; ``coords`` broadcast against each other.

    The first ``len(coords)`` axes of ``table.values`` are interpolated; any further (trailing)
    axes are channels returned whole, so several quantities tabulated on the same grid cost one
    lookup.

    Derivatives (``jax.jvp``, ``jacfwd``, ``vjp``): a piecewise-linear table has a kink at each
    grid point; on one (to within a rounding error, ``_NODE_TOL``), the derivative with respect
    to a coordinate is the mean of the slopes on either side (what a small symmetric
    perturbation sees, and what a central difference measures) instead of the upper cell's
    slope. A trim can sit exactly on a breakpoint: in hover the wake-immersed wing panels meet
    the rotor wake at alpha_W = -90 deg. Off the grid points this is the ordinary derivative.
    The table values are differentiable (linearly); the grid origin and step are not.

    Args:
        table: the table.
        *coords: one coordinate (array or scalar) per interpolated axis, in SI units.

    Returns:
        Values of shape ``broadcast(coords) + values.shape[len(coords):]``.
    """
    vals = table.values
    ndim = len(coords)
    if ndim > vals.ndim or ndim != table.x0.shape[0]:
        raise ValueError(f"table has {table.x0.shape[0]} axes, got {len(coords)} coordinates")
    coords = tuple(jnp.asarray(c, dtype=vals.dtype) for c in coords)
    return _lookup(
        vals, jax.lax.stop_gradient(table.x0), jax.lax.stop_gradient(table.inv_dx), *coords
    )


def _interp(vals, x0, inv_dx, coords, side: str = "floor") -> Array:
    """Multilinear interpolation. ``side`` picks the cell of a coordinate: "floor" the one below
    it (the lookup itself); for the derivative rule, "upper" / "lower" the cell above / below a
    coordinate within ``_NODE_TOL`` grid steps of a grid point (elsewhere both are "floor")."""
    ndim = len(coords)
    grid = vals.shape[:ndim]
    chan = vals.shape[ndim:]
    shape = jnp.broadcast_shapes(*(jnp.shape(c) for c in coords))
    # All 2^d corners are fetched in one kernel: on the CPU each separate gather is a separate
    # kernel launch, which dominates the cost of small models.
    strides = [int(np.prod(grid[a + 1 :], dtype=np.int64)) for a in range(ndim)]
    base = jnp.zeros(shape, dtype=jnp.int32)
    offs = np.zeros(2**ndim, dtype=np.int32)
    w = jnp.ones(shape + (2**ndim,), dtype=vals.dtype)
    bits = np.array([[(k >> a) & 1 for a in range(ndim)] for k in range(2**ndim)], dtype=np.int32)
    for axis, c in enumerate(coords):
        n = grid[axis]
        if n == 1:
            w = w * jnp.asarray(bits[:, axis] == 0, dtype=vals.dtype)
            continue
        cc = jnp.broadcast_to(c, shape)
        s = jnp.clip((cc - x0[axis]) * inv_dx[axis], 0.0, n - 1.0)
        i = jnp.floor(s)
        if side != "floor":
            node = jnp.round(s)
            near = jnp.abs(s - node) <= _NODE_TOL[jnp.dtype(vals.dtype).itemsize]
            i = jnp.where(near, node - 1.0 if side == "lower" else node, i)
        i = jnp.clip(i.astype(jnp.int32), 0, n - 2)
        f = (s - i)[..., None]
        base = base + i * strides[axis]
        offs = offs + bits[:, axis] * strides[axis]
        w = w * jnp.where(jnp.asarray(bits[:, axis] == 1), f, 1.0 - f)
    # One gather of the corners' channel rows, not a per-point dynamic_slice of the corner
    # block: that is slower for one aircraft and batched, where each vmapped slice becomes a
    # gather of its own (docs/performance.md).
    flat = vals.reshape((-1,) + chan)
    idx = base[..., None] + jnp.asarray(offs)
    corners = jnp.take(flat, idx, axis=0, mode="clip")  # shape + (2^d,) + chan
    w = w.reshape(w.shape + (1,) * len(chan))
    return small_sum(w * corners, axis=len(shape))


# A coordinate this close to a grid point (in grid steps, by dtype size in bytes) counts as on
# it for the derivative: a breakpoint reached through trigonometry (alpha_W = -90 deg from an
# arctan2) lands a rounding error to one side of it.
_NODE_TOL = {2: 1e-2, 4: 1e-4, 8: 1e-9}


@jax.custom_jvp
def _lookup(vals, x0, inv_dx, *coords):
    return _interp(vals, x0, inv_dx, coords)


@_lookup.defjvp
def _lookup_jvp(primals, tangents):
    vals, x0, inv_dx, *coords = primals
    d_vals, _, _, *d_coords = tangents

    def upper(*c):
        return _interp(vals, x0, inv_dx, c, side="upper")

    def lower(*c):
        return _interp(vals, x0, inv_dx, c, side="lower")

    y, t_up = jax.jvp(upper, tuple(coords), tuple(d_coords))
    _, t_lo = jax.jvp(lower, tuple(coords), tuple(d_coords))
    # Linear in the values: the same interpolation weights applied to their tangent.
    t_vals = _interp(d_vals, x0, inv_dx, tuple(coords))
    return y, 0.5 * (t_up + t_lo) + t_vals


# ----------------------------------------------------------------------------------------------
# Load-time construction (numpy only)
# ----------------------------------------------------------------------------------------------


def _common_step(points: np.ndarray) -> float:
    """Largest step that divides every spacing of ``points`` (to 1e-9), or 0 if none is usable."""
    span = points[-1] - points[0]
    diffs = np.diff(points)
    for scale in (1, 2, 4, 5, 10, 20, 40, 50, 100, 1000, 10000):
        ints = diffs * scale
        if np.allclose(ints, np.round(ints), atol=1e-6):
            g = 0
            for v in np.round(ints).astype(np.int64):
                g = math.gcd(g, int(v))
            step = g / scale
            if step > 0 and span / step + 1 <= _MAX_POINTS_PER_AXIS:
                return step
    return 0.0


def uniform_axis(points: Sequence[float]) -> tuple[np.ndarray, bool]:
    """Uniform grid covering ``points``; True where every point lies exactly on it."""
    p = np.asarray(sorted(points), dtype=np.float64)
    if p.size == 1:
        return p, True
    step = _common_step(p)
    if step == 0.0:
        n = _MAX_POINTS_PER_AXIS
        warnings.warn(
            f"breakpoints {p.tolist()} have no common step within {n} points: the table is "
            "resampled approximately",
            stacklevel=3,
        )
        return np.linspace(p[0], p[-1], n), False
    n = int(round((p[-1] - p[0]) / step)) + 1
    return p[0] + step * np.arange(n), True


def resample(
    axes: Sequence[Sequence[float]], values: np.ndarray
) -> tuple[list[np.ndarray], np.ndarray]:
    """Resample a table given on (non-uniform) breakpoint ``axes`` onto uniform axes.

    Args:
        axes: strictly increasing breakpoints of each axis.
        values: values on the breakpoint grid, shape (len(ax) for ax in axes); no NaN.

    Returns:
        (uniform axes, resampled values).
    """
    vals = np.asarray(values, dtype=np.float64)
    if np.any(~np.isfinite(vals)):
        raise ValueError("table has non-finite values")
    new_axes = []
    for axis, pts in enumerate(axes):
        pts = np.asarray(pts, dtype=np.float64)
        if pts.size > 1 and np.any(np.diff(pts) <= 0):
            raise ValueError(f"axis {axis} breakpoints are not strictly increasing: {pts}")
        grid, _ = uniform_axis(pts)
        if pts.size > 1:
            vals = _interp_axis(vals, axis, pts, grid)
        new_axes.append(grid)
    return new_axes, vals


def _interp_axis(vals: np.ndarray, axis: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``vals`` (on the points ``src`` along ``axis``) interpolated linearly onto ``dst``, held
    at the end values beyond ``src`` (``np.interp``; one point gives a constant)."""
    return np.apply_along_axis(lambda v: np.interp(dst, src, v), axis, vals)


def _scaled_uniform(
    axes: Sequence[Sequence[float]], values: np.ndarray, scale: Sequence[float] | None
) -> tuple[list[np.ndarray], np.ndarray]:
    """:func:`resample` onto uniform axes in the printed units, then the axes scaled to SI."""
    grids, vals = resample(axes, values)
    factors = [1.0] * len(grids) if scale is None else list(scale)
    return [g * f for g, f in zip(grids, factors, strict=True)], vals


def _table_on(grids: Sequence[np.ndarray], vals: np.ndarray, dtype) -> Table:
    """The :class:`Table` of ``vals`` on the uniform SI ``grids``."""
    x0 = np.array([g[0] for g in grids], dtype=np.float64)
    inv = np.array([1.0 / (g[1] - g[0]) if g.size > 1 else 0.0 for g in grids], dtype=np.float64)
    return Table(
        x0=jnp.asarray(x0, dtype=dtype),
        inv_dx=jnp.asarray(inv, dtype=dtype),
        values=jnp.asarray(vals, dtype=dtype),
    )


def make_table(
    axes: Sequence[Sequence[float]],
    values: np.ndarray,
    dtype=np.float32,
    scale: Sequence[float] | None = None,
) -> Table:
    """Build a :class:`Table` from breakpoints and values (numpy, load time).

    Args:
        axes: breakpoints per interpolated axis, in the units they are printed in (the common
            grid step is sought in those units, where spacings are round numbers).
        values: values on the breakpoint grid; trailing axes beyond ``len(axes)`` are channels.
        dtype: dtype of the stored arrays.
        scale: factor per axis from the printed unit to SI, applied to the grid after resampling.
    """
    return _table_on(*_scaled_uniform(axes, values, scale), dtype)


def make_merged_table(
    parts: Sequence[tuple[Sequence[Sequence[float]], np.ndarray, Sequence[float], Sequence[int]]],
    dtype=np.float32,
) -> tuple[Table, tuple[slice, ...]]:
    """One table holding the channels of several that are looked up at the same coordinates
    (numpy, load time).

    Why: on the CPU a lookup costs its kernel launches whatever its size (the cell arithmetic,
    the gather, the weighted sum), and one aircraft's step is launch-bound; tables
    read at the same flight condition (the wing's schedules over mast angle and flap, the
    tail's dynamic-pressure and wake tables, ...) then cost one lookup instead of several.

    Each part is ``(axes, values, scale, merged_axes)``: the arguments of :func:`make_table`
    and, per axis of the part, the merged axis it lies on (a part may leave merged axes out:
    it is constant along them). Every merged axis gets a uniform grid holding every grid point
    of every part that lies on it, each part is resampled onto it linearly (exact: a multilinear
    function restricted to a sub-cell is multilinear, and outside a part's own range it is held
    at its edge value, as its own lookup clamps), and the channels are concatenated in the order
    of ``parts``. A lookup of the merged table therefore equals the parts' own lookups to the
    rounding of the interpolation weights.

    Returns:
        (table, channel slices per part); a part's channels come out flattened.
    """
    if not parts:
        raise ValueError("no tables to merge")
    uniform = []
    for axes, values, scale, where in parts:
        if len(where) != len(axes) or len(set(where)) != len(where):
            raise ValueError(f"merged axes {tuple(where)} do not map the {len(axes)} table axes")
        uniform.append((*_scaled_uniform(axes, values, scale), tuple(where)))
    n_axes = 1 + max(max(w) for _, _, w in uniform)
    union = []
    for k in range(n_axes):
        grids = [g for gs, _, w in uniform for g, a in zip(gs, w, strict=True) if a == k]
        if not grids:
            raise ValueError(f"merged axis {k} is read by none of the tables")
        union.append(_union_grid(grids, k))
    blocks, slices, start = [], [], 0
    for grids, vals, where in uniform:
        v = vals
        for a, g in enumerate(grids):
            v = _interp_axis(v, a, g, union[where[a]])
        nd = len(grids)
        n_chan = int(np.prod(v.shape[nd:], dtype=np.int64))
        v = v.reshape(v.shape[:nd] + (n_chan,))
        order = sorted(range(nd), key=lambda a: where[a])
        v = np.transpose(v, tuple(order) + (nd,))
        shape = [1] * n_axes
        for a in order:
            shape[where[a]] = union[where[a]].size
        full = tuple(g.size for g in union) + (n_chan,)
        v = np.broadcast_to(v.reshape(tuple(shape) + (n_chan,)), full)
        blocks.append(v)
        slices.append(slice(start, start + n_chan))
        start += n_chan
    return _table_on(union, np.concatenate(blocks, axis=-1), dtype), tuple(slices)


def _union_grid(grids: Sequence[np.ndarray], axis: int) -> np.ndarray:
    """A uniform grid through every point of the uniform ``grids`` (SI units): the coarsest
    whose step is the finest grid's divided by an integer. A one-point grid (a part constant
    along the axis) only counts where no part has more points there."""
    multi = [np.asarray(g, dtype=np.float64) for g in grids if g.size > 1]
    if not multi:
        pts = np.concatenate([np.asarray(g, dtype=np.float64) for g in grids])
        if float(pts.max() - pts.min()) > 1e-12 * max(1.0, float(np.abs(pts).max())):
            raise ValueError(f"merged axis {axis}: one-point tables at different points")
        return pts[:1]
    pts = np.concatenate(multi)
    lo, hi = float(pts.min()), float(pts.max())
    base = min(float(g[1] - g[0]) for g in multi)
    k = 1
    while int(round((hi - lo) / (base / k))) + 1 <= _MAX_POINTS_PER_AXIS:
        step = base / k
        q = (pts - lo) / step
        if np.allclose(q, np.round(q), rtol=0.0, atol=1e-6):
            return lo + step * np.arange(int(round((hi - lo) / step)) + 1)
        k += 1
    raise ValueError(
        f"merged axis {axis}: the tables' grids share no uniform grid of at most "
        f"{_MAX_POINTS_PER_AXIS} points"
    )


def table_axes(table: Table) -> list[np.ndarray]:
    """The uniform grid points of each axis (for plots and tests)."""
    x0 = np.asarray(table.x0, dtype=np.float64)
    inv = np.asarray(table.inv_dx, dtype=np.float64)
    out = []
    for axis in range(table.x0.shape[0]):
        n = table.values.shape[axis]
        step = 1.0 / inv[axis] if inv[axis] > 0 else 0.0
        out.append(x0[axis] + step * np.arange(n))
    return out
