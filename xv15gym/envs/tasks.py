"""The tasks: what the pilot (the agent) is asked to do, as small objects the core calls.

Each task defines its action, observation and target layouts (``model.signals.Layout``: name,
unit, scale and bounds, defined once here and used by the spaces, the manuals and the logs), how
an episode starts from its trim (``start``), its targets, how an action becomes the pilot's
controls, and its observation, reward, departure and success as pure functions of the episode
state (jumanji-style: behaviour injected as small objects into one core).

Actions are the pilot's controls through the FCC (SCAS on by default): each component moves a
control from its trimmed position at the episode's start, by ``authority`` x action in the
control's own normalised travel (sticks and pedals -1..1, thrust lever 0..1), clipped to its
travel. So a zero action holds the trim; with the SCAS on, the SCAS holds the attitude.
Observations are scaled to order one (each signal divided by its ``scale``) and clipped to the
observation space.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from xv15gym.envs.envelope import corridor_band, envelope_exceeded, stall_warning
from xv15gym.model import rng
from xv15gym.model import units as U
from xv15gym.model.engine import rotor_speed_reference
from xv15gym.model.frames import dcm_ned_from_body, euler_from_quat
from xv15gym.model.initial import on_ground
from xv15gym.model.pytree import pytree_dataclass, replace
from xv15gym.model.signals import SENSORS, Layout, Signal
from xv15gym.model.types import Controls, State
from xv15gym.model.vec import assemble, mat_vec

Array = jax.Array


def Obs(name: str, unit: str, description: str, scale: float, bound: float) -> Signal:  # noqa: N802
    """An observation component: the value / ``scale``, bounded to +-``bound``."""
    return Signal(name, unit, description, -bound, bound, scale)


def _wrap(a: Array) -> Array:
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def _kin(x: State):
    """Euler angles, NED velocity over the ground and its components in heading axes
    (forward, right, up)."""
    euler = euler_from_quat(x.quat)
    v = mat_vec(dcm_ned_from_body(x.quat), x.vel_body)
    ch, sh = jnp.cos(euler[2]), jnp.sin(euler[2])
    v_h = jnp.stack([ch * v[0] + sh * v[1], -sh * v[0] + ch * v[1], -v[2]])
    return euler, v, v_h


def _rotor_error(p, x: State) -> Array:
    """Rotor speed against the governed speed, as a fraction (0 on speed)."""
    return x.rotor_speed / rotor_speed_reference(p, x.nacelle) - 1.0


# The action components shared by the tasks (the thrust lever: the XV-15's thrust control
# lever, collective and power together).
STICKS = [
    Signal("long_stick", "1", "longitudinal stick from its trim position (+ forward)", -1.0, 1.0),
    Signal("lat_stick", "1", "lateral stick from its trim position (+ right)", -1.0, 1.0),
    Signal("pedal", "1", "pedals from their trim position (+ right)", -1.0, 1.0),
    Signal("collective", "1", "thrust control lever from its trim position (+ up)", -1.0, 1.0),
]
SWITCH = Signal(
    "nacelle_switch",
    "1",
    "nacelle switch: > 0.5 pressed toward helicopter mode, < -0.5 toward airplane mode "
    "(a press moves the nacelles to the next detent, 90/60/0 deg; release before pressing again)",
    -1.0,
    1.0,
)
CONTROL_OBS = [
    Obs("long_stick", "1", "longitudinal stick position (-1 aft .. 1 forward)", 1.0, 1.0),
    Obs("lat_stick", "1", "lateral stick position (-1 left .. 1 right)", 1.0, 1.0),
    Obs("pedal", "1", "pedal position (-1 left .. 1 right)", 1.0, 1.0),
    Obs("collective", "1", "thrust control lever position (0 down .. 1 up)", 1.0, 1.0),
]
RATE_OBS = [
    Obs("p", "rad/s", "roll rate", 0.5, 12.0),
    Obs("q", "rad/s", "pitch rate", 0.5, 12.0),
    Obs("r", "rad/s", "yaw rate", 0.5, 12.0),
]
ATT_OBS = [
    Obs("phi", "rad", "roll attitude", 0.5, 2.0 * math.pi),
    Obs("theta", "rad", "pitch attitude", 0.5, math.pi),
]
CLIMB_OBS = [
    Obs("velocity_right", "m/s", "ground speed to the right (heading axes)", 5.0, 20.0),
    Obs("velocity_up", "m/s", "climb rate", 5.0, 20.0),
]
NACELLE_OBS = [
    Obs("nacelle", "rad", "nacelle angle (1 = 90 deg, helicopter mode)", math.pi / 2, 1.2),
    Obs("nacelle_target", "rad", "the FCC's nacelle detent target", math.pi / 2, 1.2),
]
ROTOR_OBS = Obs(
    "rotor_speed", "1", "rotor speed against the governed speed (fraction, 0 on speed)", 0.05, 20.0
)


@pytree_dataclass
class AxisAuthority:
    """How far a full action moves each control (normalised travel per unit action)."""

    sticks: Array  # (3,) long, lat stick, pedal
    lever: Array


class Task:
    """A task: layouts, start, targets, controls, observation, reward, departure, success.

    Subclasses set the class attributes and implement the methods; ``params`` is the
    ``EnvParams`` of the core and ``params.task`` the task's own parameters.
    """

    env_id: str = ""
    action_layout: Layout
    observation_layout: Layout
    target_layout: Layout
    aux_size: int = 0
    airborne: bool = True  # wheels touching the ground end the episode
    ends_on_envelope: bool = True  # an envelope exceedance ends the episode
    # Whether ``metrics`` reads the last model step's ``integrate.StepInfo`` (the core then
    # carries it out of the step's loop; the other tasks do not pay for it).
    uses_step_info: bool = False
    success_bonus: float = 0.0
    episode_s: float = 60.0

    def start(self, x: State, c: Controls) -> tuple[State, Controls]:
        """The trim's state and controls as the task starts from them (gear, flaps)."""
        return x, c

    def place(
        self, p, x: State, c: Controls, start: Array, params
    ) -> tuple[State, Controls, Array]:
        """Where the start is flown from: the state, controls and the height of the ground
        below the CG (m). By default the trim where it is, ``params.height_agl`` above the
        ground. ``p`` is the episode's aircraft, ``start`` the index of the start drawn."""
        return x, c, jnp.asarray(params.height_agl, x.pos_ned.dtype)

    def perturbation(self, start: Array, params):
        """The standard deviations of start ``start``'s seeded offsets (``initial.perturb``)."""
        return params.perturbation

    def target(self, key: Array, x: State, params) -> Array:
        raise NotImplementedError

    def controls(self, state, a: Array, params) -> Controls:
        """Pilot controls: the trim's, moved by the action (sticks, pedals, lever)."""
        auth = params.task.authority
        t = state.trim
        return replace(
            t,
            long_stick=jnp.clip(t.long_stick + auth.sticks[0] * a[0], -1.0, 1.0),
            lat_stick=jnp.clip(t.lat_stick + auth.sticks[1] * a[1], -1.0, 1.0),
            pedal=jnp.clip(t.pedal + auth.sticks[2] * a[2], -1.0, 1.0),
            collective=jnp.clip(t.collective + auth.lever * a[3], 0.0, 1.0),
        )

    def hold_action(self, trim: Controls, params) -> Array:
        """The action that holds the controls ``trim`` (the start's): the previous action of
        an episode's first step, so its first observation shows the controls flown. Zeros
        for the tasks whose actions move the controls from the trim."""
        return jnp.zeros(self.action_layout.size, trim.long_stick.dtype)

    def control_obs(self, state, params) -> list[Array]:
        """The pilot's controls as the last action set them (positions in their travel)."""
        c = self.controls(state, state.last_action, params)
        return [c.long_stick, c.lat_stick, c.pedal, c.collective]

    def observe(self, state, params) -> Array:
        raw = self.raw_observation(state, params)
        lay = self.observation_layout
        obs = jnp.nan_to_num(raw / jnp.asarray(lay.scales(), raw.dtype))
        return jnp.clip(obs, jnp.asarray(lay.low()), jnp.asarray(lay.high()))

    def raw_observation(self, state, params) -> Array:
        raise NotImplementedError

    def reward(self, prev, new, a: Array, params) -> Array:
        raise NotImplementedError

    def departed(self, state, params) -> Array:
        return jnp.asarray(False)

    def success(self, state, params) -> Array:
        return jnp.asarray(False)

    def update_aux(self, prev, new, params) -> Array:
        return new.aux

    def metrics(self, state, params, step=None) -> dict:
        """Named scalars of the state for ``info`` (``step``: the last model step's
        ``integrate.StepInfo`` where the task ``uses_step_info``, else None)."""
        return {}

    def action_penalty(self, prev, a: Array, params) -> Array:
        """The action-rate penalty: weight x sum of squared action changes."""
        return params.task.action_rate_weight * jnp.sum((a - prev.last_action) ** 2)


