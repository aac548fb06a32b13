"""Handling-qualities metrics for the SAS/SCAS gain design (numpy/scipy only, no JAX).

- :func:`frequency_response`: complex response of a SISO state-space model.
- :func:`ads33_bandwidth`: ADS-33E-PRF 3.3.2.1 bandwidth and phase delay (w180, the -135 deg and
  +6 dB bandwidths, tau_p).
- :func:`classify_bandwidth`: Level 1/2/3 of a (bandwidth, phase delay) point against the
  boundaries in ``control_design/data/ads33e_prf.toml`` (ADS-33E-PRF 3.3.2.1, 3.3.5.1, 3.4).
- :func:`modal_parameters` and :func:`mode_damping_check`: damping and frequency checks
  (ADS-33E-PRF 3.3.2.2 mid-term damping, 3.3.5.2 yaw).
- :func:`short_period_level`, :func:`dutch_roll_level`, :func:`roll_mode_level` and
  :func:`spiral_level`: MIL-F-8785C airplane-mode items (Tables IV, VI, VII and VIII).
- :func:`load_boundaries`: reads and checks the TOML file.

Verification status. The boundary file marks every number ``verified_secondary``,
``from_memory_unverified`` or ``placeholder_unverified``. No ADS-33 number in it was checked
against the primary document. ``classify_bandwidth(..., strict=True)`` refuses any entry that is
not at least ``verified_secondary``.

Phase convention (see :func:`continuous_phase_deg`). The phase is continuous along the jw axis.
It is built from the poles and zeros, one factor at a time, and anchored at w -> 0+ by the
low-frequency asymptote ``H(s) ~ k0 s^m``: ``phase(0+) = 90 m`` for ``k0 > 0``, and
``90 m - 180`` for ``k0 < 0``. A rate response K/s therefore starts at -90 deg and an
acceleration-like K/s^2 at -180 deg. An unstable real pole ``1/(s - a)`` starts at -180 deg and
rises to -90 deg. A Pade delay starts at 0 deg and falls like ``-w tau``. This is the
textbook/MATLAB Bode convention for continuous phase. A single global ``np.unwrap`` of
``angle(H)`` would need the same anchor, and without it it gets the branch wrong. The reference
note (§3.2) records that this failed in testing.
"""

from __future__ import annotations

import math
import tomllib
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize

__all__ = [
    "DEFAULT_BOUNDARY_FILE",
    "BoundaryFileError",
    "ads33_bandwidth",
    "classify_bandwidth",
    "continuous_phase_deg",
    "dutch_roll_level",
    "frequency_response",
    "load_boundaries",
    "modal_parameters",
    "mode_damping_check",
    "roll_mode_level",
    "short_period_level",
    "spiral_level",
]

DEFAULT_BOUNDARY_FILE = Path(__file__).resolve().parent / "data" / "ads33e_prf.toml"

AXES = ("pitch", "roll", "yaw")
REGIMES = ("hover", "forward")
TASKS = ("tracking", "other")
STATUSES = ("verified_secondary", "from_memory_unverified", "placeholder_unverified")
_LINE_KEYS = ("level1_line_wbw_rad_s_taup_s", "level2_line_wbw_rad_s_taup_s")
_BIG_W = 1e12  # "infinite" bandwidth for the region polygons, rad/s


class BoundaryFileError(ValueError):
    """The boundary TOML file is missing or malformed. The message names the file."""


# ------------------------------------------------------------------------------------------------
# State-space helpers
# ------------------------------------------------------------------------------------------------


def _siso(a, b, c, d):
    a = np.atleast_2d(np.asarray(a, dtype=float))
    n = a.shape[0]
    if a.shape != (n, n):
        raise ValueError(f"A must be square, got shape {a.shape}")
    b = np.asarray(b, dtype=float).reshape(n, -1)
    c = np.asarray(c, dtype=float).reshape(-1, n)
    d = np.asarray(d, dtype=float).reshape(c.shape[0], b.shape[1])
    if b.shape[1] != 1 or c.shape[0] != 1:
        raise ValueError(f"SISO system expected, got {c.shape[0]} outputs x {b.shape[1]} inputs")
    return a, b, c, d


