"""Pilot controls to rotor and surface commands (GTRS subsystem 8a, CR-166536 Tables 8a).

The XV-15 mechanical mixing is phased with the mast angle beta_m = 90 deg - nacelle:
longitudinal stick -> longitudinal cyclic on both rotors (8a-I) and elevator; lateral stick ->
differential collective (8a-III) and flaperon aileron; pedals -> differential longitudinal cyclic
(8a-II, also scheduled with calibrated airspeed) and rudder; thrust control lever -> collective
(8a-IV, from its lower stop) and power-lever angle (8a-VI). Lateral cyclic is not used
(Tables 8a-VII/VIII have no documented meaning in the transcription).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from xv15gym.model.params import Params
from xv15gym.model.tables import lookup
from xv15gym.model.types import Controls

Array = jnp.ndarray


class MixerOutput(NamedTuple):
    swash: Array  # (2, 3) per rotor (left, right): collective (0.75R), lateral, longitudinal cyclic
    surfaces: Array  # (3,) elevator, aileron, rudder, rad
    pla: Array  # power-lever angle, rad
    long_stick_m: Array  # stick displacement from full aft, m (GTRS X_LN)
    at_lower_stop: Array  # bool: the collective sits on its lower stop (governor anti-windup)
    conversion_rate: Array  # nacelle conversion rate limit at this mast angle, rad/s (8a-V)


def stick_positions(p: Params, c: Controls) -> tuple[Array, Array, Array, Array]:
    """Normalised controls to GTRS displacements (m): X_LN from full aft, X_LT, X_PD, X_COL."""
    x_ln = p.long_stick_neutral + 0.5 * p.long_stick_travel * jnp.clip(c.long_stick, -1.0, 1.0)
    x_lt = 0.5 * p.lat_stick_travel * jnp.clip(c.lat_stick, -1.0, 1.0)
    x_pd = 0.5 * p.pedal_travel * jnp.clip(c.pedal, -1.0, 1.0)
    x_col = p.collective_travel * jnp.clip(c.collective, 0.0, 1.0)
    return x_ln, x_lt, x_pd, x_col


def mix(p: Params, c: Controls, mast: Array, cas: Array, gov_collective: Array) -> MixerOutput:
    """Rotor and surface commands from the pilot's controls.

    Args:
        p: parameters.
        c: pilot controls.
        mast: GTRS mast angle beta_m, rad (0 helicopter, pi/2 airplane).
        cas: calibrated airspeed, m/s (pedal gearing schedule).
        gov_collective: collective increment from the rotor governor, rad.
    """
    x_ln, x_lt, x_pd, x_col = stick_positions(p, c)
    # One lookup for the mast-angle schedules (params: t_mast_schedule): dB1/dXLN, dth0/dXLT,
    # dth0/dXCOL, th0 lower limit (8a-I, 8a-III, 8a-IV), dB1/dXPD (8a-II, also over CAS) and
    # the conversion rate (8a-V).
    g = lookup(p.t_mast_schedule, mast, cas)
    d_ln = x_ln - p.long_stick_neutral
    b1 = jnp.clip(g[..., 0] * d_ln, -p.long_cyclic_limit, p.long_cyclic_limit)
    # Table 8a-IV's theta0_LL is the collective's lower stop at 0.75R: the lever's full-down
    # position, below which neither pilot nor governor can drive the blades.
    th0_free = g[..., 3] + g[..., 2] * x_col + gov_collective
    th0 = jnp.maximum(th0_free, g[..., 3])
    dth0 = g[..., 1] * x_lt  # right stick: less pitch on the right rotor
    db1 = g[..., 4] * x_pd  # right pedal: left disc forward, right disc aft
    zero = jnp.zeros_like(th0)
    swash = jnp.stack(
        [
            jnp.stack([th0 + dth0, zero, b1 + db1]),
            jnp.stack([th0 - dth0, zero, b1 - db1]),
        ]
    )
    elev = jnp.clip(p.elevator_gearing * d_ln, -p.elevator_limit, p.elevator_limit)
    ail = jnp.clip(p.aileron_gearing * x_lt, -p.aileron_limit, p.aileron_limit)
    rud = jnp.clip(p.rudder_gearing * x_pd, -p.rudder_limit, p.rudder_limit)
    pla = lookup(p.t_pla, x_col)
    return MixerOutput(
        swash=swash,
        surfaces=jnp.stack([elev, ail, rud]),
        pla=pla,
        long_stick_m=x_ln,
        at_lower_stop=th0_free <= g[..., 3],
        conversion_rate=g[..., 5],
    )
