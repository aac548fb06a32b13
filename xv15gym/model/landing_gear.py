"""Landing gear: three struts with spring-damper compression, tyre friction and brakes.

Each wheel hangs a stroke below its attach point along body z. Penetration delta of the flat
ground (NED z = -ground altitude) compresses the strut: normal force k*delta +
c*(delta/delta_s)*delta_dot (never pulling), with delta_s the static deflection. The damping
grows with the compression (the contact form of Hunt and Crossley, J. Appl. Mech. 42 (1975)
440-445, exponent 1): at the static deflection it is the linear damper c of the data's damping
ratio, so the aircraft at rest on its gear has that damping ratio, and the force starts from
zero at contact instead of jumping to c*delta_dot. Why: a jump in the state derivative at contact
costs the Runge-Kutta step its accuracy there (``integrate``, module notes). A touchdown's peak
load then comes in mid-stroke, not at the first instant; a hard drop without rotor thrust peaks
higher than with a linear damper, as the weaker early damping leaves more of the energy to the
linear spring (an oleo's air spring and orifice are not modelled).

Tyre forces: rolling/braking friction along the wheel heading, side friction across it, both
regularised with tanh over a small creep speed so the model is smooth at rest. Gear position (0
up, 1 down) scales the contact (retracted wheels do not touch) and the gear drag.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from xv15gym.model.params import Params
from xv15gym.model.vec import rows_mat, small_sum

Array = jnp.ndarray


class GearOutput(NamedTuple):
    force: Array  # (3,) body axes, N
    moment: Array  # (3,) about the CG, N m
    normal: Array  # (3,) strut normal loads, N
    weight_on_wheels: Array  # bool-valued (as float) 1 if any wheel carries load


def gear_loads(
    p: Params,
    pos_ned: Array,
    vel_body: Array,
    omega: Array,
    dcm_nb: Array,
    cg: Array,
    gear: Array,
    brake: Array,
    ground_altitude: Array,
) -> GearOutput:
    """Gear loads about the CG in body axes."""
    dt = vel_body.dtype
    ext = jnp.array([0.0, 0.0, 1.0], dtype=dt) * p.gear_stroke
    wheel = p.gear_pos + ext - cg  # (3, 3) wheel contact points relative to the CG, body
    pos_w = pos_ned + rows_mat(wheel, dcm_nb.T)  # NED
    v_w = rows_mat(vel_body + jnp.cross(omega, wheel), dcm_nb.T)  # NED velocity of each wheel
    pen = pos_w[:, 2] + ground_altitude
    down = jnp.clip((gear - 0.95) / 0.05, 0.0, 1.0)
    damper = p.gear_c * (pen / p.gear_static_deflection) * v_w[:, 2]
    n = jnp.maximum(p.gear_k * pen + damper, 0.0) * (pen > 0) * down
    # Wheel heading: body x projected on the ground.
    hx = dcm_nb[:2, 0]
    hx = hx / jnp.sqrt(hx[0] * hx[0] + hx[1] * hx[1] + 1e-9)
    hy = jnp.stack([-hx[1], hx[0]])
    v_roll = v_w[:, 0] * hx[0] + v_w[:, 1] * hx[1]
    v_side = v_w[:, 0] * hy[0] + v_w[:, 1] * hy[1]
    mu_x = p.mu_roll + (p.mu_brake - p.mu_roll) * jnp.clip(brake, 0.0, 1.0) * jnp.array(
        [0.0, 1.0, 1.0], dtype=dt
    )
    f_x = -mu_x * n * jnp.tanh(v_roll / p.friction_speed)
    f_y = -p.mu_side * n * jnp.tanh(v_side / p.friction_speed)
    f_ned = jnp.stack([f_x * hx[0] + f_y * hy[0], f_x * hx[1] + f_y * hy[1], -n], axis=-1)  # (3, 3)
    f_body = rows_mat(f_ned, dcm_nb)  # rows: body-axis force of each wheel
    force = small_sum(f_body, axis=0)
    moment = small_sum(jnp.cross(wheel, f_body), axis=0)
    return GearOutput(
        force=force, moment=moment, normal=n, weight_on_wheels=(small_sum(n) > 1.0).astype(dt)
    )