def _modal_response(a, b, c, d, w: np.ndarray, rtol: float = 1e-7) -> np.ndarray | None:
    """Fast path: H(jw) = sum_k r_k / (jw - p_k) from one eigen-decomposition (O(n) per
    frequency instead of a solve). Returns None when A is not safely diagonalisable, judged by
    checking the residue sum against direct solves at a few frequencies."""
    n = a.shape[0]
    try:
        poles, v = np.linalg.eig(a)
        vb = np.linalg.solve(v, b[:, 0].astype(complex))
    except np.linalg.LinAlgError:
        return None
    res = (c[0] @ v) * vb
    if not np.all(np.isfinite(res)):
        return None
    probe = w[np.linspace(0, w.size - 1, min(5, w.size)).astype(int)]
    eye = np.eye(n)
    for wk in probe:
        try:
            direct = c[0] @ np.linalg.solve(1j * wk * eye - a, b[:, 0].astype(complex))
        except np.linalg.LinAlgError:
            return None
        fast = np.sum(res / (1j * wk - poles))
        if abs(fast - direct) > rtol * max(abs(direct), 1e-12) + 1e-14:
            return None
    with np.errstate(divide="ignore", invalid="ignore"):
        out = (1.0 / (1j * w[:, None] - poles[None, :])) @ res + d[0, 0]
    return np.where(np.isfinite(out), out, complex(np.inf, 0.0))


def frequency_response(a, b, c, d, w, *, chunk: int = 512) -> np.ndarray:
    """Complex response ``H(jw) = C (jwI - A)^-1 B + D`` of a SISO state-space model.

    Where A is safely diagonalisable (checked against direct solves at a few frequencies) the
    response is summed from its modal residues, O(n) per frequency. Otherwise A is reduced to
    upper-Hessenberg form (``A = Q H Q^T``) and ``(jw I - H) x = Q^T B`` is solved for each
    frequency, in batches of ``chunk``; this is exact for defective or ill-conditioned A
    (repeated poles, Pade chains), where an eigen-decomposition is not.

    Parameters
    ----------
    a, b, c, d : array_like
        State-space matrices, (n, n), (n, 1), (1, n) and (1, 1).
    w : array_like
        Frequencies, rad/s (any shape; the result has the same shape).

    Returns
    -------
    numpy.ndarray of complex
        ``H(jw)``. At a frequency that is exactly a pole, the solve is singular and the value is
        ``inf``.
    """
    a, b, c, d = _siso(a, b, c, d)
    w = np.asarray(w, dtype=float)
    flat = w.reshape(-1)
    n = a.shape[0]
    if n == 0:
        return np.full(w.shape, complex(d[0, 0]))
    modal = _modal_response(a, b, c, d, flat)
    if modal is not None:
        return modal.reshape(w.shape)
    h, q = scipy.linalg.hessenberg(a, calc_q=True)
    bq = (q.T @ b)[:, 0].astype(complex)
    cq = (c @ q)[0].astype(complex)
    out = np.empty(flat.shape, dtype=complex)
    eye = np.eye(n)
    for start in range(0, flat.size, chunk):
        ws = flat[start : start + chunk]
        mats = 1j * ws[:, None, None] * eye - h[None, :, :]
        try:
            x = np.linalg.solve(mats, np.broadcast_to(bq, (ws.size, n))[..., None])[..., 0]
            out[start : start + ws.size] = x @ cq + d[0, 0]
        except np.linalg.LinAlgError:  # a frequency sits exactly on a pole: go one by one
            for k, wk in enumerate(ws):
                try:
                    xk = np.linalg.solve(1j * wk * eye - h, bq)
                    out[start + k] = cq @ xk + d[0, 0]
                except np.linalg.LinAlgError:
                    out[start + k] = complex(np.inf, 0.0)
    return out.reshape(w.shape)