# ------------------------------------------------------------------------------------------------
# XV15-Helo-v0: station keeping in hover
# ------------------------------------------------------------------------------------------------
@pytree_dataclass
class HoverParams:
    """XV15-Helo-v0's parameters.

    Attributes:
        authority: controls moved per unit action.
        departure_distance: m, horizontal or vertical distance from the point that ends the
            episode (departure).
        departure_heading: rad, heading error that ends it.
        position_scale, velocity_scale, heading_scale, rate_scale: the reward's scales
            (m, m/s, rad, rad/s).
        action_rate_weight: weight of the action-rate penalty.
    """

    authority: AxisAuthority
    departure_distance: Array
    departure_heading: Array
    position_scale: Array
    velocity_scale: Array
    heading_scale: Array
    rate_scale: Array
    action_rate_weight: Array


class HoverTask(Task):
    """XV15-Helo-v0: hold a hover over a point at a heading.

    Its manual (spaces, rewards, starting state, episode end, arguments, versions):
    ``xv15gym.envs.manuals.manual("XV15-Helo-v0")``, docs/environments.md.
    """

    env_id = "XV15-Helo-v0"
    episode_s = 60.0
    action_layout = Layout("XV15-Helo-v0 action", STICKS)
    target_layout = Layout(
        "hover target",
        [
            Signal("north", "m", "the point's north position"),
            Signal("east", "m", "the point's east position"),
            Signal("down", "m", "the point's down position (minus its altitude)"),
            Signal("heading", "rad", "the heading to hold"),
        ],
    )
    observation_layout = Layout(
        "XV15-Helo-v0 observation",
        [
            Obs("error_forward", "m", "the point's distance ahead (heading axes)", 10.0, 20.0),
            Obs("error_right", "m", "the point's distance to the right (heading axes)", 10.0, 20.0),
            Obs("error_up", "m", "the point's height above the aircraft", 10.0, 20.0),
            Obs("velocity_forward", "m/s", "ground speed forward (heading axes)", 5.0, 20.0),
            *CLIMB_OBS,
            *ATT_OBS,
            Obs("heading_error", "rad", "target heading minus heading, wrapped", 0.5, 2 * math.pi),
            *RATE_OBS,
            ROTOR_OBS,
            *CONTROL_OBS,
        ],
    )

    def target(self, key, x, params):
        return jnp.concatenate([x.pos_ned, jnp.zeros(1, x.pos_ned.dtype)])

    def _errors(self, state):
        x = state.sim
        euler, v, v_h = _kin(x)
        e = state.target[:3] - x.pos_ned
        ch, sh = jnp.cos(euler[2]), jnp.sin(euler[2])
        e_h = jnp.stack([ch * e[0] + sh * e[1], -sh * e[0] + ch * e[1], -e[2]])
        hdg = _wrap(state.target[3] - euler[2])
        return euler, v, v_h, e_h, hdg

    def raw_observation(self, state, params):
        x = state.sim
        euler, _, v_h, e_h, hdg = self._errors(state)
        p = params.aircraft
        return assemble(
            [
                e_h,
                v_h,
                euler[:2],
                hdg,
                x.omega_body,
                _rotor_error(p, x),
                *self.control_obs(state, params),
            ]
        )

    def reward(self, prev, new, a, params):
        tp = params.task
        _, v, _, e_h, hdg = self._errors(new)
        d = jnp.sqrt(jnp.sum(e_h**2))
        speed = jnp.sqrt(jnp.sum(v**2))
        rate = jnp.sqrt(jnp.sum(new.sim.omega_body**2))
        r = (
            0.5 * jnp.exp(-d / tp.position_scale)
            + 0.2 * jnp.exp(-speed / tp.velocity_scale)
            + 0.15 * jnp.exp(-jnp.abs(hdg) / tp.heading_scale)
            + 0.15 * jnp.exp(-rate / tp.rate_scale)
        )
        return r - self.action_penalty(prev, a, params)

    def departed(self, state, params):
        tp = params.task
        _, _, _, e_h, hdg = self._errors(state)
        horizontal = jnp.sqrt(e_h[0] ** 2 + e_h[1] ** 2)
        return (
            (horizontal > tp.departure_distance)
            | (jnp.abs(e_h[2]) > tp.departure_distance)
            | (jnp.abs(hdg) > tp.departure_heading)
        )

    def metrics(self, state, params, step=None):
        _, v, _, e_h, hdg = self._errors(state)
        return {
            "position_error_m": jnp.sqrt(jnp.sum(e_h**2)),
            "heading_error_deg": jnp.degrees(jnp.abs(hdg)),
            "ground_speed_m_s": jnp.sqrt(v[0] ** 2 + v[1] ** 2),  # horizontal, as the name says
        }


