"""Linearisation of the trimmed XV-15 model to a python-control state-space system.

States: body velocities and rates, Euler angles, rotor flap (coning, tilt) and rates, inflow,
rotor speed, engine powers, governor integrator, actuators (swashplate and surfaces). Inputs:
the four normalised pilot controls. Jacobians come from ``jax.jacfwd`` on the rotor-averaged
model in float64 (no finite differences); a test checks them against central differences.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from control_design.trim import N_AVERAGE, TrimResult, _in_x64, free_air, trim_mass
from xv15gym.model.aircraft import derivatives
from xv15gym.model.frames import euler_from_quat, quat_from_euler
from xv15gym.model.params import Params
from xv15gym.model.pytree import replace

STATE_NAMES = (
    ["u", "v", "w", "p", "q", "r", "phi", "theta", "psi"]
    + [f"{b}_{s}" for s in ("l", "r") for b in ("beta0", "beta1c", "beta1s")]
    + [f"{b}dot_{s}" for s in ("l", "r") for b in ("beta0", "beta1c", "beta1s")]
    + [f"{b}_{s}" for s in ("l", "r") for b in ("lam0", "lam1c", "lam1s")]
    + ["rotor_speed", "power_l", "power_r", "gov_integral"]
    + [f"{a}_{s}" for s in ("l", "r") for a in ("theta0_act", "a1_act", "b1_act")]
    + ["elevator_act", "aileron_act", "rudder_act"]
)
INPUT_NAMES = ["long_stick", "lat_stick", "pedal", "collective"]
OUTPUT_NAMES = ["u", "v", "w", "p", "q", "r", "phi", "theta", "psi", "rotor_speed"]


def _pack(x, euler: jnp.ndarray) -> jnp.ndarray:
    """The reduced state vector (order of STATE_NAMES) of a State, or of its derivative with
    ``euler`` holding the Euler-angle rates."""
    return jnp.concatenate(
        [
            x.vel_body,
            x.omega_body,
            euler,
            x.beta.reshape(-1),
            x.beta_dot.reshape(-1),
            x.lam.reshape(-1),
            jnp.atleast_1d(x.rotor_speed),
            x.engine_power,
            jnp.atleast_1d(x.gov_integral),
            x.swash.reshape(-1),
            x.surfaces,
        ]
    )


def _unpack(x0, xr):
    return replace(
        x0,
        vel_body=xr[0:3],
        omega_body=xr[3:6],
        quat=quat_from_euler(xr[6], xr[7], xr[8]),
        beta=xr[9:15].reshape(2, 3),
        beta_dot=xr[15:21].reshape(2, 3),
        lam=xr[21:27].reshape(2, 3),
        rotor_speed=xr[27],
        engine_power=xr[28:30],
        gov_integral=xr[30],
        swash=xr[31:37].reshape(2, 3),
        surfaces=xr[37:40],
    )


def _reduced(p: Params, x0, c0, xr, ur):
    """Reduced-state derivative and body specific force at (xr, ur) about the base (x0, c0)."""
    x = _unpack(x0, xr)
    c = replace(c0, long_stick=ur[0], lat_stick=ur[1], pedal=ur[2], collective=ur[3])
    env = free_air(xr.dtype)
    dx, out = derivatives(p, x, c, env, jnp.zeros(3, xr.dtype), n_average=N_AVERAGE)
    ph, th = xr[6], xr[7]
    pq, qq, rq = xr[3], xr[4], xr[5]
    # Euler-angle kinematics (Stevens, Lewis & Johnson eq. 1.4-4).
    e_dot = jnp.stack(
        [
            pq + jnp.tan(th) * (qq * jnp.sin(ph) + rq * jnp.cos(ph)),
            qq * jnp.cos(ph) - rq * jnp.sin(ph),
            (qq * jnp.sin(ph) + rq * jnp.cos(ph)) / jnp.cos(th),
        ]
    )
    return _pack(dx, e_dot), out.accel_body


# One compiled Jacobian for every trim: the base state, controls and parameters are arguments.
_jacobians = jax.jit(jax.jacfwd(_reduced, argnums=(3, 4)))


def _base(params: Params, trim: TrimResult):
    # The trim's own weight (the state was trimmed at it), not necessarily the file's.
    p = replace(params, mass=jnp.asarray(trim_mass(params, trim.condition), jnp.float64))
    x0, c0 = trim.state, trim.controls
    u0 = jnp.stack([c0.long_stick, c0.lat_stick, c0.pedal, c0.collective])
    return p, x0, c0, _pack(x0, euler_from_quat(x0.quat)), u0


@_in_x64
def reduced_model(params: Params, trim: TrimResult):
    """f(xr, ur) -> xr_dot of the reduced state about a trim (float64, rotor-averaged)."""
    p, x0, c0, xr0, u0 = _base(params, trim)
    return (lambda xr, ur: _reduced(p, x0, c0, xr, ur)[0]), xr0, u0


@_in_x64
def linearize(params: Params, trim: TrimResult):
    """A, B matrices at a trim (numpy) and the operating point."""
    a, b, _, _, x0, u0 = linearize_with_accel(params, trim)
    return a, b, x0, u0


@_in_x64
def linearize_with_accel(params: Params, trim: TrimResult):
    """A, B and the body specific-force rows C_acc (3, n), D_acc (3, m) at a trim (numpy), with
    the operating point."""
    p, x0, c0, xr0, u0 = _base(params, trim)
    (a, b), (ca, da) = _jacobians(p, x0, c0, xr0, u0)
    return (
        np.asarray(a),
        np.asarray(b),
        np.asarray(ca),
        np.asarray(da),
        np.asarray(xr0),
        np.asarray(u0),
    )


def to_statespace(a: np.ndarray, b: np.ndarray, name: str = "xv15"):
    """python-control ``ss`` with named states, inputs and outputs."""
    import control as ct

    idx = [STATE_NAMES.index(n) for n in OUTPUT_NAMES]
    c = np.zeros((len(idx), a.shape[0]))
    c[np.arange(len(idx)), idx] = 1.0
    d = np.zeros((len(idx), b.shape[1]))
    return ct.ss(
        a, b, c, d, states=STATE_NAMES, inputs=INPUT_NAMES, outputs=OUTPUT_NAMES, name=name
    )


_GROUPS = {
    "surge/heave (u, w)": ["u", "w"],
    "pitch (q, theta)": ["q", "theta"],
    "roll (p, phi)": ["p", "phi"],
    "yaw/sideslip (r, v)": ["r", "v"],
    "heading (psi)": ["psi"],
    "rotor flapping": [n for n in STATE_NAMES if n.startswith("beta")],
    "inflow": [n for n in STATE_NAMES if n.startswith("lam")],
    "rotor speed/governor/engines": ["rotor_speed", "gov_integral", "power_l", "power_r"],
    "actuators": [n for n in STATE_NAMES if n.endswith("_act")],
}


def mode_table(a: np.ndarray) -> list[dict]:
    """Eigenvalues with a mode name from the states that participate most in each mode.

    Participation factors |l_ik r_ik| (left and right eigenvectors; Perez-Arriaga, Verghese and
    Schweppe, IEEE PAS-101, 1982) are independent of the states' units. Rigid-body names follow
    the usual flight-dynamics modes.
    """
    w, v = np.linalg.eig(a)
    # States driven by nothing but the inputs (actuator and engine lags) own their diagonal
    # eigenvalue outright; repeated lags make eigenvectors ill-conditioned, so name them first.
    off = a - np.diag(np.diag(a))
    lags = [i for i in range(a.shape[0]) if not np.any(off[i]) and a[i, i] != 0.0]
    lag_name = {}
    taken = set()
    for i in lags:
        k = min((k for k in range(len(w)) if k not in taken), key=lambda k: abs(w[k] - a[i, i]))
        if abs(w[k] - a[i, i]) < 1e-6 * max(1.0, abs(a[i, i])):
            taken.add(k)
            lag_name[k] = f"lag of {STATE_NAMES[i]}"
    left = np.linalg.pinv(v)
    part = np.abs(left.T * v)  # part[i, k]: state i in mode k
    rows = []
    for k in np.argsort(np.abs(w)):
        col = part[:, k] / (part[:, k].sum() + 1e-30)
        best, score = "", -1.0
        for g, names in _GROUPS.items():
            s_ = sum(col[STATE_NAMES.index(n)] for n in names)
            if s_ > score:
                best, score = g, s_
        # A root within round-off of zero (heading, position) is neutral: zero, not a
        # damping of -1 or 1 from the sign of its noise.
        lam = w[k] if abs(w[k]) > 1e-9 * max(1.0, float(np.max(np.abs(w)))) else 0j
        wn = abs(lam)
        zeta = -lam.real / wn if wn > 0 else 1.0
        name = lag_name.get(k, best)
        if (
            k not in lag_name
            and best.startswith(("surge", "pitch"))
            and abs(lam.imag) > 0
            and wn < 1.5
        ):
            name = "phugoid / pitch oscillation (u, q, theta)"
        if k not in lag_name and best.startswith(("yaw", "roll")) and abs(lam.imag) > 0.1:
            name = "dutch roll / lateral oscillation (v, p, r)"
        rows.append(
            {
                "real": float(lam.real),
                "imag": float(lam.imag),
                "wn_rad_s": float(wn),
                "zeta": float(zeta),
                "period_s": float(2 * math.pi / abs(lam.imag)) if abs(lam.imag) > 1e-9 else None,
                "mode": name,
                "participation": {STATE_NAMES[i]: float(col[i]) for i in np.argsort(-col)[:3]},
            }
        )
    return rows