def _poles_zeros_gain(a, b, c, d):
    """Poles, finite transmission zeros and high-frequency gain k_inf of a SISO system:
    ``H(s) = k_inf prod(s - z) / prod(s - p)``."""
    n = a.shape[0]
    poles = np.linalg.eigvals(a) if n else np.empty(0, complex)
    # Rosenbrock pencil [[A, B], [C, D]] - s [[I, 0], [0, 0]]. It is diagonally balanced first:
    # without balancing, QZ returned wrong zeros for a 10th-order Pade chain in companion form.
    m_mat = np.block([[a, b], [c, d]])
    m_bal, _ = scipy.linalg.matrix_balance(m_mat, permute=False, separate=True)
    n_bal = np.zeros_like(m_mat)
    n_bal[:n, :n] = np.eye(n)  # diag(s)^-1 N diag(s) = N for this block structure
    with np.errstate(all="ignore"):
        alpha, beta = scipy.linalg.eigvals(m_bal, n_bal, homogeneous_eigvals=True)
    scale = max(1.0, float(np.max(np.abs(poles))) if n else 1.0)
    finite = np.abs(beta) > 1e-10 * np.maximum(np.abs(alpha), 1e-300)
    zeros = alpha[finite] / beta[finite]
    zeros = zeros[np.abs(zeros) < 1e8 * scale]
    if np.all(np.abs(c) == 0) and d[0, 0] == 0:
        return poles, np.empty(0, complex), 0.0
    # k_inf from H at a test point off the pole/zero set
    s0 = complex(0.37 * scale, 1.3 * scale)
    h0 = complex((c @ np.linalg.solve(s0 * np.eye(n) - a, b) + d)[0, 0]) if n else complex(d[0, 0])
    k_inf = h0 * np.prod(s0 - poles) / np.prod(s0 - zeros)
    return poles, zeros, float(k_inf.real)