# ------------------------------------------------------------------------------------------------
# XV15-Conversion-v0: helicopter mode to airplane mode in the corridor
# ------------------------------------------------------------------------------------------------
@pytree_dataclass
class ConversionParams:
    """XV15-Conversion-v0's parameters.

    Attributes:
        authority: controls moved per unit action.
        departure_altitude: m of altitude error that ends the episode.
        departure_heading: rad of heading error that ends it.
        success_cas: m/s, calibrated airspeed at nacelle 0 that counts as converted.
        success_hold: s to hold it (nacelle 0, CAS above, altitude within altitude_scale x 2).
        altitude_scale, heading_scale: the reward's scales (m, rad).
        progress_weight: reward for the full nacelle travel (90 -> 0 deg), paid as it moves.
        action_rate_weight: weight of the action-rate penalty.
        flap_schedule: (3,) rad: flaps above 45 deg nacelle, between 15 and 45, below 15.
    """

    authority: AxisAuthority
    departure_altitude: Array
    departure_heading: Array
    success_cas: Array
    success_hold: Array
    altitude_scale: Array
    heading_scale: Array
    progress_weight: Array
    action_rate_weight: Array
    flap_schedule: Array


class ConversionTask(Task):
    """XV15-Conversion-v0: helicopter-mode flight to airplane mode, altitude and heading held.

    Its manual (spaces, rewards, starting state, episode end, arguments, versions):
    ``xv15gym.envs.manuals.manual("XV15-Conversion-v0")``, docs/environments.md.
    """

    env_id = "XV15-Conversion-v0"
    episode_s = 120.0
    aux_size = 1  # seconds the converted condition has been held
    success_bonus = 100.0
    action_layout = Layout("XV15-Conversion-v0 action", [*STICKS, SWITCH])
    target_layout = Layout(
        "conversion target",
        [
            Signal("altitude", "m", "the altitude to hold (above the NED origin)"),
            Signal("heading", "rad", "the heading to hold"),
        ],
    )
    observation_layout = Layout(
        "XV15-Conversion-v0 observation",
        [
            Obs("altitude_error", "m", "target altitude minus altitude", 30.0, 20.0),
            Obs("velocity_up", "m/s", "climb rate", 5.0, 20.0),
            Obs("heading_error", "rad", "target heading minus heading, wrapped", 0.5, 2 * math.pi),
            *ATT_OBS,
            *RATE_OBS,
            Obs("cas", "m/s", "calibrated airspeed (sensed)", 50.0, 6.0),
            *NACELLE_OBS,
            Obs("corridor_low", "m/s", "CAS above the corridor's low edge here", 12.86, 20.0),
            Obs("corridor_high", "m/s", "CAS below the corridor's high edge here", 12.86, 20.0),
            ROTOR_OBS,
            *CONTROL_OBS,
            Obs("nacelle_switch", "1", "the nacelle switch as last set (-1, 0, 1)", 1.0, 1.0),
        ],
    )

    def start(self, x, c):
        z = jnp.zeros((), x.gear.dtype)
        return replace(x, gear=z), replace(c, gear=z)

    def target(self, key, x, params):
        return jnp.stack([-x.pos_ned[2], jnp.zeros((), x.pos_ned.dtype)])

    def controls(self, state, a, params):
        c = super().controls(state, a, params)
        nac = state.sim.nacelle
        fl = params.task.flap_schedule
        flap = jnp.where(
            nac > math.radians(45.0), fl[0], jnp.where(nac > math.radians(15.0), fl[1], fl[2])
        )
        switch = jnp.where(a[4] > 0.5, 1.0, jnp.where(a[4] < -0.5, -1.0, 0.0))
        return replace(
            c, flap=flap.astype(c.flap.dtype), nacelle_switch=switch.astype(c.flap.dtype)
        )

    def _errors(self, state):
        x = state.sim
        euler, _, v_h = _kin(x)
        alt_err = state.target[0] + x.pos_ned[2]
        hdg = _wrap(state.target[1] - euler[2])
        return euler, v_h, alt_err, hdg

    def raw_observation(self, state, params):
        x = state.sim
        euler, v_h, alt_err, hdg = self._errors(state)
        cas = x.sensors[SENSORS.index["cas"]]
        lo, hi = corridor_band(params.limits, x.nacelle)
        tol = params.limits.corridor_tolerance
        c = self.controls(state, state.last_action, params)
        return assemble(
            [
                alt_err,
                v_h[2],
                hdg,
                euler[:2],
                x.omega_body,
                cas,
                x.nacelle,
                x.fcc.nacelle_target,
                cas - (lo - tol),
                (hi + tol) - cas,
                _rotor_error(params.aircraft, x),
                c.long_stick,
                c.lat_stick,
                c.pedal,
                c.collective,
                c.nacelle_switch,
            ]
        )

    def converted(self, state, params) -> Array:
        tp = params.task
        x = state.sim
        _, _, alt_err, _ = self._errors(state)
        cas = x.sensors[SENSORS.index["cas"]]
        return (
            (x.nacelle < math.radians(1.0))
            & (cas >= tp.success_cas)
            & (jnp.abs(alt_err) < 2.0 * tp.altitude_scale)
        )

    def update_aux(self, prev, new, params):
        held = jnp.where(self.converted(new, params), new.aux[0] + params.dt, 0.0)
        return jnp.stack([held]).astype(new.aux.dtype)

    def success(self, state, params):
        return state.aux[0] >= params.task.success_hold

    def reward(self, prev, new, a, params):
        tp = params.task
        _, _, alt_err, hdg = self._errors(new)
        half_pi = 0.5 * math.pi
        progress = tp.progress_weight * (prev.sim.nacelle - new.sim.nacelle) / half_pi
        r = (
            0.4 * jnp.exp(-jnp.abs(alt_err) / tp.altitude_scale)
            + 0.2 * jnp.exp(-jnp.abs(hdg) / tp.heading_scale)
            + 0.4 * (1.0 - new.sim.nacelle / half_pi)
        )
        return r + progress - self.action_penalty(prev, a, params)

    def departed(self, state, params):
        tp = params.task
        _, _, alt_err, hdg = self._errors(state)
        return (jnp.abs(alt_err) > tp.departure_altitude) | (jnp.abs(hdg) > tp.departure_heading)

    def metrics(self, state, params, step=None):
        _, _, alt_err, hdg = self._errors(state)
        return {
            "nacelle_deg": jnp.degrees(state.sim.nacelle),
            "altitude_error_m": jnp.abs(alt_err),
            "heading_error_deg": jnp.degrees(jnp.abs(hdg)),
            "cas_kt": state.sim.sensors[SENSORS.index["cas"]] / U.KT,
        }


