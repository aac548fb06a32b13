"""The envelope the environments judge a flight against (``xv15gym/data/envelope.toml``).

The same limits as the demo flight's (``demo.check_envelope``, there on a whole log): bank,
pitch, load factor, rotor speed against the governed speed, and the conversion corridor's
calibrated-airspeed band over nacelle angle (TM-81244 Fig. 14), here per step under ``jit``.
And the stall warning the flight display shows (:func:`stall_warning`): the angle of attack
near that of the wing's CL max in the GTRS wing table at the nacelle's mast angle and the flap
setting.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from xv15gym.model import units as U
from xv15gym.model.engine import rotor_speed_reference
from xv15gym.model.params import Params
from xv15gym.model.pytree import pytree_dataclass
from xv15gym.model.signals import SENSORS
from xv15gym.model.tables import Table, lookup
from xv15gym.model.types import State

Array = jax.Array


@pytree_dataclass
class Limits:
    """Envelope limits (``envelope.toml``), SI: bank and pitch (rad), load factor (g), rotor
    speed as fractions of the governed speed, the corridor's CAS band over nacelle angle."""

    bank: Array
    pitch: Array
    nz_max: Array
    nz_min: Array
    rpm_min: Array
    rpm_max: Array
    corridor_nacelle: Array  # (k,) rad
    corridor_cas_min: Array  # (k,) m/s
    corridor_cas_max: Array  # (k,) m/s
    corridor_tolerance: Array  # m/s
    stall_alpha: Table  # (mast angle, flap) -> angle of attack of the wing's CL max, rad
    stall_margin: Array  # rad: the warning sounds this far below it
    stall_min_cas: Array  # m/s: and at this CAS and above, in the air


# The angles of attack searched for the wing's CL max (rad): the GTRS wing table's pre-stall
# range (its alpha axis runs the whole circle for the rotors' wake and the hover).
_STALL_SEARCH = (0.0, math.radians(30.0))


def stall_alpha_table(wing: Table, dtype=jnp.float32) -> Table:
    """The angle of attack of the wing's CL max (rad) over mast angle and flap, from the GTRS
    wing table (``Params.t_wing``: alpha, mast, flap -> CL, CD): at each of its (mast, flap)
    nodes the alpha node of the highest CL between 0 and 30 deg, interpolated between nodes as
    the table is (``control_design.envelope.stall_alpha_deg`` reads the same table)."""
    v = np.asarray(wing.values, np.float64)[..., 0]
    x0, inv = np.asarray(wing.x0, np.float64), np.asarray(wing.inv_dx, np.float64)
    alpha = x0[0] + np.arange(v.shape[0]) / inv[0]
    keep = (alpha >= _STALL_SEARCH[0] - 1e-9) & (alpha <= _STALL_SEARCH[1] + 1e-9)
    a_max = alpha[keep][np.argmax(v[keep], axis=0)]
    return Table(
        x0=jnp.asarray(x0[1:], dtype),
        inv_dx=jnp.asarray(inv[1:], dtype),
        values=jnp.asarray(a_max, dtype),
    )


def limits_from_envelope(data: dict, wing: Table, dtype=jnp.float32) -> Limits:
    """:class:`Limits` from the envelope file's content (``demo.load_envelope``) and the
    aircraft's wing table (``Params.t_wing``, for the stall warning)."""
    cor, lim, sw = data["corridor"], data["limits"], data["stall_warning"]
    f = lambda v: jnp.asarray(np.asarray(v, dtype=np.float64), dtype)  # noqa: E731
    return Limits(
        bank=f(math.radians(lim["bank_deg_max"])),
        pitch=f(math.radians(lim["pitch_deg_max"])),
        nz_max=f(lim["load_factor_max_g"]),
        nz_min=f(lim["load_factor_min_g"]),
        rpm_min=f(lim["rotor_rpm_min_fraction"]),
        rpm_max=f(lim["rotor_rpm_max_fraction"]),
        corridor_nacelle=f(np.radians(cor["nacelle_deg"])),
        corridor_cas_min=f(np.asarray(cor["cas_min_kt"]) * U.KT),
        corridor_cas_max=f(np.asarray(cor["cas_max_kt"]) * U.KT),
        corridor_tolerance=f(cor["tolerance_kt"] * U.KT),
        stall_alpha=stall_alpha_table(wing, dtype),
        stall_margin=f(math.radians(sw["alpha_margin_deg"])),
        stall_min_cas=f(sw["cas_min_kt"] * U.KT),
    )


def stall_warning(
    limits: Limits, alpha: Array, cas: Array, nacelle: Array, flap: Array, airborne: Array
) -> tuple[Array, Array]:
    """(warning, margin): the margin (rad) from the angle of attack ``alpha`` to the wing's CL
    max at the nacelle's mast angle and the flap setting, and whether the stall warning
    sounds: within ``stall_margin`` of it (or beyond), at ``stall_min_cas`` or faster, in the
    air (envelope.toml [stall_warning])."""
    a_stall = lookup(limits.stall_alpha, 0.5 * jnp.pi - nacelle, flap)
    margin = a_stall - alpha
    warn = (margin < limits.stall_margin) & (cas >= limits.stall_min_cas) & airborne
    return warn, margin


def corridor_band(limits: Limits, nacelle: Array) -> tuple[Array, Array]:
    """The corridor's (CAS min, CAS max) at a nacelle angle, m/s (tolerance not included)."""
    return (
        _piecewise_linear(nacelle, limits.corridor_nacelle, limits.corridor_cas_min),
        _piecewise_linear(nacelle, limits.corridor_nacelle, limits.corridor_cas_max),
    )


def _piecewise_linear(x: Array, xp: Array, fp: Array) -> Array:
    """``np.interp(x, xp, fp)`` for a few ascending breakpoints, as one sum of clipped ramps:
    f(x) = fp0 + sum_k clip((x - xp_k) / (xp_k+1 - xp_k), 0, 1) (fp_k+1 - fp_k). Written out
    because ``jnp.interp``'s binary search is a loop of its own in every env step."""
    w = jnp.clip((x - xp[:-1]) / (xp[1:] - xp[:-1]), 0.0, 1.0)
    return fp[0] + jnp.sum(w * (fp[1:] - fp[:-1]))


def envelope_exceeded(p: Params, x: State, limits: Limits) -> Array:
    """Whether the state is outside the envelope: bank, pitch, load factor (sensed), rotor speed
    against the governed speed, or calibrated airspeed outside the corridor at its nacelle."""
    s = SENSORS.unpack(x.sensors)
    nz = -s.az / U.G0
    rpm = x.rotor_speed / rotor_speed_reference(p, x.nacelle)
    lo, hi = corridor_band(limits, x.nacelle)
    tol = limits.corridor_tolerance
    return (
        (jnp.abs(s.phi) > limits.bank)
        | (jnp.abs(s.theta) > limits.pitch)
        | (nz > limits.nz_max)
        | (nz < limits.nz_min)
        | (rpm < limits.rpm_min)
        | (rpm > limits.rpm_max)
        | (s.cas < lo - tol)
        | (s.cas > hi + tol)
    )