def _factor_angle_deg(w, r):
    """Continuous angle (deg) of ``(jw - r)`` for w >= 0, for each root r (rows) and w (cols)."""
    r = np.asarray(r, dtype=complex)[:, None]
    sigma, wd = r.real, r.imag
    w = np.asarray(w, dtype=float)[None, :]
    # LHP and imaginary axis: (-90, 90]. The +0.0 turns -0.0 into 0.0 (no branch flip at w = wd).
    stable = np.degrees(np.arctan2(w - wd, -sigma + 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        unstable = 180.0 - np.degrees(np.arctan((w - wd) / sigma))  # RHP: (90, 270)
    return np.where(sigma > 0, unstable, stable)


class _PhaseModel:
    """Continuous phase of H(jw) from its poles and zeros (see the module docstring)."""

    def __init__(self, a, b, c, d):
        poles, zeros, k_inf = _poles_zeros_gain(a, b, c, d)
        if k_inf == 0.0:
            raise ValueError("the transfer function is identically zero")
        scale = max(1.0, float(np.max(np.abs(np.concatenate([poles, zeros])), initial=0.0)))
        tol = 1e-8 * scale
        p0 = np.abs(poles) <= tol
        z0 = np.abs(zeros) <= tol
        self.poles, self.zeros = poles[~p0], zeros[~z0]
        self.m = int(np.count_nonzero(z0)) - int(np.count_nonzero(p0))
        k0 = k_inf * np.prod(-self.zeros) / np.prod(-self.poles)
        self.anchor = 90.0 * self.m - (180.0 if k0.real < 0 else 0.0)
        self._p_ref = _factor_angle_deg([0.0], self.poles)[:, 0]
        self._z_ref = _factor_angle_deg([0.0], self.zeros)[:, 0]
        self.roots = np.concatenate([poles, zeros])

    def __call__(self, w) -> np.ndarray:
        w = np.atleast_1d(np.asarray(w, dtype=float))
        ph = np.full(w.shape, self.anchor)
        if self.zeros.size:
            ph += np.sum(_factor_angle_deg(w, self.zeros) - self._z_ref[:, None], axis=0)
        if self.poles.size:
            ph -= np.sum(_factor_angle_deg(w, self.poles) - self._p_ref[:, None], axis=0)
        return ph


def continuous_phase_deg(a, b, c, d, w) -> np.ndarray:
    """Continuous (unwrapped) phase of a SISO system in degrees at frequencies ``w`` (rad/s).

    The phase is the sum of per-factor continuous angles of the poles and zeros. It is anchored at
    w -> 0+ by the low-frequency asymptote ``k0 s^m`` (the module docstring gives the
    convention). The result agrees with ``angle(frequency_response(...))`` modulo 360 deg; the
    tests check this.
    """
    a, b, c, d = _siso(a, b, c, d)
    return _PhaseModel(a, b, c, d)(w)


# ------------------------------------------------------------------------------------------------
# ADS-33E-PRF 3.3.2.1 bandwidth and phase delay
# ------------------------------------------------------------------------------------------------


def _downward_crossing(fun, w, y, level):
    """First frequency where ``y`` falls through ``level`` (refined with brentq on ``fun``).

    Returns 0.0 if ``y`` is at or below ``level`` over the whole grid, and inf if it never falls
    through ``level``.
    """
    above = y > level
    if not np.any(above):
        return 0.0
    idx = np.nonzero(above[:-1] & ~above[1:])[0]
    if idx.size == 0:
        return math.inf
    i = int(idx[0])
    lo, hi = w[i], w[i + 1]

    def f(x):
        return float(fun(np.exp(x))[0]) - level

    if f(math.log(hi)) == 0.0:
        return float(hi)
    return float(np.exp(scipy.optimize.brentq(f, math.log(lo), math.log(hi), xtol=1e-13)))


def _gain_crossing_below(gain_db, grid, grid_db, w180, target):
    """Highest frequency below ``w180`` where the gain falls through ``target`` dB.

    Returns 0.0 if the gain is below ``target`` over the whole grid below ``w180``.
    """
    below = grid < w180
    pts = np.append(grid[below], w180)
    vals = np.append(grid_db[below], gain_db(w180)[0]) - target
    idx = np.nonzero(vals[:-1] >= 0.0)[0]
    if idx.size == 0:
        return 0.0
    i = int(idx[-1])

    def f(x):
        return float(gain_db(np.exp(x))[0]) - target

    if vals[i] == 0.0:
        return float(pts[i])
    return float(
        np.exp(scipy.optimize.brentq(f, math.log(pts[i]), math.log(pts[i + 1]), xtol=1e-13))
    )


def _default_grid(roots):
    mags = np.abs(roots[np.abs(roots) > 0]) if roots.size else np.empty(0)
    lo = min(1e-3, 0.01 * float(mags.min())) if mags.size else 1e-3
    hi = max(1e3, 100.0 * float(mags.max())) if mags.size else 1e3
    npts = int(400 * math.log10(hi / lo)) + 1
    return np.logspace(math.log10(lo), math.log10(hi), npts)


def ads33_bandwidth(a, b, c, d, response_type: str = "rate", w=None) -> dict[str, Any]:
    """ADS-33E-PRF 3.3.2.1 bandwidth and phase delay of an attitude-to-controller response.

    The definitions (ADS-33E-PRF 3.3.2.1, the same as ADS-33C):

    - ``w180``: the frequency where the phase is -180 deg. Here it is the first frequency where
      the continuous phase falls through -180 deg.
    - ``wbw_phase``: where the phase falls through -135 deg (45 deg phase margin).
    - ``wbw_gain``: where the gain is ``gain(w180) + 6 dB`` (6 dB gain margin). Here it is the
      crossing nearest below ``w180``.
    - ``wbw``: ``min(wbw_gain, wbw_phase)`` for rate-response types, and ``wbw_phase`` for
      attitude-command (ACAH) types.
    - ``tau_p = -(phase(2 w180) + 180) / (57.3 * 2 w180)``: phase in deg, tau_p in s (57.3 is
      computed exactly as 180/pi).

    Edge cases:

    - No -180 deg crossing: ``w180 = inf``, ``tau_p = 0`` and ``wbw_gain = inf``. The bandwidth is
      then phase-limited.
    - No -135 deg crossing either: ``wbw_phase = inf``.
    - Phase already at or below -135 deg (-180 deg) at the lowest frequency and never above it:
      the crossing is reported as 0.0. When ``w180 = 0``, ``tau_p`` is NaN.
    - ``tau_p`` can be negative if the phase rises between w180 and 2 w180. It is returned as
      computed.

    The system should be the attitude response to the cockpit controller, not the rate response.
    The crossings are bracketed on ``w`` (default: a log grid wide enough for all poles and zeros)
    and then refined with Brent's method on the exact pole/zero phase and gain.

    Returns
    -------
    dict
        ``w180``, ``wbw_phase``, ``wbw_gain``, ``wbw`` (rad/s), ``tau_p`` (s), ``gain_w180_db``,
        ``phase_2w180_deg``, ``response_type``, and the flags ``gain_limited``
        (``wbw_gain < wbw_phase``) and ``pio_prone``. For an attitude response,
        ``wbw_gain < wbw_phase`` is what ADS-33E-PRF 3.3.2.1 calls potentially PIO-prone; that
        wording is from memory (the project's research notes, shared/reference/control_design.md
        §3.2, outside this repository). ``pio_prone`` is set on that condition for both
        response types.
    """
    if response_type not in ("rate", "attitude"):
        raise ValueError(f"response_type must be 'rate' or 'attitude', got {response_type!r}")
    a, b, c, d = _siso(a, b, c, d)
    model = _PhaseModel(a, b, c, d)
    grid = _default_grid(model.roots) if w is None else np.sort(np.asarray(w, dtype=float))
    if grid.size < 2 or grid[0] <= 0:
        raise ValueError("w must hold at least two positive frequencies")
    phase = model(grid)
    phase_fun = model
    h_grid = frequency_response(a, b, c, d, grid)
    ref = np.degrees(np.angle(h_grid))
    if np.max(np.abs((phase - ref + 180.0) % 360.0 - 180.0)) > 1e-3:
        warnings.warn(
            "pole/zero phase disagrees with the frequency response (ill-conditioned model?): "
            "using the unwrapped numerical phase anchored at the lowest frequency",
            RuntimeWarning,
            stacklevel=2,
        )
        unwrapped = np.degrees(np.unwrap(np.radians(ref)))
        unwrapped += 360.0 * np.round((phase[0] - unwrapped[0]) / 360.0)
        log_grid = np.log(grid)

        def phase_fun(x):
            return np.interp(np.log(np.atleast_1d(x)), log_grid, unwrapped)

        phase = unwrapped

    def gain_db(x):
        return 20.0 * np.log10(np.abs(frequency_response(a, b, c, d, np.atleast_1d(x))))

    w180 = _downward_crossing(phase_fun, grid, phase, -180.0)
    wbw_phase = _downward_crossing(phase_fun, grid, phase, -135.0)
    if math.isinf(w180):
        tau_p, g180, ph2, wbw_gain = 0.0, math.nan, math.nan, math.inf
    elif w180 == 0.0:
        tau_p, g180, ph2, wbw_gain = math.nan, math.nan, math.nan, 0.0
    else:
        ph2 = float(phase_fun(2.0 * w180)[0])
        tau_p = -math.radians(ph2 + 180.0) / (2.0 * w180)
        g180 = float(gain_db(w180)[0])
        grid_db = 20.0 * np.log10(np.abs(h_grid))
        wbw_gain = _gain_crossing_below(gain_db, grid, grid_db, w180, g180 + 6.0)
    wbw = min(wbw_gain, wbw_phase) if response_type == "rate" else wbw_phase
    gain_limited = bool(wbw_gain < wbw_phase)
    return {
        "w180": float(w180),
        "wbw_phase": float(wbw_phase),
        "wbw_gain": float(wbw_gain),
        "wbw": float(wbw),
        "tau_p": float(tau_p),
        "gain_w180_db": float(g180),
        "phase_2w180_deg": float(ph2),
        "response_type": response_type,
        "gain_limited": gain_limited,
        "pio_prone": gain_limited,
    }


# ------------------------------------------------------------------------------------------------
# Boundary file
# ------------------------------------------------------------------------------------------------


def _check_line(line, where):
    if not isinstance(line, list) or len(line) < 2:
        raise ValueError(f"{where}: need a list of at least two [wbw, tau_p] vertices")
    pts = []
    for v in line:
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, int | float) for x in v)):
            raise ValueError(f"{where}: vertex {v!r} is not a [wbw_rad_s, tau_p_s] pair")
        pts.append((float(v[0]), float(v[1])))
    arr = np.array(pts)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{where}: vertices must be finite and non-negative")
    if arr[0, 1] != 0.0:
        raise ValueError(f"{where}: the first vertex must lie on tau_p = 0")
    if np.any(np.diff(arr[:, 0]) < 0) or np.any(np.diff(arr[:, 1]) < 0):
        raise ValueError(f"{where}: bandwidth and phase delay must be non-decreasing")
    return arr