# ------------------------------------------------------------------------------------------------
# XV15-Airplane-v0: altitude, heading and airspeed tracking in airplane mode
# ------------------------------------------------------------------------------------------------
@pytree_dataclass
class AirplaneParams:
    """XV15-Airplane-v0's parameters.

    Attributes:
        authority: controls moved per unit action.
        altitude_change: m; the target altitude is the start's +- up to this (uniform).
        heading_change: rad; the target heading is north +- up to this (uniform).
        cas_range: (2,) m/s; the target CAS is uniform in it.
        departure_altitude: m of altitude error that ends the episode.
        altitude_scale, heading_scale, cas_scale: the reward's scales (m, rad, m/s).
        action_rate_weight: weight of the action-rate penalty.
    """

    authority: AxisAuthority
    altitude_change: Array
    heading_change: Array
    cas_range: Array
    departure_altitude: Array
    altitude_scale: Array
    heading_scale: Array
    cas_scale: Array
    action_rate_weight: Array


class AirplaneTask(Task):
    """XV15-Airplane-v0: fly to and hold an altitude, a heading and an airspeed in airplane mode.

    Its manual (spaces, rewards, starting state, episode end, arguments, versions):
    ``xv15gym.envs.manuals.manual("XV15-Airplane-v0")``, docs/environments.md.
    """

    env_id = "XV15-Airplane-v0"
    episode_s = 120.0
    action_layout = Layout("XV15-Airplane-v0 action", STICKS)
    target_layout = Layout(
        "airplane target",
        [
            Signal("altitude", "m", "the altitude to fly to (above the NED origin)"),
            Signal("heading", "rad", "the heading to fly"),
            Signal("cas", "m/s", "the calibrated airspeed to fly"),
        ],
    )
    observation_layout = Layout(
        "XV15-Airplane-v0 observation",
        [
            Obs("altitude_error", "m", "target altitude minus altitude", 30.0, 20.0),
            Obs("velocity_up", "m/s", "climb rate", 5.0, 20.0),
            Obs("heading_error", "rad", "target heading minus heading, wrapped", 0.5, 2 * math.pi),
            Obs("cas_error", "m/s", "target CAS minus CAS (sensed)", 10.0, 20.0),
            Obs("cas", "m/s", "calibrated airspeed (sensed)", 50.0, 6.0),
            *ATT_OBS,
            *RATE_OBS,
            ROTOR_OBS,
            *CONTROL_OBS,
        ],
    )

    def start(self, x, c):
        z = jnp.zeros((), x.gear.dtype)
        return replace(x, gear=z), replace(c, gear=z)

    def target(self, key, x, params):
        tp = params.task
        dt = x.pos_ned.dtype
        u = rng.uniform(key, 3, dt, -1.0, 1.0)
        cas = tp.cas_range[0] + 0.5 * (u[2] + 1.0) * (tp.cas_range[1] - tp.cas_range[0])
        altitude = -x.pos_ned[2] + tp.altitude_change * u[0]
        return jnp.stack([altitude, tp.heading_change * u[1], cas])

    def _errors(self, state):
        x = state.sim
        euler, _, v_h = _kin(x)
        alt_err = state.target[0] + x.pos_ned[2]
        hdg = _wrap(state.target[1] - euler[2])
        cas = x.sensors[SENSORS.index["cas"]]
        return euler, v_h, alt_err, hdg, state.target[2] - cas, cas

    def raw_observation(self, state, params):
        x = state.sim
        euler, v_h, alt_err, hdg, cas_err, cas = self._errors(state)
        return assemble(
            [
                alt_err,
                v_h[2],
                hdg,
                cas_err,
                cas,
                euler[:2],
                x.omega_body,
                _rotor_error(params.aircraft, x),
                *self.control_obs(state, params),
            ]
        )

    def reward(self, prev, new, a, params):
        tp = params.task
        _, _, alt_err, hdg, cas_err, _ = self._errors(new)
        r = (
            0.35 * jnp.exp(-jnp.abs(alt_err) / tp.altitude_scale)
            + 0.35 * jnp.exp(-jnp.abs(hdg) / tp.heading_scale)
            + 0.3 * jnp.exp(-jnp.abs(cas_err) / tp.cas_scale)
        )
        return r - self.action_penalty(prev, a, params)

    def departed(self, state, params):
        _, _, alt_err, _, _, _ = self._errors(state)
        return jnp.abs(alt_err) > params.task.departure_altitude

    def metrics(self, state, params, step=None):
        _, _, alt_err, hdg, cas_err, _ = self._errors(state)
        return {
            "altitude_error_m": jnp.abs(alt_err),
            "heading_error_deg": jnp.degrees(jnp.abs(hdg)),
            "cas_error_kt": jnp.abs(cas_err) / U.KT,
        }


