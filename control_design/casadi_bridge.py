"""Bridge that lets CasADi solvers call a JAX residual with JAX-computed derivatives.

Why a ``casadi.Callback`` rather than a CasADi copy of the model: the JAX flight model in
``xv15gym.model`` is the single source of truth. Rewriting it in CasADi symbolics would give faster
solves, but two models would then have to be kept in step and validated against each other. A
Callback lets CasADi's root finders (``newton``, ``kinsol``) and IPOPT evaluate the JAX function
itself, with exact first derivatives from JAX (``jax.jacfwd``, batched ``jax.jvp`` and ``jax.vjp``)
rather than finite differences.

Assumptions and limits:

- The wrapped function is ``f(x, p) -> r`` with ``x`` of shape (n,), ``p`` of shape (m,) and ``r``
  of shape (k,), all float64. The caller switches on ``jax_enable_x64`` at its entry point; this
  module refuses to run without it, because float32 limits trim residuals to about 1e-6.
- ``p`` (airspeed, nacelle angle, ...) is a Callback *input*, not a Python constant closed over by
  the wrapper, so moving the operating point never re-traces or re-compiles ``f``.
- Only first derivatives are exact. CasADi cannot differentiate the derivative Callbacks again, so
  IPOPT's exact Hessian is unavailable and the IPOPT path uses a limited-memory (L-BFGS) Hessian.
- Jacobians are dense; the models here are small (tens of unknowns).
- Each call crosses the Python boundary, so this is for trims and occasional constrained
  solves, not for inner loops; batched trims over a grid are faster in pure JAX.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

try:
    import casadi
except ImportError as err:  # pragma: no cover - exercised only without the extra installed
    raise ImportError(
        "control_design.casadi_bridge needs CasADi, which is part of the 'design' extra: "
        "pip install xv15gym[design]"
    ) from err

__all__ = [
    "JaxCallback",
    "LeastSquaresTrimSolver",
    "ResidualFn",
    "RootResult",
    "RootSolver",
    "jacobians",
    "least_squares_trim",
    "rootfinder",
]

ResidualFn = Callable[[jax.Array, jax.Array], jax.Array]
"""A JAX function ``f(x, p) -> r`` with x (n,), p (m,) and r (k,), all float64."""


class RootResult(NamedTuple):
    """Outcome of one CasADi solve.

    Attributes:
        x: Solution (or last iterate when not converged), shape (n,).
        converged: True when the solver reported success *and* ``residual_norm <= abstol``.
        residual_norm: max |f(x, p)| at the returned ``x`` (inf when not finite).
        iterations: Iterations reported by the solver, or None where it reports none (KINSOL).
        message: The solver's return status, for example ``"success"``, ``"Solve_Succeeded"``,
            ``"max_iteration_reached"`` or ``"Infeasible_Problem_Detected"``.
        stats: The full ``casadi.Function.stats()`` dictionary of the solve.
    """

    x: np.ndarray
    converged: bool
    residual_norm: float
    iterations: int | None
    message: str
    stats: dict[str, Any]


def _require_x64() -> None:
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "control_design.casadi_bridge needs 64-bit JAX: call "
            'jax.config.update("jax_enable_x64", True) before building solvers '
            "(float32 limits trim residuals to about 1e-6, too coarse for Newton and "
            "linearisation)."
        )


def _to_matrix(value: casadi.DM, rows: int, cols: int) -> np.ndarray:
    """Dense float64 array of shape (rows, cols) from a CasADi DM.

    ``np.asarray`` of a DM can come back 1-D (casadi 3.8) and ``DM.full()`` is a large share of
    a callback round trip. ``DM.elements()`` lists every entry, structural zeros included, in
    column-major order at a fraction of that cost, so reshape that explicitly.
    """
    return np.reshape(np.array(value.elements(), dtype=np.float64), (cols, rows)).T


def _to_vector(value: Any, size: int, what: str) -> np.ndarray:
    """Float64 vector of shape (size,) from an array-like, with a readable shape error."""
    array = np.asarray(value, dtype=np.float64)
    if array.size != size:
        raise ValueError(f"{what} must have {size} elements, got shape {array.shape}")
    return array.reshape(size)


class _JaxFunctions:
    """The jitted JAX functions behind one wrapper: residual, Jacobian, batched JVP and VJP.

    Each is jitted once; ``jax.jit`` then caches one executable per input shape, so the batched
    JVP/VJP compile once per number of CasADi directions (nfwd / nadj) and never again.
    """

    def __init__(self, f: ResidualFn, n: int, m: int, k: int | None) -> None:
        if n < 1 or m < 0:
            raise ValueError(f"need n >= 1 and m >= 0, got n={n}, m={m}")
        out = jax.eval_shape(
            f,
            jax.ShapeDtypeStruct((n,), jnp.float64),
            jax.ShapeDtypeStruct((m,), jnp.float64),
        )
        if not isinstance(out, jax.ShapeDtypeStruct) or len(out.shape) != 1:
            raise ValueError(f"f(x, p) must return a 1-D array, got {out}")
        if out.dtype != jnp.float64:
            raise ValueError(f"f(x, p) must return float64, got {out.dtype}")
        if k is not None and out.shape[0] != k:
            raise ValueError(f"f(x, p) returns {out.shape[0]} residuals, expected k={k}")
        self.n, self.m, self.k = n, m, int(out.shape[0])

        self.residual = jax.jit(f)
        self.jacobian = jax.jit(jax.jacfwd(f, argnums=(0, 1)))

        def jvp_batched(x: jax.Array, p: jax.Array, dx: jax.Array, dp: jax.Array) -> jax.Array:
            # Seeds arrive as columns (n, nfwd) and (m, nfwd): one JVP per column.
            def one(tx: jax.Array, tp: jax.Array) -> jax.Array:
                return jax.jvp(f, (x, p), (tx, tp))[1]

            return jax.vmap(one, in_axes=(1, 1), out_axes=1)(dx, dp)

        def vjp_batched(x: jax.Array, p: jax.Array, w: jax.Array) -> tuple[jax.Array, jax.Array]:
            # One forward pass, then the pull-back vmapped over the adjoint columns (k, nadj).
            _, pull = jax.vjp(f, x, p)
            return jax.vmap(pull, in_axes=1, out_axes=(1, 1))(w)

        self.jvp = jax.jit(jvp_batched)
        self.vjp = jax.jit(vjp_batched)


class _DerivativeCallback(casadi.Callback):
    """Dense Callback evaluating one of the jitted derivative functions of a wrapper.

    Its inputs and outputs follow CasADi's layout for the derivative being provided, so the
    wrapping ``casadi.Function`` only renames them (see ``JaxCallback.get_jacobian``).
    """

    def __init__(
        self,
        name: str,
        shapes_in: list[tuple[int, int]],
        shapes_out: list[tuple[int, int]],
        evaluate: Callable[[list[np.ndarray]], list[np.ndarray]],
    ) -> None:
        casadi.Callback.__init__(self)
        self._shapes_in = shapes_in
        self._shapes_out = shapes_out
        self._evaluate = evaluate
        self.construct(name, {})

    def get_n_in(self) -> int:
        return len(self._shapes_in)

    def get_n_out(self) -> int:
        return len(self._shapes_out)

    def get_sparsity_in(self, i: int) -> casadi.Sparsity:
        return casadi.Sparsity.dense(*self._shapes_in[i])

    def get_sparsity_out(self, i: int) -> casadi.Sparsity:
        return casadi.Sparsity.dense(*self._shapes_out[i])

    def eval(self, args: list[Any]) -> list[np.ndarray]:
        arrays = [_to_matrix(a, *shape) for a, shape in zip(args, self._shapes_in, strict=True)]
        outs = self._evaluate(arrays)
        return [
            np.asarray(o, dtype=np.float64).reshape(shape)
            for o, shape in zip(outs, self._shapes_out, strict=True)
        ]


class JaxCallback(casadi.Callback):
    """CasADi Callback evaluating a JAX residual ``r = f(x, p)`` with exact JAX derivatives.

    The Callback has inputs ``x`` (n x 1) and ``p`` (m x 1) and output ``r`` (k x 1). It provides
    the full Jacobian (``jax.jacfwd`` w.r.t. x and p) for root finders and constraint Jacobians,
    and forward/reverse directional derivatives for any number of directions (``vmap`` of
    ``jax.jvp`` / ``jax.vjp``) for gradient-based NLP solvers. Derivative Callbacks are created
    on CasADi's request and kept referenced by this object: CasADi does not own Python
    Callbacks, and a collected one makes it segfault. Keep this object alive as long as any
    CasADi Function built from it.

    Example:
        >>> jax.config.update("jax_enable_x64", True)
        >>> cb = JaxCallback("res", lambda x, p: x**2 - p, n=1, m=1)
        >>> x, p = casadi.MX.sym("x"), casadi.MX.sym("p")
        >>> float(casadi.Function("J", [x, p], [casadi.jacobian(cb(x, p), x)])(3.0, 2.0))
        6.0

    Args:
        name: CasADi name of the Callback (a valid identifier).
        f: JAX function ``f(x, p) -> r``; x (n,), p (m,), r (k,), float64. Pure and traceable.
        n: Number of unknowns.
        m: Number of parameters (may be 0).
        k: Number of residuals; inferred from ``jax.eval_shape`` when None, checked otherwise.
        opts: Extra CasADi Callback options.

    Raises:
        RuntimeError: If ``jax_enable_x64`` is off.
        ValueError: If ``f`` does not return a 1-D float64 array of k residuals.
    """

    def __init__(
        self,
        name: str,
        f: ResidualFn,
        n: int,
        m: int,
        *,
        k: int | None = None,
        opts: Mapping[str, Any] | None = None,
    ) -> None:
        _require_x64()
        casadi.Callback.__init__(self)
        self._fns = _JaxFunctions(f, n, m, k)
        self.n, self.m, self.k = self._fns.n, self._fns.m, self._fns.k
        self._derivative_callbacks: list[casadi.Callback] = []
        self.construct(name, dict(opts or {}))

    # --- signature -------------------------------------------------------------------------

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ("x", "p")[i]

    def get_name_out(self, i: int) -> str:
        return "r"

    def get_sparsity_in(self, i: int) -> casadi.Sparsity:
        return casadi.Sparsity.dense((self.n, self.m)[i], 1)

    def get_sparsity_out(self, i: int) -> casadi.Sparsity:
        return casadi.Sparsity.dense(self.k, 1)

    def eval(self, args: list[Any]) -> list[np.ndarray]:
        x = _to_matrix(args[0], self.n, 1)[:, 0]
        p = _to_matrix(args[1], self.m, 1)[:, 0]
        return [np.asarray(self._fns.residual(x, p)).reshape(self.k, 1)]

    # --- derivatives -----------------------------------------------------------------------

    def _wrap(
        self,
        callback: casadi.Callback,
        name: str,
        inames: list[str],
        onames: list[str],
        opts: dict[str, Any],
    ) -> casadi.Function:
        """Keep ``callback`` alive and return it as a Function with CasADi's expected naming."""
        self._derivative_callbacks.append(callback)
        # mx_in() once: a second call makes a new set of symbols, which CasADi reports as free.
        args = callback.mx_in()
        return casadi.Function(name, args, callback.call(args), inames, onames, opts)

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(
        self, name: str, inames: list[str], onames: list[str], opts: dict[str, Any]
    ) -> casadi.Function:
        """Inputs (x, p, nominal r); outputs (dr/dx (k x n), dr/dp (k x m))."""
        n, m, k, fns = self.n, self.m, self.k, self._fns

        def evaluate(a: list[np.ndarray]) -> list[np.ndarray]:
            jx, jp = fns.jacobian(a[0][:, 0], a[1][:, 0])
            return [np.asarray(jx), np.asarray(jp)]

        cb = _DerivativeCallback(
            f"{name}_jax", [(n, 1), (m, 1), (k, 1)], [(k, n), (k, m)], evaluate
        )
        return self._wrap(cb, name, inames, onames, opts)

    def has_forward(self, nfwd: int) -> bool:
        return True

    def get_forward(
        self, nfwd: int, name: str, inames: list[str], onames: list[str], opts: dict[str, Any]
    ) -> casadi.Function:
        """Inputs (x, p, nominal r, seeds dx (n x nfwd), dp (m x nfwd)); output dr (k x nfwd)."""
        n, m, k, fns = self.n, self.m, self.k, self._fns

        def evaluate(a: list[np.ndarray]) -> list[np.ndarray]:
            return [np.asarray(fns.jvp(a[0][:, 0], a[1][:, 0], a[3], a[4]))]

        cb = _DerivativeCallback(
            f"{name}_jax",
            [(n, 1), (m, 1), (k, 1), (n, nfwd), (m, nfwd)],
            [(k, nfwd)],
            evaluate,
        )
        return self._wrap(cb, name, inames, onames, opts)

    def has_reverse(self, nadj: int) -> bool:
        return True

    def get_reverse(
        self, nadj: int, name: str, inames: list[str], onames: list[str], opts: dict[str, Any]
    ) -> casadi.Function:
        """Inputs (x, p, nominal r, seed w (k x nadj)); outputs (w'dr/dx, w'dr/dp) as columns."""
        n, m, k, fns = self.n, self.m, self.k, self._fns

        def evaluate(a: list[np.ndarray]) -> list[np.ndarray]:
            gx, gp = fns.vjp(a[0][:, 0], a[1][:, 0], a[3])
            return [np.asarray(gx), np.asarray(gp)]

        cb = _DerivativeCallback(
            f"{name}_jax", [(n, 1), (m, 1), (k, 1), (k, nadj)], [(n, nadj), (m, nadj)], evaluate
        )
        return self._wrap(cb, name, inames, onames, opts)

    # --- direct numpy access ---------------------------------------------------------------

    def residual(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Evaluate ``f(x, p)`` through the jitted JAX function, shape (k,)."""
        xv = _to_vector(x, self.n, "x")
        pv = _to_vector(p, self.m, "p")
        return np.asarray(self._fns.residual(xv, pv))


def _finish(
    callback: JaxCallback,
    x: Any,
    p: np.ndarray,
    stats: dict[str, Any],
    abstol: float,
) -> RootResult:
    """Package a solve: residual check in JAX, convergence flag, iteration count and status."""
    xv = _to_matrix(x, callback.n, 1)[:, 0]
    r = callback.residual(xv, p)
    norm = float(np.max(np.abs(r), initial=0.0))
    if not np.isfinite(norm):
        norm = float("inf")
    success = bool(stats.get("success", False))
    converged = success and norm <= abstol
    message = str(stats.get("return_status", "unknown"))
    if success and not converged:
        # CasADi's newton reports "success" after a NaN step (singular Jacobian) or when the
        # step norm stalls (abstolStep); say so rather than pass its word on.
        message = (
            f"{message}, but max|r| = {norm:.3g} > abstol = {abstol:.3g}"
            if np.isfinite(norm)
            else f"{message}, but the residual is not finite where it stopped (a singular step)"
        )
    iterations = stats.get("iter_count")
    return RootResult(
        x=xv,
        converged=converged,
        residual_norm=norm,
        iterations=None if iterations is None else int(iterations),
        message=message,
        stats=dict(stats),
    )


class RootSolver:
    """Square solve ``f(x, p) = 0`` for x with a CasADi root finder (built by ``rootfinder``).

    Attributes:
        callback: The JaxCallback wrapping ``f``; keeps the JAX side alive.
        solver: The CasADi rootfinder Function, inputs (x0, p), output x.
        abstol: Tolerance on max |f| used for ``RootResult.converged``.
    """

    def __init__(self, callback: JaxCallback, solver: casadi.Function, abstol: float) -> None:
        self.callback = callback
        self.solver = solver
        self.abstol = abstol

    def __call__(self, x0: np.ndarray, p: np.ndarray) -> RootResult:
        """Solve from the initial guess ``x0`` (n,) at parameters ``p`` (m,).

        Returns:
            A RootResult; non-convergence is reported with ``converged=False``, not raised.
        """
        x0v = _to_vector(x0, self.callback.n, "x0")
        pv = _to_vector(p, self.callback.m, "p")
        x = self.solver(x0v, pv)
        return _finish(self.callback, x, pv, self.solver.stats(), self.abstol)


def rootfinder(
    f: ResidualFn,
    n: int,
    m: int,
    *,
    solver: str = "newton",
    abstol: float = 1e-10,
    max_iter: int = 50,
    options: Mapping[str, Any] | None = None,
    name: str = "residual",
) -> RootSolver:
    """Build a CasADi root finder for the square system ``f(x, p) = 0`` (k = n).

    The JAX function is wrapped once in a JaxCallback; every solve reuses the same jitted
    residual and Jacobian, whatever ``p`` is.

    Args:
        f: JAX function ``f(x, p) -> r``; x (n,), p (m,), r (n,), float64.
        n: Number of unknowns (and residuals).
        m: Number of parameters (may be 0).
        solver: CasADi rootfinder plugin: ``"newton"`` or ``"kinsol"``.
        abstol: Stopping tolerance on max |r| (both plugins use the max-norm with unit scaling).
        max_iter: Maximum number of iterations.
        options: Extra plugin options, merged over the defaults set here.
        name: CasADi name of the residual Callback.

    Returns:
        A RootSolver, called as ``solve(x0, p) -> RootResult``.

    Raises:
        RuntimeError: If ``jax_enable_x64`` is off.
        ValueError: If f is not square.
    """
    callback = JaxCallback(name, f, n, m)
    if callback.k != n:
        raise ValueError(f"rootfinder needs a square system, got {callback.k} residuals for n={n}")
    x = casadi.MX.sym("x", n)
    p = casadi.MX.sym("p", m)
    residual = casadi.Function(f"{name}_fn", [x, p], [callback(x, p)], ["x", "p"], ["r"])
    # No evaluation warnings on stderr ("NaN detected" at every failed step of a search): a
    # solve that ends on a non-finite residual says so in its result's message.
    opts: dict[str, Any] = {
        "abstol": abstol,
        "max_iter": max_iter,
        "error_on_fail": False,
        "show_eval_warnings": False,
    }
    if solver == "kinsol":
        # KINSOL prints a warning for every failed solve; the status is in the result instead.
        opts["disable_internal_warnings"] = True
    opts.update(options or {})
    function = casadi.rootfinder(f"{name}_{solver}", solver, residual, opts)
    return RootSolver(callback, function, abstol)


def _weight_matrix(weights: np.ndarray | None, n: int) -> casadi.DM:
    """Weight as a CasADi matrix: identity, diagonal from a vector (n,), or a full (q, n)."""
    if weights is None:
        return casadi.DM.eye(n)
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim == 1 and w.shape[0] == n:
        return casadi.DM(np.diag(w))
    if w.ndim == 2 and w.shape[1] == n:
        return casadi.DM(w)
    raise ValueError(f"weights must have shape ({n},) or (q, {n}), got {w.shape}")


class LeastSquaresTrimSolver:
    """IPOPT solve of ``min 0.5 ||W (x - x_ref)||^2  s.t.  f(x, p) = 0, lbx <= x <= ubx``.

    Built by ``least_squares_trim``. ``p`` and ``x_ref`` are NLP parameters, so neither changes
    the CasADi graph or re-traces ``f``.

    Attributes:
        callback: The JaxCallback wrapping ``f``.
        solver: The CasADi nlpsol Function.
        abstol: Tolerance on max |f| used for ``RootResult.converged``.
        x_ref: Default reference point, shape (n,).
        lbx: Default lower bounds, shape (n,).
        ubx: Default upper bounds, shape (n,).
    """

    def __init__(
        self,
        callback: JaxCallback,
        solver: casadi.Function,
        abstol: float,
        x_ref: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
    ) -> None:
        self.callback = callback
        self.solver = solver
        self.abstol = abstol
        self.x_ref = x_ref
        self.lbx = lbx
        self.ubx = ubx

    def __call__(
        self,
        x0: np.ndarray,
        p: np.ndarray,
        *,
        x_ref: np.ndarray | None = None,
        lbx: np.ndarray | None = None,
        ubx: np.ndarray | None = None,
    ) -> RootResult:
        """Solve from ``x0`` (n,) at parameters ``p`` (m,).

        Args:
            x0: Initial guess, shape (n,).
            p: Parameters, shape (m,).
            x_ref: Reference point for this solve; the solver's default when None.
            lbx: Lower bounds for this solve; the solver's default when None.
            ubx: Upper bounds for this solve; the solver's default when None.

        Returns:
            A RootResult; an infeasible or unfinished solve gives ``converged=False``.
        """
        n, m = self.callback.n, self.callback.m
        x0v = _to_vector(x0, n, "x0")
        pv = _to_vector(p, m, "p")
        ref = self.x_ref if x_ref is None else _to_vector(x_ref, n, "x_ref")
        lo = self.lbx if lbx is None else _to_vector(lbx, n, "lbx")
        hi = self.ubx if ubx is None else _to_vector(ubx, n, "ubx")
        sol = self.solver(
            x0=x0v,
            p=np.concatenate([pv, ref]),
            lbx=lo,
            ubx=hi,
            lbg=0.0,
            ubg=0.0,
        )
        return _finish(self.callback, sol["x"], pv, self.solver.stats(), self.abstol)


def least_squares_trim(
    f: ResidualFn,
    n: int,
    m: int,
    *,
    weights: np.ndarray | None = None,
    x_ref: np.ndarray | None = None,
    lbx: np.ndarray | None = None,
    ubx: np.ndarray | None = None,
    abstol: float = 1e-10,
    tol: float = 1e-8,
    max_iter: int = 200,
    options: Mapping[str, Any] | None = None,
    name: str = "residual",
) -> LeastSquaresTrimSolver:
    """Build an IPOPT trim for redundant controls: the point nearest ``x_ref`` that zeroes f.

    Solves ``min_x 0.5 ||W (x - x_ref)||^2  s.t.  f(x, p) = 0  and  lbx <= x <= ubx``, for
    tilt-rotor trims with more controls than equations (k < n). It also works for k = n, where
    the cost only picks among multiple roots. The Hessian is limited-memory (L-BFGS): CasADi
    cannot take second derivatives through the JAX Callback.

    Args:
        f: JAX function ``f(x, p) -> r``; x (n,), p (m,), r (k,), float64.
        n: Number of unknowns.
        m: Number of parameters (may be 0).
        weights: W as a vector (n,) (diagonal) or a matrix (q, n); identity when None. Scale it
            so that the entries of W (x - x_ref) are comparable (e.g. 1 / control range).
        x_ref: Default reference point (n,); zeros when None. Can be overridden per solve.
        lbx: Default lower bounds (n,); -inf when None.
        ubx: Default upper bounds (n,); +inf when None.
        abstol: IPOPT ``constr_viol_tol`` and the max |r| tolerance for ``converged``.
        tol: IPOPT overall (scaled) optimality tolerance.
        max_iter: IPOPT iteration limit.
        options: Extra nlpsol/IPOPT options (``"ipopt.xxx"`` keys), merged over the defaults.
        name: CasADi name of the residual Callback.

    Returns:
        A LeastSquaresTrimSolver, called as ``solve(x0, p, *, x_ref, lbx, ubx) -> RootResult``.

    Raises:
        RuntimeError: If ``jax_enable_x64`` is off.
        ValueError: On inconsistent shapes.
    """
    callback = JaxCallback(name, f, n, m)
    w = _weight_matrix(weights, n)
    ref = np.zeros(n) if x_ref is None else _to_vector(x_ref, n, "x_ref")
    lo = np.full(n, -np.inf) if lbx is None else _to_vector(lbx, n, "lbx")
    hi = np.full(n, np.inf) if ubx is None else _to_vector(ubx, n, "ubx")

    x = casadi.MX.sym("x", n)
    # One symbol for (p, x_ref): nlpsol needs a purely symbolic p, and vertcat of MX symbols is not.
    params = casadi.MX.sym("p_xref", m + n)
    p_sym, ref_sym = params[:m], params[m:]
    nlp = {
        "x": x,
        "p": params,
        "f": 0.5 * casadi.sumsqr(casadi.mtimes(w, x - ref_sym)),
        "g": callback(x, p_sym),
    }
    opts: dict[str, Any] = {
        "ipopt.hessian_approximation": "limited-memory",
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": tol,
        "ipopt.constr_viol_tol": abstol,
        "ipopt.max_iter": max_iter,
        "print_time": False,
        "error_on_fail": False,
    }
    opts.update(options or {})
    solver = casadi.nlpsol(f"{name}_ipopt", "ipopt", nlp, opts)
    return LeastSquaresTrimSolver(callback, solver, abstol, ref, lo, hi)


@functools.lru_cache(maxsize=64)
def _jitted_jacobians(
    f: ResidualFn,
) -> Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array]]:
    # Cached per function object: a fresh jax.jacfwd wrapper each call would defeat jit's cache
    # and recompile on every linearisation.
    return jax.jit(jax.jacfwd(f, argnums=(0, 1)))


def jacobians(f: ResidualFn, x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact Jacobians of ``f`` at (x, p) for linearisation, via jitted ``jax.jacfwd``.

    The jitted Jacobian is cached per function object (the last 64), so repeated calls with the
    same ``f`` at new points compile only once.

    Args:
        f: JAX function ``f(x, p) -> r``; x (n,), p (m,), r (k,), float64.
        x: Point, shape (n,).
        p: Parameters, shape (m,).

    Returns:
        ``(dr_dx, dr_dp)`` as numpy arrays of shape (k, n) and (k, m).

    Raises:
        RuntimeError: If ``jax_enable_x64`` is off.
    """
    _require_x64()
    xv = jnp.asarray(x, dtype=jnp.float64)
    pv = jnp.asarray(p, dtype=jnp.float64)
    jx, jp = _jitted_jacobians(f)(xv, pv)
    return np.asarray(jx), np.asarray(jp)