def _region_polygon(line: np.ndarray) -> np.ndarray:
    """Closed polygon of the Level region right of / below the polyline."""
    first, last = line[0], line[-1]
    return np.vstack([[first[0], -1.0], line, [_BIG_W, last[1]], [_BIG_W, -1.0]])


def _in_polygon(x: float, y: float, poly: np.ndarray, tol: float = 1e-12) -> bool:
    """Ray-casting point-in-polygon test, with points on an edge counted as inside."""
    n = len(poly)
    inside = False
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        # on the segment?
        cross = (x2 - x1) * (y - y1) - (y2 - y1) * (x - x1)
        seg = math.hypot(x2 - x1, y2 - y1)
        if (
            abs(cross) <= tol * max(1.0, seg) * max(1.0, abs(x), abs(y))
            and min(x1, x2) - tol <= x <= max(x1, x2) + tol
            and min(y1, y2) - tol <= y <= max(y1, y2) + tol
        ):
            return True
        if (y1 > y) != (y2 > y):
            x_int = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < x_int:
                inside = not inside
    return inside


def load_boundaries(path: str | Path | None = None) -> dict[str, Any]:
    """Read and check the handling-qualities boundary file.

    Parameters
    ----------
    path : str or Path, optional
        The TOML file. The default is ``control_design/data/ads33e_prf.toml``.

    Returns
    -------
    dict
        The parsed TOML. Each ``bandwidth.<regime>.<axis>.<task>`` table also gets
        ``level1_line`` and ``level2_line``, the vertices as (k, 2) float arrays.

    Raises
    ------
    BoundaryFileError
        The file is missing, is not valid TOML, or a bandwidth entry is malformed: an unknown
        ``status``, a missing Level line, a line that is not monotone or does not start on
        tau_p = 0, or a Level-1 region that is not inside the Level-2 region. The message names
        the file and the entry.
    """
    p = Path(path) if path is not None else DEFAULT_BOUNDARY_FILE
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise BoundaryFileError(f"handling-qualities boundary file not found: {p}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise BoundaryFileError(
            f"handling-qualities boundary file {p} is not valid TOML: {exc}"
        ) from exc
    bw = data.get("bandwidth")
    if not isinstance(bw, dict) or not bw:
        raise BoundaryFileError(f"{p}: no [bandwidth.<regime>.<axis>.<task>] tables")
    for regime, axes in bw.items():
        for axis, tasks in axes.items() if isinstance(axes, dict) else []:
            for task, entry in tasks.items() if isinstance(tasks, dict) else []:
                where = f"{p}: [bandwidth.{regime}.{axis}.{task}]"
                if not isinstance(entry, dict):
                    raise BoundaryFileError(f"{where} is not a table")
                if entry.get("status") not in STATUSES:
                    raise BoundaryFileError(
                        f"{where}: status {entry.get('status')!r} is not one of {STATUSES}"
                    )
                try:
                    lines = [_check_line(entry.get(k), f"{where} {k}") for k in _LINE_KEYS]
                except ValueError as exc:
                    raise BoundaryFileError(str(exc)) from exc
                poly2 = _region_polygon(lines[1])
                if not all(_in_polygon(x, y, poly2) for x, y in lines[0]):
                    raise BoundaryFileError(f"{where}: the Level-1 region is not inside Level 2")
                entry["level1_line"], entry["level2_line"] = lines
    return data