# ------------------------------------------------------------------------------------------------
# XV15-Free-v0: free flight, every cockpit control (the piloted mode's env)
# ------------------------------------------------------------------------------------------------
# The cockpit's controls in absolute positions (the piloted loop's input layer,
# ``xv15gym.pilot.inputs.ACTION_NAMES``, gives them in this order).
COCKPIT = [
    Signal("long_stick", "1", "longitudinal stick (-1 full aft .. 1 full forward)", -1.0, 1.0),
    Signal("lat_stick", "1", "lateral stick (-1 full left .. 1 full right)", -1.0, 1.0),
    Signal("pedal", "1", "pedals (-1 full left .. 1 full right)", -1.0, 1.0),
    Signal("lever", "1", "thrust control lever (0 down .. 1 full up)", 0.0, 1.0),
    SWITCH,
    Signal(
        "flap", "1", "flap lever: the commanded flap over the largest setting (0 .. 1)", 0.0, 1.0
    ),
    Signal("gear", "1", "gear lever: > 0.5 down, else up", 0.0, 1.0),
    Signal("brake", "1", "wheel brakes (0 off .. 1 full)", 0.0, 1.0),
    Signal("scas", "1", "SCAS switch: > 0.5 engaged, else the SAS only", 0.0, 1.0),
]


