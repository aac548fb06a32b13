"""Engines, interconnected drive train and rotor collective governor (GTRS subsystems 17-19).

Two free-turbine engines (LTC1K-4K) with first-order power response to the power-lever setting:
the lever asks each engine for a fraction of its contingency (its highest) power, installed and
lapsed with pressure altitude and temperature as TM X-62407 Fig. 6.2.2 gives it
(engine/README.md); the fuel control tops the demand at the rating in effect, the take-off one
with both engines running and the contingency one on the live engine of one (own reading,
xv15.toml). A torque limiter (own model choice) then tops the engines' output so that neither
rotor shaft carries more than the transmission limit torque: in steady flight that is the power
of the limit torque on both shafts at the rotor's speed; while the rotor speeds up or slows
down, the limiter allows for the torque its inertia takes or gives. A shaft can then exceed the
limit only where the rotor's own torque does so faster than the drive can slow it with no
power at all (a violent collective pull), which the outputs show. Exhaust
thrust proportional to power is applied by the aircraft wiring along the nacelles. One
rotor-speed state for both rotors (interconnect shaft): a failed engine's side is driven by the
live one. The transmission efficiency is the loss between the engines and the rotor shafts. A PI
collective (beta) governor adds collective to hold the selected rotor speed: 589 rpm in
helicopter and conversion mode, 517 rpm in airplane mode (TM-81244 pp. 4-8). The GTRS constants
of these subsystems were not transcribed: the structure follows TM-81244, the numbers are the
estimates recorded in xv15.toml.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from xv15gym.model import atmosphere as atm
from xv15gym.model.params import HOT_DAY_K, Params
from xv15gym.model.pytree import replace

Array = jnp.ndarray


class PropulsionOutput(NamedTuple):
    power_dot: Array  # (2,) W/s
    omega_dot: Array  # rad/s^2
    gov_dot: Array  # governor integrator rate
    shaft_torque: Array  # (2,) torque delivered to each rotor, N m
    gov_collective: Array  # rad
    omega_ref: Array  # rad/s
    power_available: Array  # W, both engines at full lever in steady flight (rating, torque)
    power_rated: Array  # W, both engines at the rating in effect, before the torque limit
    power_torque_limit: Array  # W of engine output that puts the limit torque on the shafts
    engine_output: Array  # (2,) W each engine delivers to the drive (after the limiter)


def _piecewise_linear(x: Array, xp: Array, fp: Array, hold: bool) -> Array:
    """The piecewise-linear function through (``xp``, ``fp``) at ``x``: held at its end values
    where ``hold``, else extended along its end segments. Written as a sum of hinges,
    elementwise, which XLA fuses into one kernel; ``jnp.interp``'s search and gathers are
    several kernel launches each, in a step that is launch-bound (benchmarks/kernels.py)."""
    if hold:
        x = jnp.clip(x, xp[0], xp[-1])
    slope = (fp[1:] - fp[:-1]) / (xp[1:] - xp[:-1])
    hinges = (slope[1:] - slope[:-1]) * jnp.maximum(x - xp[1:-1], 0.0)
    return fp[0] + slope[0] * (x - xp[0]) + jnp.sum(hinges)


def _installed(p: Params, pressure_altitude: Array, t_std: Array, temperature: Array) -> Array:
    """:func:`installed_fraction` with the standard day's temperature at the pressure altitude
    ``t_std`` given (the aircraft's derivative has it from its atmosphere)."""
    std = _piecewise_linear(pressure_altitude, p.installed_alt, p.installed_std, hold=False)
    hot = _piecewise_linear(
        pressure_altitude, p.installed_hot_alt, p.installed_hot_ratio, hold=True
    )
    w = jnp.clip((temperature - t_std) / (HOT_DAY_K - t_std), 0.0, 1.0)
    return jnp.maximum(std * (1.0 + w * (hot - 1.0)), 0.0)


def installed_fraction(p: Params, pressure_altitude: Array, temperature: Array) -> Array:
    """Installed engine output as a fraction of the sea-level static rating at a pressure
    altitude (m) and outside air temperature (K): the standard-day curve of TM X-62407
    Fig. 6.2.2, moved toward its 95 F curve linearly in temperature (held outside the standard
    day .. 95 F span), the standard day extended past the figure along its end segments, the
    95 F day's ratio to it held (engine/README.md)."""
    t_std = atm.isa(pressure_altitude).temperature_k
    return _installed(p, pressure_altitude, t_std, temperature)


def rated_power(p: Params, pressure_altitude: Array, temperature: Array) -> Array:
    """Installed output of one engine at each rating (``params.ENGINE_RATINGS`` order), W."""
    return p.power_ratings * installed_fraction(p, pressure_altitude, temperature)


def power_available(
    p: Params, pressure_altitude: Array, temperature: Array, engine_failed: Array
) -> Array:
    """(2,) W: what each engine gives at full lever before the torque limit: the rating in
    effect (both running: [engine] rating_all_engines; one failed: the live one at
    rating_one_engine_inoperative), installed; zero for a failed engine."""
    return _available(p, installed_fraction(p, pressure_altitude, temperature), engine_failed)


def _available(p: Params, installed: Array, engine_failed: Array) -> Array:
    """:func:`power_available` for an installed fraction."""
    failed = jnp.clip(engine_failed, 0.0, 1.0)
    rating = jnp.where(failed[0] + failed[1] > 0.5, p.power_oei, p.power_aeo)
    return (1.0 - failed) * (rating * installed)


def torque_limited_power(p: Params, omega: Array) -> Array:
    """Engine output (W, all engines) that puts the transmission limit torque on both rotor
    shafts at rotor speed ``omega``: the torque limiter's ceiling."""
    return 2.0 * p.torque_limit * omega / p.transmission_efficiency


def without_torque_limit(p: Params) -> Params:
    """``p`` with the torque limiter's ceiling a thousand times the transmission limit (out of
    reach): a trim or linearisation on it has the lever's full effect where the aircraft's
    limiter would bind and leave it none (its knee has no derivative). Not an aircraft to fly."""
    return replace(p, torque_limit=p.torque_limit * 1.0e3)


def power_required_params(p: Params) -> Params:
    """``p`` with the torque limiter off and both engines able to give their contingency rating:
    a trim on it measures the power required beyond the aircraft's limits, which a performance
    analysis compares with each limit (``control_design.envelope``). Not an aircraft to fly."""
    return replace(without_torque_limit(p), power_aeo=p.power_max, rating_aeo="contingency")


def rotor_speed_reference(p: Params, nacelle: Array) -> Array:
    """Governor rotor-speed reference: ramps from airplane to helicopter rpm near 0 deg nacelle."""
    w = jnp.clip(nacelle / p.airplane_rpm_nacelle, 0.0, 1.0)
    return p.omega_airplane + w * (p.omega_helicopter - p.omega_airplane)


def governor_collective(p: Params, omega: Array, omega_ref: Array, integral: Array) -> Array:
    """Collective increment (rad) of the PI rotor governor, within its authority."""
    e = omega - omega_ref
    return jnp.clip(p.gov_kp * e + p.gov_ki * integral, -p.gov_authority, p.gov_authority)


def propulsion(
    p: Params,
    power: Array,
    omega: Array,
    gov_integral: Array,
    pla: Array,
    nacelle: Array,
    pressure_altitude: Array,
    temperature: Array,
    temperature_std: Array,
    rotor_torque: Array,
    engine_failed: Array,
    at_lower_stop: Array = False,
) -> PropulsionOutput:
    """Engine, drive-train and governor derivatives.

    Args:
        power: (2,) engine output power, W.
        omega: rotor speed, rad/s.
        gov_integral: governor integrator state.
        pla: power-lever angle, rad.
        nacelle: nacelle angle, rad.
        pressure_altitude: m.
        temperature: outside air temperature, K.
        temperature_std: the standard day's temperature at ``pressure_altitude``, K.
        rotor_torque: (2,) aerodynamic torque of each rotor, N m.
        engine_failed: (2,) 1 for a failed engine, 0 for a running one.
        at_lower_stop: the collective is on its lower stop (the governor cannot lower it more).
    """
    installed = _installed(p, pressure_altitude, temperature_std, temperature)
    p_each = _available(p, installed, engine_failed)
    frac = p.idle_fraction + (1.0 - p.idle_fraction) * jnp.clip(
        (pla - p.pla_idle) / (p.pla_max - p.pla_idle), 0.0, 1.0
    )
    om = jnp.maximum(omega, 1.0)
    p_torque = torque_limited_power(p, om)
    p_rated = p_each[0] + p_each[1]
    inertia = 2.0 * p.rotor.polar_inertia + p.drive_inertia
    # The torque limiter's ceiling on the engines' output: the power at which the higher shaft,
    # rotor torque plus its share of the spin-up, sits at the limit (shaft_i = Q_i + I_r w',
    # I w' = eta P / W - sum Q); in steady flight 2 Q_lim W / eta.
    q_sum = rotor_torque[0] + rotor_torque[1]
    q_max = jnp.maximum(rotor_torque[0], rotor_torque[1])
    spin = inertia / p.rotor.polar_inertia
    ceiling = om / p.transmission_efficiency * (q_sum + (p.torque_limit - q_max) * spin)
    ceiling = jnp.maximum(ceiling, 0.0)
    # The lever's demand on each running engine, topped at the rating in effect (zero for a
    # failed one); the limiter scales the demands, and what the engines deliver, down together
    # to its ceiling (a fuel control acting faster than the engines' power response).
    demand = jnp.minimum(frac * p.power_max * installed, p_each)
    p_cmd = demand * jnp.minimum(1.0, ceiling / jnp.maximum(demand[0] + demand[1], 1.0))
    power_dot = (p_cmd - power) / p.engine_tau
    output = power * jnp.minimum(1.0, ceiling / jnp.maximum(power[0] + power[1], 1.0))
    shaft_power = p.transmission_efficiency * (output[0] + output[1])
    omega_dot = (shaft_power / om - q_sum) / inertia
    shaft = rotor_torque + p.rotor.polar_inertia * omega_dot
    om_ref = rotor_speed_reference(p, nacelle)
    e = omega - om_ref
    gov = governor_collective(p, omega, om_ref, gov_integral)
    # Anti-windup: stop integrating while saturated in the direction of the error.
    sat = (jnp.abs(gov) >= p.gov_authority) & (jnp.sign(e) == jnp.sign(gov))
    sat = sat | (at_lower_stop & (e < 0.0))
    gov_dot = jnp.where(sat, 0.0, e)
    return PropulsionOutput(
        power_dot=power_dot,
        omega_dot=omega_dot,
        gov_dot=gov_dot,
        shaft_torque=shaft,
        gov_collective=gov,
        omega_ref=om_ref,
        power_available=jnp.minimum(p_rated, p_torque),
        power_rated=p_rated,
        power_torque_limit=p_torque,
        engine_output=output,
    )


def check_engine_failed(engine_failed) -> tuple[float, float]:
    """``engine_failed`` (left, right) as two floats, each exactly 0 (running) or 1 (failed);
    ``ValueError`` naming the value otherwise (a host-side check: the jitted model clips)."""
    try:
        v = [float(e) for e in engine_failed]
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"engine_failed must be two numbers (left, right), got {engine_failed!r}"
        ) from exc
    if len(v) != 2 or any(e not in (0.0, 1.0) for e in v):
        raise ValueError(
            "engine_failed must be (left, right), each 0 (running) or 1 (failed), "
            f"got {engine_failed!r}"
        )
    return v[0], v[1]