_DEFAULT_CACHE: dict[str, Any] = {}


def _boundaries(boundaries):
    if boundaries is not None:
        return boundaries
    if "data" not in _DEFAULT_CACHE:
        _DEFAULT_CACHE["data"] = load_boundaries()
    return _DEFAULT_CACHE["data"]


def classify_bandwidth(
    axis: str,
    regime: str,
    wbw: float,
    tau_p: float,
    task: str = "tracking",
    *,
    boundaries: dict[str, Any] | None = None,
    strict: bool = False,
) -> int:
    """Level (1, 2 or 3) of an ADS-33 bandwidth / phase-delay point.

    ADS-33E-PRF 3.3.2.1 (hover/low-speed pitch and roll, Fig. 3), 3.3.5.1 (hover yaw) and 3.4
    (forward flight). The point is tested for inclusion in the Level-1 and Level-2 regions of
    ``bandwidth.<regime>.<axis>.<task>`` with a point-in-polygon test. Points on a boundary count
    as the better Level. A negative ``tau_p`` is treated as 0, ``wbw = inf`` as a very large
    bandwidth, and NaN in either value gives Level 3.

    Parameters
    ----------
    axis : {"pitch", "roll", "yaw"}
    regime : {"hover", "forward"}
        Hover and low speed (3.3) or forward flight (3.4).
    wbw : float
        Bandwidth, rad/s (``ads33_bandwidth(...)["wbw"]``).
    tau_p : float
        Phase delay, s.
    task : {"tracking", "other"}
        Target acquisition and tracking (forward-flight yaw: air combat), or all other MTEs.
    boundaries : dict, optional
        From :func:`load_boundaries`. The default is the packaged file.
    strict : bool
        If true, raise ``ValueError`` unless the entry's status is ``verified_secondary``.
    """
    for name, val, allowed in (
        ("axis", axis, AXES),
        ("regime", regime, REGIMES),
        ("task", task, TASKS),
    ):
        if val not in allowed:
            raise ValueError(f"{name} must be one of {allowed}, got {val!r}")
    data = _boundaries(boundaries)
    try:
        entry = data["bandwidth"][regime][axis][task]
    except KeyError as exc:
        raise KeyError(f"no boundary for bandwidth.{regime}.{axis}.{task}") from exc
    if strict and entry["status"] != "verified_secondary":
        raise ValueError(
            f"bandwidth.{regime}.{axis}.{task} has status {entry['status']!r} (not verified)"
        )
    wbw, tau_p = float(wbw), float(tau_p)
    if math.isnan(wbw) or math.isnan(tau_p):
        return 3
    x = min(wbw, _BIG_W / 10) if wbw >= 0 else -1.0
    y = max(tau_p, 0.0)
    for level, key in ((1, "level1_line"), (2, "level2_line")):
        line = entry.get(key)
        if line is None:
            line = _check_line(entry[f"level{level}_line_wbw_rad_s_taup_s"], key)
        if _in_polygon(x, y, _region_polygon(np.asarray(line, dtype=float))):
            return level
    return 3


