"""The functional core of the XV-15 environments: pure ``reset_env`` and ``step_env`` on pytrees.

The interface is gymnax's ``Environment`` (``default_params``, ``reset_env(key, params)``,
``step_env(key, state, action, params)``, ``reset``/``step`` with autoreset in the same step,
``observation_space(params)``, ``action_space(params)``, ``num_actions``), so gymnax-style trainers
(rejax, PureJaxRL loops) run it unchanged; the Gymnasium shells (``gym_env``, ``vector``, ``sb3``)
are thin adapters over it. Everything that varies between episodes or aircraft is in
:class:`EnvParams`, an argument: a ``vmap`` over params is domain randomisation (mass, CG,
wind, turbulence, SCAS on or off), and the aircraft itself (``Params`` with its FCC) is a member.

One env step is ``action_repeat`` steps of the model (``integrate.step``, 0.02 s each by default,
the FCC running once per model step), all inside one call. The action is the pilot's controls
through the FCC (``tasks``); the episode's end:

- terminated: the aircraft's fate (:data:`REASONS`): the model diverged, a crash (rotor or
  airframe strike, the gear beyond its stroke, the CG below the ground: ``model.contact``,
  latched by the model's step, so one inside ``action_repeat`` counts), the wheels touching
  the ground in a task flown in the air,
  a departure from the task (the task's limits), an envelope exceedance (``envelope.toml``:
  bank, pitch, load factor, rotor speed, the conversion corridor's speeds), a non-finite action,
  or the task's success;
- truncated: the time limit only (``max_steps_in_episode``).

A diverged step holds the last good state: observations and rewards are never NaN.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from xv15gym.envs.envelope import Limits, envelope_exceeded
from xv15gym.envs.spaces import Box
from xv15gym.envs.tasks import Task
from xv15gym.model import rng
from xv15gym.model.atmosphere import dryden_initial, dryden_stationary
from xv15gym.model.initial import TRIM_CONDITION, Perturbation, from_trim, perturb
from xv15gym.model.integrate import SimConfig
from xv15gym.model.integrate import step as model_step
from xv15gym.model.params import Params
from xv15gym.model.pytree import pytree_dataclass, replace, static_field
from xv15gym.model.types import Controls, Environment, State, sim_time

Array = jax.Array

# Why an episode was terminated (``info["reason"]``); 0: not terminated.
REASONS = (
    "none",
    "diverged",
    "crash",
    "ground contact",
    "departure",
    "envelope",
    "invalid action",
    "success",
)
REASON = {name: i for i, name in enumerate(REASONS)}


@pytree_dataclass
class StartSet:
    """Trim library entries an episode starts from (one drawn per episode), stacked.

    Attributes:
        z: (n, 21) trim unknowns; pv: (n, 8) conditions; accel: (n, 3) specific force.
    """

    z: Array
    pv: Array
    accel: Array


@pytree_dataclass
class EnvParams:
    """Everything an episode depends on besides the task (an argument of reset and step).

    Attributes:
        aircraft: the aircraft (``Params`` with its FCC).
        starts: the trim library entries an episode starts from.
        scas: SCAS switch, 1 on (the default) or 0 (SAS only).
        wind_speed: m/s; each episode's steady wind blows from a uniform random direction at a
            uniform random speed up to this.
        turbulence_w20: Dryden intensity (wind speed at 20 ft), m/s; 0 calm.
        mass_offset: kg added to the start's mass.
        cg_offset: (3,) m added to the aircraft's CG (structure axes: x forward, z down).
        perturbation: standard deviations of the start's offsets (``initial.perturb``).
        height_agl: m from the start point down to the ground.
        engine_failed: (2,) the engines that fail (1) in an episode, left and right
            (``Environment.engine_failed``): fault studies and domain randomisation.
        engine_failure_time: s after the start at which they fail (0: from the start).
        limits: the envelope limits.
        task: the task's own parameters (``tasks``).
        max_steps_in_episode: time limit, env steps (truncation; an int32 array, so that
            another time limit does not compile the programs again).
        action_repeat: model steps per env step.
        sim: the model's integration settings.
    """

    aircraft: Params
    starts: StartSet
    scas: Array
    wind_speed: Array
    turbulence_w20: Array
    mass_offset: Array
    cg_offset: Array
    perturbation: Perturbation
    height_agl: Array
    engine_failed: Array
    engine_failure_time: Array
    limits: Limits
    task: Any
    max_steps_in_episode: Array
    action_repeat: int = static_field(default=1)
    sim: SimConfig = static_field(default=SimConfig())

    @property
    def dt(self) -> float:
        """Seconds per env step."""
        return self.action_repeat * self.sim.dt


@pytree_dataclass
class EnvState:
    """The state of one episode.

    Attributes:
        sim: the aircraft's simulation state (FCC included).
        trim: the start's trimmed controls (the action moves the controls from them).
        mass: the aircraft's mass this episode, kg.
        atmosphere: this episode's wind, turbulence, ground and engine failures (latched: an
            engine once failed stays failed; ``XV15Env.fail_engine`` fails one at any time).
        target: the task's targets (``Task.target_layout``).
        last_action: the previous action (an observation and the action-rate penalty).
        steps: env steps taken this episode.
        aux: the task's own running values (``Task.aux_size``).
    """

    sim: State
    trim: Controls
    mass: Array
    atmosphere: Environment
    target: Array
    last_action: Array
    steps: Array
    aux: Array


def _hold(dead: Array, x: State, xn: State) -> State:
    """``x`` where ``dead``, else ``xn``: one select on the flattened states (a select per
    member is a kernel launch each on the CPU)."""
    fx, unravel = ravel_pytree(x)
    return unravel(jnp.where(dead, fx, ravel_pytree(xn)[0]))


# Every task's ``info`` on the engines (:func:`engine_metrics`).
ENGINE_INFO = ("engine_failed_left", "engine_failed_right")


def engine_metrics(state: EnvState) -> dict:
    """Every task's ``info`` on the engines: 1 once the left (right) engine has failed."""
    return dict(zip(ENGINE_INFO, state.atmosphere.engine_failed, strict=True))