@pytree_dataclass
class FreeParams:
    """XV15-Free-v0's parameters.

    Attributes:
        on_ground: (n,) 1 where start n is flown from rest on the ground (its trim's rotor,
            engine and governor states, ``initial.on_ground``), 0 where from the trim in the air.
        height_agl: (n,) m, the ground below start n's CG where it starts in the air.
    """

    on_ground: Array
    height_agl: Array


def _half(v: Array) -> Array:
    return jnp.where(v > 0.5, 1.0, 0.0).astype(v.dtype)


class FreeTask(Task):
    """XV15-Free-v0: free flight with every cockpit control; no target and no reward.

    The env of the piloted mode (``xv15 play``: the person is the policy) and of studies that
    want the whole aircraft: the action sets every control in its absolute position, and
    ``info`` carries the flight log's columns and what the flight display and FlightGear show
    (:meth:`metrics`). Envelope exceedances are reported (``info["envelope_exceeded"]``), not
    ended; the episode ends on a crash, a divergence or the time limit.
    """

    env_id = "XV15-Free-v0"
    episode_s = 3600.0
    airborne = False
    ends_on_envelope = False
    uses_step_info = True
    action_layout = Layout("XV15-Free-v0 action", COCKPIT)
    target_layout = Layout("free flight target", [])
    observation_layout = Layout(
        "XV15-Free-v0 observation",
        [
            *ATT_OBS,
            Obs("heading_sin", "1", "sine of the heading", 1.0, 1.0),
            Obs("heading_cos", "1", "cosine of the heading", 1.0, 1.0),
            *RATE_OBS,
            Obs("cas", "m/s", "calibrated airspeed (sensed)", 50.0, 6.0),
            Obs("height_agl", "m", "CG height above the ground", 100.0, 200.0),
            Obs("velocity_forward", "m/s", "ground speed forward (heading axes)", 50.0, 10.0),
            *CLIMB_OBS,
            Obs("north", "m", "CG north of the start", 1000.0, 1000.0),
            Obs("east", "m", "CG east of the start", 1000.0, 1000.0),
            *NACELLE_OBS,
            Obs("flap", "rad", "flap position", 1.0, 2.0),
            Obs("gear", "1", "gear position (0 up .. 1 down)", 1.0, 1.0),
            ROTOR_OBS,
            *[Obs(f"{s.name}_control", "1", s.description, 1.0, 1.0) for s in COCKPIT],
        ],
    )

    def place(self, p, x, c, start, params):
        tp = params.task
        f = x.pos_ned.dtype
        ground = tp.on_ground[start] > 0.5
        # On the ground: thrust lever down, brakes off, the trim's flaps, gear and nacelles.
        cg = replace(c, collective=jnp.zeros((), f), gear=jnp.ones((), f))
        xg = on_ground(p, x, cg)
        x = jax.tree_util.tree_map(lambda a, b: jnp.where(ground, a, b), xg, x)
        c = jax.tree_util.tree_map(lambda a, b: jnp.where(ground, a, b), cg, c)
        return x, c, jnp.where(ground, -xg.pos_ned[2], tp.height_agl[start]).astype(f)

    def perturbation(self, start, params):
        # None on the ground: an offset there would sink the wheels or lift them off.
        air = 1.0 - params.task.on_ground[start]
        return jax.tree_util.tree_map(lambda a: air * a, params.perturbation)

    def target(self, key, x, params):
        return jnp.zeros(0, x.pos_ned.dtype)

    def controls(self, state, a, params):
        t = state.trim
        f = t.long_stick.dtype
        flap_max = params.aircraft.flap_settings[-1]
        return replace(
            t,
            long_stick=jnp.clip(a[0], -1.0, 1.0).astype(f),
            lat_stick=jnp.clip(a[1], -1.0, 1.0).astype(f),
            pedal=jnp.clip(a[2], -1.0, 1.0).astype(f),
            collective=jnp.clip(a[3], 0.0, 1.0).astype(f),
            nacelle_switch=jnp.where(a[4] > 0.5, 1.0, jnp.where(a[4] < -0.5, -1.0, 0.0)).astype(f),
            flap=(jnp.clip(a[5], 0.0, 1.0) * flap_max).astype(f),
            gear=_half(a[6]),
            brake=jnp.clip(a[7], 0.0, 1.0).astype(f),
            scas=_half(a[8]),
        )

    def hold_action(self, trim, params):
        """The cockpit set where the start's controls are (the inverse of :meth:`controls`;
        the nacelle switch centred)."""
        return jnp.stack(
            [
                trim.long_stick,
                trim.lat_stick,
                trim.pedal,
                trim.collective,
                jnp.zeros_like(trim.long_stick),
                trim.flap / params.aircraft.flap_settings[-1],
                trim.gear,
                trim.brake,
                trim.scas,
            ]
        ).astype(trim.long_stick.dtype)

    def raw_observation(self, state, params):
        x = state.sim
        euler, _, v_h = _kin(x)
        c = self.controls(state, state.last_action, params)
        height = -x.pos_ned[2] - state.atmosphere.ground_altitude
        return assemble(
            [
                euler[:2],
                jnp.sin(euler[2]),
                jnp.cos(euler[2]),
                x.omega_body,
                x.sensors[SENSORS.index["cas"]],
                height,
                v_h,
                x.pos_ned[:2],
                x.nacelle,
                x.fcc.nacelle_target,
                x.flap,
                x.gear,
                _rotor_error(params.aircraft, x),
                c.long_stick,
                c.lat_stick,
                c.pedal,
                c.collective,
                c.nacelle_switch,
                c.flap / params.aircraft.flap_settings[-1],
                c.gear,
                c.brake,
                c.scas,
            ]
        )

    def reward(self, prev, new, a, params):
        return jnp.zeros((), a.dtype)

    def metrics(self, state, params, step=None):
        """The flight log's columns (``simulate.LOG_COLUMNS`` and ``PILOT_COLUMNS``) and
        :data:`FREE_EXTRA` (the flight display's and FlightGear's other values)."""
        from xv15gym.simulate import log_row, pilot_row

        x = state.sim
        p = params.aircraft
        c = self.controls(state, state.last_action, params)
        row = log_row(p, x, step, c, step.diverged)
        row = {k: v for k, v in row.items() if not k.startswith("_")}
        row.update(pilot_row(x, step, c))
        o = step.outputs
        phi, theta = o.euler[0], o.euler[1]
        pr, qr, rr = x.omega_body[0], x.omega_body[1], x.omega_body[2]
        # Euler-angle rates from the body rates (the kinematic equations; cos theta kept off 0).
        cth = jnp.where(jnp.abs(jnp.cos(theta)) < 1e-4, 1e-4, jnp.cos(theta))
        sph, cph = jnp.sin(phi), jnp.cos(phi)
        v_ned = mat_vec(dcm_ned_from_body(x.quat), x.vel_body)
        lo, hi = corridor_band(params.limits, x.nacelle)
        lim = jnp.stack([p.elevator_limit, p.aileron_limit, p.rudder_limit])
        surf = x.surfaces / lim
        airborne = o.weight_on_wheels <= 0.0
        row.update(
            alpha_deg=jnp.degrees(o.alpha),
            beta_deg=jnp.degrees(o.beta),
            phi_dot_deg_s=jnp.degrees(pr + (qr * sph + rr * cph) * jnp.tan(theta)),
            theta_dot_deg_s=jnp.degrees(qr * cph - rr * sph),
            psi_dot_deg_s=jnp.degrees((qr * sph + rr * cph) / cth),
            v_north_m_s=v_ned[0],
            v_east_m_s=v_ned[1],
            v_down_m_s=v_ned[2],
            u_m_s=x.vel_body[0],
            v_m_s=x.vel_body[1],
            w_m_s=x.vel_body[2],
            ax_m_s2=o.accel_body[0],
            ay_m_s2=o.accel_body[1],
            az_m_s2=o.accel_body[2],
            rotor_azimuth_deg=jnp.degrees(jnp.mod(x.psi, 2.0 * jnp.pi)),
            elevator=surf[0],
            aileron=surf[1],
            rudder=surf[2],
            height_agl_m=o.height_agl,
            nacelle_target_deg=jnp.degrees(x.fcc.nacelle_target),
            corridor_low_kt=lo / U.KT,
            corridor_high_kt=hi / U.KT,
            lever=c.collective,
            brake=c.brake,
            # In the air only (on the ground with the lever down the rotor runs slow).
            envelope_exceeded=(envelope_exceeded(p, x, params.limits) & airborne).astype(
                x.gear.dtype
            ),
            crash_code=x.crash,
        )  # engine_failed_left / _right: every task's info has them (core.engine_metrics)
        warn, margin = stall_warning(
            params.limits,
            o.alpha,
            x.sensors[SENSORS.index["cas"]],
            x.nacelle,
            x.flap,
            airborne,
        )
        row.update(stall_warning=warn.astype(x.gear.dtype), stall_margin_deg=jnp.degrees(margin))
        return row