# ------------------------------------------------------------------------------------------------
# Modes and damping
# ------------------------------------------------------------------------------------------------


def modal_parameters(poles: Sequence[complex]) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequency ``wn = |p|`` (rad/s) and damping ``zeta = -Re(p) / |p|`` of each pole.

    An unstable pole has a negative zeta. A real pole has ``zeta = +1`` (stable) or ``-1``
    (unstable). A pole at the origin has ``wn = 0`` and ``zeta = 1``.
    """
    p = np.asarray(poles, dtype=complex).reshape(-1)
    wn = np.abs(p)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(wn > 0, -p.real / np.where(wn > 0, wn, 1.0), 1.0)
    return wn, zeta


def mode_damping_check(
    poles: Sequence[complex],
    zeta_min: float,
    wn_min: float = 0.0,
    *,
    zeta_wn_min: float = 0.0,
    applies_above_wn: float = 0.0,
    oscillatory_only: bool = True,
) -> dict[str, Any]:
    """Check that every (oscillatory) mode has ``zeta >= zeta_min``, ``wn >= wn_min`` and
    ``zeta*wn >= zeta_wn_min``.

    ADS-33E-PRF 3.3.2.2 (mid-term pitch/roll, Level 1 zeta >= 0.35 from memory) and 3.3.5.2 (yaw,
    zeta >= 0.19 for oscillations above 0.5 rad/s) use ``applies_above_wn``. MIL-F-8785C
    3.3.1.1, Table VI (Dutch roll) uses all three limits. Only poles with a positive imaginary
    part are checked (one per conjugate pair), unless ``oscillatory_only`` is false. Modes with
    ``wn <= applies_above_wn`` are skipped.

    Returns
    -------
    dict
        ``passed`` (bool); ``modes``, a list of dicts (``pole``, ``wn``, ``zeta``, ``ok``) for the
        checked modes; ``failing``, the poles that fail; ``worst_zeta`` (NaN if no mode is
        checked).
    """
    p = np.asarray(poles, dtype=complex).reshape(-1)
    wn, zeta = modal_parameters(p)
    osc = p.imag > 1e-12 * np.maximum(wn, 1.0)
    sel = (osc if oscillatory_only else np.ones(p.size, bool)) & (wn > applies_above_wn)
    modes = []
    for pk, wk, zk in zip(p[sel], wn[sel], zeta[sel], strict=True):
        ok = bool(zk >= zeta_min and wk >= wn_min and zk * wk >= zeta_wn_min)
        modes.append({"pole": complex(pk), "wn": float(wk), "zeta": float(zk), "ok": ok})
    return {
        "passed": all(m["ok"] for m in modes),
        "modes": modes,
        "failing": [m["pole"] for m in modes if not m["ok"]],
        "worst_zeta": float(min((m["zeta"] for m in modes), default=math.nan)),
    }


# ------------------------------------------------------------------------------------------------
# MIL-F-8785C airplane-mode items (verified_secondary; see the TOML)
# ------------------------------------------------------------------------------------------------


def _class_group(category: str, aircraft_class: str) -> str:
    cat, cls = category.upper(), aircraft_class.upper()
    if cat not in ("A", "B", "C"):
        raise ValueError(f"category must be 'A', 'B' or 'C', got {category!r}")
    if cls not in ("I", "II", "II-L", "II-C", "III", "IV"):
        raise ValueError(
            f"aircraft_class must be I, II, II-L, II-C, III or IV, got {aircraft_class!r}"
        )
    if cat == "B":
        return "cat_b_all"
    if cat == "A":
        return "cat_a_class_i_iv" if cls in ("I", "IV") else "cat_a_class_ii_iii"
    # Category C: Class II splits into carrier-based (II-C) and land-based (II-L); plain II -> II-L
    return "cat_c_class_i_iic_iv" if cls in ("I", "II-C", "IV") else "cat_c_class_iil_iii"


def short_period_level(zeta: float, category: str = "A", *, boundaries=None) -> int:
    """MIL-F-8785C 3.2.2.1.2, Table IV: short-period damping Level (1, 2, 3, or 4 = worse than 3).

    Level 1 is 0.35 <= zeta <= 1.30 for Categories A and C (0.30..2.00 for B).
    """
    data = _boundaries(boundaries)["milf8785c"]["short_period_damping"]
    t = data["cat_b"] if category.upper() == "B" else data["cat_a_c"]
    if t["level1_zeta_min"] <= zeta <= t["level1_zeta_max"]:
        return 1
    if t["level2_zeta_min"] <= zeta <= t["level2_zeta_max"]:
        return 2
    return 3 if zeta >= t["level3_zeta_min"] else 4


def dutch_roll_level(
    zeta: float, wn: float, category: str = "A", aircraft_class: str = "II", *, boundaries=None
) -> int:
    """MIL-F-8785C 3.3.1.1, Table VI: Dutch-roll Level (1, 2, 3, or 4 = worse than 3).

    Class II, Category A, Level 1: zeta >= 0.19, zeta*wn >= 0.35 rad/s, wn >= 0.4 rad/s. The
    zeta*wn increase for ``wn^2 |phi/beta| > 20`` is not applied.
    """
    data = _boundaries(boundaries)["milf8785c"]["dutch_roll"]
    group = _class_group(category, aircraft_class)
    rows = [data["level1"][group], data["level2"]["all"], data["level3"]["all"]]
    for level, r in enumerate(rows, start=1):
        if (
            zeta >= r["zeta_min"]
            and zeta * wn >= r["zeta_wn_min_rad_s"]
            and wn >= r["wn_min_rad_s"]
        ):
            return level
    return 4


def roll_mode_level(
    tau_r: float, category: str = "A", aircraft_class: str = "II", *, boundaries=None
) -> int:
    """MIL-F-8785C 3.3.1.2, Table VII: roll-mode time constant Level (1, 2, 3, or 4).

    Class II, Category A: tau_R <= 1.4 s (Level 1), 3.0 s (Level 2), 10 s (Level 3).
    """
    limits = _boundaries(boundaries)["milf8785c"]["roll_mode_time_constant_max_s"][
        _class_group(category, aircraft_class)
    ]
    for level, lim in enumerate(limits, start=1):
        if 0.0 <= tau_r <= lim:
            return level
    return 4


def spiral_level(time_to_double_s: float, category: str = "A", *, boundaries=None) -> int:
    """MIL-F-8785C 3.3.1.3, Table VIII: spiral Level from the time to double bank angle.

    A stable spiral has no doubling time: pass ``inf``. The result is 1, 2, 3, or 4 (worse than 3).
    """
    data = _boundaries(boundaries)["milf8785c"]["spiral_time_to_double_min_s"]
    limits = data["cat_b"] if category.upper() == "B" else data["cat_a_c"]
    for level, lim in enumerate(limits, start=1):
        if time_to_double_s >= lim:
            return level
    return 4