def fail_engines(state: EnvState, failed: Array) -> EnvState:
    """``state`` with the engines of ``failed`` (left, right; 1 failed) failed as well, latched:
    an engine once failed stays failed to the episode's end."""
    atm = state.atmosphere
    return replace(
        state, atmosphere=replace(atm, engine_failed=jnp.maximum(atm.engine_failed, failed))
    )


def _select(done: Array, a, b):
    """Leaves of ``a`` where ``done``, of ``b`` elsewhere."""
    return jax.tree_util.tree_map(lambda u, v: jnp.where(done, u, v), a, b)


class XV15FunctionalEnv:
    """A task of the XV-15 as a pure JAX environment (gymnax's ``Environment`` interface).

    Args:
        task: the task (``tasks.HoverTask`` etc.).
        params: its default parameters (``envs.make_params``).
    """

    def __init__(self, task: Task, params: EnvParams):
        self.task = task
        self._default = params

    # -- gymnax interface ---------------------------------------------------------------------
    @property
    def default_params(self) -> EnvParams:
        return self._default

    @property
    def name(self) -> str:
        return self.task.env_id

    @property
    def num_actions(self) -> int:
        return self.task.action_layout.size

    def action_space(self, params: EnvParams | None = None) -> Box:
        lay = self.task.action_layout
        return Box(lay.low(), lay.high(), (lay.size,))

    def observation_space(self, params: EnvParams | None = None) -> Box:
        lay = self.task.observation_layout
        return Box(lay.low(), lay.high(), (lay.size,))

    def reset(self, key: Array, params: EnvParams | None = None) -> tuple[Array, EnvState]:
        return self.reset_env(key, self._default if params is None else params)

    def step(
        self, key: Array, state: EnvState, action: Array, params: EnvParams | None = None
    ) -> tuple[Array, EnvState, Array, Array, dict]:
        """``step_env`` with the autoreset of gymnax: where the episode ended, the returned
        observation and state are those of a new episode (reward, done and info of the
        step that ended it)."""
        params = self._default if params is None else params
        k_step, k_reset = rng.split(key)
        obs, st, reward, done, info = self.step_env(k_step, state, action, params)
        obs_re, st_re = self.reset_env(k_reset, params)
        return _select(done, obs_re, obs), _select(done, st_re, st), reward, done, info

    # -- the episode --------------------------------------------------------------------------
    def aircraft(self, state: EnvState, params: EnvParams) -> Params:
        """The aircraft flown in ``state``: the episode's mass and the CG offset applied."""
        a = params.aircraft
        return replace(a, mass=state.mass, cg_ref=a.cg_ref + params.cg_offset)

    def reset_env(
        self, key: Array, params: EnvParams, start: Array | int = -1
    ) -> tuple[Array, EnvState]:
        """A new episode: a start drawn from ``params.starts`` (or the one of index ``start``
        where it is not negative), the wind and turbulence of the episode, the ground
        ``height_agl`` below the start, the task's targets, the seeded perturbation (sensors
        and FCC synchronised)."""
        k_start, k_pert, k_wind, k_target, k_turb = rng.split(key, 5)
        ac = params.aircraft
        dt = ac.mass.dtype
        st = params.starts
        n = st.z.shape[0]
        i = jnp.minimum(jnp.floor(rng.uniform(k_start, 1, dt)[0] * n).astype(jnp.int32), n - 1)
        i = jnp.where(jnp.asarray(start) >= 0, jnp.clip(jnp.asarray(start), 0, n - 1), i)
        z, pv, acc = st.z[i], st.pv[i], st.accel[i]
        mass = pv[TRIM_CONDITION.index["mass"]].astype(dt) + params.mass_offset
        p = replace(ac, mass=mass, cg_ref=ac.cg_ref + params.cg_offset)
        x, c = from_trim(p, z, pv, acc, scas=params.scas)
        x, c = self.task.start(x, c)
        x, c, height_agl = self.task.place(p, x, c, i, params)
        u_wind = rng.uniform(k_wind, 2, dt)
        speed = params.wind_speed * u_wind[0]
        heading = 2.0 * jnp.pi * u_wind[1]
        # The wind blows from ``heading`` (the velocity of the air mass points the other way).
        wind = -speed * jnp.stack([jnp.cos(heading), jnp.sin(heading), jnp.zeros((), dt)])
        altitude = -x.pos_ned[2]
        env = Environment(
            wind_ned=wind,
            temperature_offset=jnp.zeros((), dt),
            turbulence_w20=jnp.asarray(params.turbulence_w20, dt),
            ground_altitude=altitude - height_agl,
            gust_body=jnp.zeros(3, dt),
            engine_failed=jnp.zeros(2, dt),
        )
        turb = jnp.where(params.turbulence_w20 > 0.0, 1.0, 0.0).astype(dt)
        x = replace(
            x,
            turbulence=jax.tree_util.tree_map(
                lambda a, b: turb * a + (1.0 - turb) * b,
                dryden_stationary(k_turb, dt),
                dryden_initial(dt),
            ),
        )
        target = self.task.target(k_target, x, params)
        x = perturb(k_pert, p, x, c, env, self.task.perturbation(i, params))
        state = EnvState(
            sim=x,
            trim=c,
            mass=mass,
            atmosphere=env,
            target=target,
            last_action=self.task.hold_action(c, params).astype(dt),
            steps=jnp.zeros((), jnp.int32),
            aux=jnp.zeros(self.task.aux_size, dt),
        )
        return self.task.observe(state, params), state

    def step_env(
        self, key: Array, state: EnvState, action: Array, params: EnvParams
    ) -> tuple[Array, EnvState, Array, Array, dict]:
        """One env step: the action through the FCC for ``action_repeat`` model steps.

        Returns:
            (observation, state, reward, done, info) with done = terminated | truncated and
            ``info``: ``terminated``, ``truncated``, ``reason`` (:data:`REASONS`), ``discount``
            (0 where terminated) and the task's metrics (``Task.metrics``).
        """
        dt = params.aircraft.mass.dtype
        a = jnp.reshape(jnp.asarray(action, dt), (self.task.action_layout.size,))
        finite = jnp.all(jnp.isfinite(a))
        # Out-of-range actions are clipped to the action space; non-finite ones end the episode
        # (reason "invalid action") without reaching the model.
        a = jnp.where(finite, jnp.clip(a, -1.0, 1.0), 0.0)
        c = self.task.controls(state, a, params)
        p = self.aircraft(state, params)

        keep = self.task.uses_step_info
        # The episode's engine failures once their time has come.
        due = (sim_time(state.sim) >= params.engine_failure_time).astype(dt)
        atmosphere = fail_engines(state, due * params.engine_failed).atmosphere

        def one(carry, k):
            x, dead, _, _ = carry
            xn, info = model_step(p, x, c, atmosphere, k, params.sim)
            dead_n = dead | info.diverged
            # The wheels on the ground (the gear's loads of the step's new state).
            wow = info.outputs.weight_on_wheels > 0.0
            return (_hold(dead_n, x, xn), dead_n, wow, info if keep else None), None

        carry = (state.sim, jnp.asarray(False), jnp.asarray(False), None)
        if params.action_repeat == 1:
            (x, diverged, on_wheels, last), _ = one(carry, key)
        else:
            keys = rng.split(key, params.action_repeat)
            if keep:  # the scan's carry holds the last step's info: its shapes, zeros first
                shapes = jax.eval_shape(lambda cr: one(cr, keys[0])[0][3], carry)
                carry = (
                    *carry[:3],
                    jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes),
                )
            (x, diverged, on_wheels, last), _ = jax.lax.scan(one, carry, keys)
        new = replace(state, sim=x, last_action=a, steps=state.steps + 1, atmosphere=atmosphere)
        new = replace(new, aux=self.task.update_aux(state, new, params))
        success = self.task.success(new, params)
        reason = jnp.select(
            [
                ~finite,
                diverged,
                x.crash > 0,  # latched by the model at the step it happened
                on_wheels & self.task.airborne,
                self.task.departed(new, params),
                envelope_exceeded(p, x, params.limits) & self.task.ends_on_envelope,
                success,
            ],
            [
                REASON["invalid action"],
                REASON["diverged"],
                REASON["crash"],
                REASON["ground contact"],
                REASON["departure"],
                REASON["envelope"],
                REASON["success"],
            ],
            REASON["none"],
        ).astype(jnp.int32)
        terminated = reason > 0
        truncated = (new.steps >= params.max_steps_in_episode) & ~terminated
        reward = self.task.reward(state, new, a, params)
        reward = jnp.where(success, reward + self.task.success_bonus, reward)
        reward = jnp.where(finite & ~diverged, reward, 0.0).astype(dt)
        obs = self.task.observe(new, params)
        info = {
            "terminated": terminated,
            "truncated": truncated,
            "reason": reason,
            "discount": 1.0 - terminated.astype(dt),
            **engine_metrics(new),
            **self.task.metrics(new, params, last),
        }
        return obs, new, reward, terminated | truncated, info