# The names of XV15-Free-v0's ``info`` besides the log's columns, with their meaning.
FREE_EXTRA = [
    ("alpha_deg", "angle of attack, deg"),
    ("beta_deg", "angle of sideslip, deg"),
    ("phi_dot_deg_s", "roll-angle rate, deg/s"),
    ("theta_dot_deg_s", "pitch-angle rate, deg/s"),
    ("psi_dot_deg_s", "heading rate, deg/s"),
    ("v_north_m_s", "velocity over the earth, north, m/s"),
    ("v_east_m_s", "velocity over the earth, east, m/s"),
    ("v_down_m_s", "velocity over the earth, down, m/s"),
    ("u_m_s", "body-axis velocity over the earth, forward, m/s"),
    ("v_m_s", "body-axis velocity over the earth, right, m/s"),
    ("w_m_s", "body-axis velocity over the earth, down, m/s"),
    ("ax_m_s2", "specific force at the CG, body x, m/s^2"),
    ("ay_m_s2", "specific force at the CG, body y, m/s^2"),
    ("az_m_s2", "specific force at the CG, body z, m/s^2 (-9.81 at rest)"),
    ("rotor_azimuth_deg", "azimuth of blade 1, deg"),
    ("elevator", "elevator position over its limit, -1..1"),
    ("aileron", "flaperon aileron position over its limit, -1..1"),
    ("rudder", "rudder position over its limit, -1..1"),
    ("height_agl_m", "CG height above the ground, m"),
    ("nacelle_target_deg", "the FCC's nacelle detent target, deg"),
    ("corridor_low_kt", "the conversion corridor's lowest CAS at this nacelle angle, kt"),
    ("corridor_high_kt", "the conversion corridor's highest CAS at this nacelle angle, kt"),
    ("lever", "thrust control lever, 0..1"),
    ("brake", "wheel brakes, 0..1"),
    ("envelope_exceeded", "1 outside the envelope in the air (envelope.toml; not ended)"),
    ("crash_code", "the latched crash (model.contact.CRASH_REASONS), 0 none"),
    ("engine_failed_left", "1 once the left engine has failed this episode"),
    ("engine_failed_right", "1 once the right engine has failed this episode"),
    ("stall_warning", "1 while the stall warning sounds (envs.envelope.stall_warning)"),
    ("stall_margin_deg", "angle of attack below the wing's CL max (GTRS table), deg"),
]


TASKS = {t.env_id: t for t in (HoverTask(), ConversionTask(), AirplaneTask(), FreeTask())}
