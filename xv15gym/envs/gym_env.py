"""The Gymnasium shell of one XV-15: a ``gymnasium.Env`` over the functional core.

The shell owns the episode state (on the device, as one flat vector) and the PRNG key, and makes
one jitted call per ``step``; it checks the action on the host first (a clear error for a
non-finite, wrongly shaped or non-numeric action; out-of-range values are clipped to the action
space, as documented) and returns numpy observations and plain Python values in a fresh ``info``
dict each call. The compiled functions are shared by every env of the same id and keywords in a
process (a new env does not compile again).
"""

from __future__ import annotations

import dataclasses
import functools
import json
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from xv15gym.display import Readout
from xv15gym.envs.core import (
    REASONS,
    EnvParams,
    EnvState,
    XV15FunctionalEnv,
    engine_metrics,
    fail_engines,
)
from xv15gym.envs.envelope import corridor_band
from xv15gym.envs.make import ENGINE_FAILURES, make_env
from xv15gym.model import rng
from xv15gym.model import units as U
from xv15gym.model.frames import dcm_ned_from_body, euler_from_quat
from xv15gym.model.pytree import replace
from xv15gym.model.signals import SENSORS
from xv15gym.model.types import sim_time
from xv15gym.model.vec import assemble, mat_vec

# The display's readout (display.Readout fields, in order) from an episode state.
READOUT_FIELDS = (
    "phi_deg",
    "theta_deg",
    "psi_deg",
    "cas_kt",
    "altitude_ft",
    "vertical_speed_fpm",
    "rotor_rpm",
    "nacelle_deg",
    "nacelle_target_deg",
    "flap_deg",
    "gear",
    "scas_on",
    "corridor_low_kt",
    "corridor_high_kt",
    "time_s",
)


def readout(state: EnvState, params: EnvParams) -> jax.Array:
    """The flight display's values (:data:`READOUT_FIELDS`) of an episode state."""
    x = state.sim
    e = jnp.degrees(euler_from_quat(x.quat))
    v = mat_vec(dcm_ned_from_body(x.quat), x.vel_body)
    lo, hi = corridor_band(params.limits, x.nacelle)
    alt = params.aircraft.origin_alt - x.pos_ned[2]
    return jnp.stack(
        [
            e[0],
            e[1],
            jnp.mod(e[2], 360.0),
            x.sensors[SENSORS.index["cas"]] / U.KT,
            alt / U.FT,
            -v[2] / U.FPM,
            x.rotor_speed / U.RPM,
            jnp.degrees(x.nacelle),
            jnp.degrees(x.fcc.nacelle_target),
            jnp.degrees(x.flap),
            x.gear,
            x.fcc.scas_prev,
            lo / U.KT,
            hi / U.KT,
            sim_time(x),
        ]
    ).astype(jnp.float32)


def pack(obs, reward, info: dict, time, metric_names) -> jax.Array:
    """One float32 vector (one transfer to the host) of a step's results:
    [obs..., reward, terminated, truncated, reason, metrics (``metric_names``)..., time]."""
    f = jnp.float32
    cols = [reward, info["terminated"], info["truncated"], info["reason"]]
    cols += [info[m] for m in metric_names] + [time]
    return assemble([obs.astype(f), *(v.astype(f) for v in cols)])


def key_of_seed(seed: int) -> jax.Array:
    """The PRNG key of a Gymnasium seed, any non-negative integer: ``PRNGKey`` of its low 32
    bits (which is all ``PRNGKey`` keeps without x64), each further 32 bits folded in, so that
    seeds 2**32 apart give different episodes. ValueError for a negative seed."""
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    key = jax.random.PRNGKey(seed & 0xFFFFFFFF)
    seed >>= 32
    while seed:
        key = jax.random.fold_in(key, seed & 0xFFFFFFFF)
        seed >>= 32
    return key


def reset_row(core: XV15FunctionalEnv, key, params, start, metric_names) -> tuple:
    """A new episode's (state, packed row): its observation, zero reward, not ended, the
    task's metrics and its clock, packed as a step's row (:func:`pack`). A task whose metrics
    read the model's step (``Task.uses_step_info``: XV15-Free-v0's flight-log columns) has
    none before its first step: its columns are zeros here, which the shells leave out."""
    obs, st = core.reset_env(key, params, start)
    z = jnp.zeros((), obs.dtype)
    metrics = engine_metrics(st)
    metrics |= {} if core.task.uses_step_info else core.task.metrics(st, params)
    metrics = {m: metrics.get(m, z) for m in metric_names}
    info = {"terminated": z, "truncated": z, "reason": z, **metrics}
    return st, pack(obs, z, info, sim_time(st.sim), metric_names)


def readout_of(values) -> Readout:
    """A ``display.Readout`` of the values of :func:`readout`."""
    v = np.asarray(values, dtype=np.float64)
    d = dict(zip(READOUT_FIELDS, v.tolist(), strict=True))
    corridor = (d.pop("corridor_low_kt"), d.pop("corridor_high_kt"))
    return Readout(**{**d, "scas_on": d["scas_on"] > 0.5, "corridor_kt": corridor})


class Programs:
    """The jitted programs of one task and configuration structure, shared by every env of
    that structure in the process.

    The aircraft is a constant of the programs; the rest of the ``EnvParams`` (the
    configuration: starts, SCAS, wind, limits, task parameters) comes in as one flat vector,
    so envs that differ only in their keywords' values run the same compiled programs.
    ``reset(key, start, cfg)`` and ``step(flat, key, action, cfg)`` each return ``(flat, key,
    out)`` with ``out`` = [obs..., reward, terminated, truncated, reason, metrics..., time] as
    one float32 vector (one transfer to the host per call).
    """

    def __init__(self, core: XV15FunctionalEnv, unravel_cfg):
        params = core.default_params
        aircraft = params.aircraft
        self.core = core

        def full(cfg):
            return replace(unravel_cfg(cfg), aircraft=aircraft)

        self.params_of = full
        _, st0 = jax.eval_shape(core.reset_env, jax.random.PRNGKey(0), params)
        zeros = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), st0)
        _, self.unravel = ravel_pytree(zeros)
        _, _, _, _, info = jax.eval_shape(
            core.step_env, jax.random.PRNGKey(0), st0, jnp.zeros(core.num_actions), params
        )
        skip = ("terminated", "truncated", "reason", "discount")
        self.metric_names = sorted(k for k in info if k not in skip)

        def reset(key, start, cfg):
            key, k = rng.split(key)
            st, out = reset_row(core, k, full(cfg), start, self.metric_names)
            return ravel_pytree(st)[0], key, out

        def step(flat, key, action, cfg):
            key, k = rng.split(key)
            obs, st, reward, _, info = core.step_env(k, self.unravel(flat), action, full(cfg))
            out = pack(obs, reward, info, sim_time(st.sim), self.metric_names)
            return ravel_pytree(st)[0], key, out

        self.batched: dict = {}  # the vector env's programs (vector._batched)
        self.reset = jax.jit(reset)
        self.step = jax.jit(step)
        self.readout = jax.jit(lambda flat, cfg: readout(self.unravel(flat), full(cfg)))
        self.trim = jax.jit(lambda flat: self.unravel(flat).trim)
        self.hold = jax.jit(
            lambda flat, cfg: core.task.hold_action(self.unravel(flat).trim, full(cfg))
        )

        self.fail = jax.jit(
            lambda flat, failed: ravel_pytree(fail_engines(self.unravel(flat), failed))[0]
        )


_PROGRAMS: dict = {}


class Compiled:
    """One env configuration: its core, params, configuration vector and shared programs."""

    def __init__(self, core: XV15FunctionalEnv):
        self.core = core
        self.params = core.default_params
        cfg_tree = replace(self.params, aircraft=None)
        self.cfg, unravel_cfg = ravel_pytree(cfg_tree)
        shapes = tuple((a.shape, a.dtype) for a in jax.tree_util.tree_leaves(cfg_tree))
        key = (core.task.env_id, jax.tree_util.tree_structure(cfg_tree), shapes)
        if key not in _PROGRAMS:
            _PROGRAMS[key] = Programs(core, unravel_cfg)
        self.programs = _PROGRAMS[key]
        self.metric_names = self.programs.metric_names
        self.unravel = self.programs.unravel

    def reset(self, key, start):
        return self.programs.reset(key, start, self.cfg)

    def step(self, flat, key, action):
        return self.programs.step(flat, key, action, self.cfg)

    def readout(self, flat):
        return self.programs.readout(flat, self.cfg)


@functools.lru_cache(maxsize=32)
def _compiled(env_id: str, kwargs_json: str) -> Compiled:
    return Compiled(make_env(env_id, **json.loads(kwargs_json)))


def compiled(env_id: str, kwargs: dict) -> Compiled:
    """The :class:`Compiled` of an env id and its keywords (made once per process)."""
    try:
        key = json.dumps(kwargs, sort_keys=True)
    except TypeError:  # a value JSON cannot hold: made anew (its programs are still shared)
        return Compiled(make_env(env_id, **kwargs))
    return _compiled(env_id, key)


def check_action(action: Any, shape: tuple[int, ...], what: str = "action") -> np.ndarray:
    """The action as float32, or a ValueError saying what is wrong with it (not numeric, wrong
    shape, not finite). Values outside the action space are left for the core to clip."""
    try:
        a = np.asarray(action, dtype=np.float32)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be numeric with shape {shape}, got {action!r}") from None
    if a.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite, got {a.tolist()}")
    return a


class XV15Env(gym.Env):
    """An XV-15 task as a Gymnasium env (the manuals: ``xv15gym.envs.manuals``, the README).

    Args:
        env_id: ``XV15-Helo-v0``, ``XV15-Conversion-v0`` or ``XV15-Airplane-v0``.
        render_mode: None, ``"rgb_array"`` or ``"human"``.
        **kwargs: the task's keywords (``xv15gym.envs.make``), each checked.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(self, env_id: str = "XV15-Helo-v0", render_mode: str | None = None, **kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self._c = compiled(env_id, kwargs)
        core = self._c.core
        self.env_id = env_id
        self.task = core.task
        self.params = core.default_params
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.params.dt)}
        self.action_space = core.action_space().to_gymnasium()
        self.observation_space = core.observation_space().to_gymnasium()
        self._n_obs = self.observation_space.shape[0]
        self._start_names = _start_names(env_id, kwargs)
        self._kwargs = dict(kwargs)
        self._flat = None
        self._key = None
        self._ended = None
        self._display = None
        self._window = None

    def __getstate__(self) -> dict:
        # Pickled without its compiled programs, display or window (remade on unpickling):
        # the episode state and key as numpy arrays.
        d = dict(self.__dict__, _c=None, _display=None, _window=None)
        for k in ("_flat", "_key"):
            if d[k] is not None:
                d[k] = np.asarray(d[k])
        return d

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)
        self._c = compiled(self.env_id, self._kwargs)
        for k in ("_flat", "_key"):
            if d[k] is not None:
                setattr(self, k, jnp.asarray(d[k]))

    @property
    def start_names(self) -> list[str]:
        """The trim library entries this env's episodes start from (``options={"start": ...}``)."""
        return list(self._start_names)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._key is None:
            seed_ = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
            self._key = key_of_seed(seed_)
        start = -1
        if options:
            bad = sorted(set(options) - {"start"})
            if bad:
                raise ValueError(f"unknown reset option(s) {bad}; known: ['start']")
            name = options.get("start")
            if name is not None:
                if name not in self._start_names:
                    raise ValueError(f"start {name!r} is not one of {self._start_names}")
                start = self._start_names.index(name)
        self._flat, self._key, out = self._c.reset(self._key, jnp.asarray(start, jnp.int32))
        obs, _, _, _, info = self._unpack(out, metrics=not self.task.uses_step_info)
        self._ended = None
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if self._flat is None:
            raise RuntimeError("call reset() before step()")
        if self._ended is not None:
            # Gymnasium leaves a step after termination undefined: the wreck is not flown on.
            obs, info = self._ended
            gym.logger.warn(
                "step() called after the episode terminated "
                f"({info['reason']}): its last observation again, with reward 0; call reset()"
            )
            return obs.copy(), 0.0, True, False, dict(info)
        a = check_action(action, self.action_space.shape)
        self._flat, self._key, out = self._c.step(self._flat, self._key, a)
        obs, reward, term, trunc, info = self._unpack(out)
        if term:
            self._ended = (obs.copy(), dict(info))
        if self.render_mode == "human":
            self.render()
        return obs, reward, term, trunc, info

    def _unpack(self, out, metrics: bool = True):
        """(obs, reward, terminated, truncated, info) of a packed row (:func:`pack`)."""
        out = np.array(out)  # writable (a view of a JAX array is read-only)
        n = self._n_obs
        reward, term, trunc, reason = out[n : n + 4]
        # Python floats in one call (``tolist``), not one conversion per metric.
        names = self._c.metric_names
        info = dict(zip(names, out[n + 4 : -1].tolist(), strict=True)) if metrics else {}
        info["reason"] = REASONS[int(reason)]
        info["time_s"] = round(float(out[-1]), 6)  # float32's clock, to the microsecond
        return out[:n], float(reward), bool(term), bool(trunc), info

    @property
    def flat_state(self) -> jax.Array:
        """The episode state as the env holds it, one flat vector on the device (``unravel``
        gives the ``EnvState``; inside a jitted function it costs nothing)."""
        if self._flat is None:
            raise RuntimeError("call reset() before reading the state")
        return self._flat

    def unravel(self, flat: jax.Array) -> EnvState:
        """The ``EnvState`` of a flat state vector (:attr:`flat_state`)."""
        return self._c.unravel(flat)

    def trim_controls(self) -> dict[str, float]:
        """The controls the episode started from (its trim, or on the ground the lever down),
        by ``Controls`` member: where the piloted loop sets the cockpit at a reset."""
        if self._flat is None:
            raise RuntimeError("call reset() before reading the start's controls")
        c = self._c.programs.trim(self._flat)
        return {f.name: float(getattr(c, f.name)) for f in dataclasses.fields(c)}

    def hold_action(self) -> np.ndarray:
        """The action that holds the controls the episode started from: zeros for the tasks
        whose actions move the controls from the trim; for XV15-Free-v0 the start's cockpit
        (its trim, or on the ground the lever down), which its first observation shows."""
        if self._flat is None:
            raise RuntimeError("call reset() before reading the start's controls")
        return np.array(self._c.programs.hold(self._flat, self._c.cfg), dtype=np.float32)

    def fail_engine(self, side: str) -> None:
        """Fail the ``"left"`` or ``"right"`` engine now (an instructor's input; it stays
        failed to the episode's end). The live engine drives both rotors through the
        interconnect shaft; the pilot has its contingency rating. ``ValueError`` for another
        side, ``RuntimeError`` before ``reset``."""
        if side not in ("left", "right"):
            raise ValueError(f"fail_engine: side must be 'left' or 'right', got {side!r}")
        if self._flat is None:
            raise RuntimeError("call reset() before failing an engine")
        mask = jnp.asarray(ENGINE_FAILURES[side], jnp.float32)
        self._flat = self._c.programs.fail(self._flat, mask)

    @property
    def engines_failed(self) -> tuple[bool, bool]:
        """Which engines have failed this episode (left, right)."""
        if self._flat is None:
            raise RuntimeError("call reset() before reading the engines")
        f = np.asarray(self.unravel(self._flat).atmosphere.engine_failed)
        return bool(f[0] > 0.5), bool(f[1] > 0.5)

    def readout(self):
        """The flight display's values of the current state (``display.Readout``)."""
        if self._flat is None:
            raise RuntimeError("call reset() before reading the display")
        return readout_of(self._c.readout(self._flat))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None (set it in gym.make)")
            return None
        r = self.readout()
        if self.render_mode == "rgb_array":
            if self._display is None:
                from xv15gym.display import FlightDisplay

                self._display = FlightDisplay()
            return self._display.rgb(r)
        if self._window is None:
            from xv15gym.display import Window

            self._window = Window(title=self.env_id)
        self._window.show(r, self.metadata["render_fps"])
        return None

    def close(self):
        if self._window is not None:
            self._window.close()
            self._window = None


def _start_names(env_id: str, kwargs: dict) -> list[str]:
    from xv15gym.envs.make import check_kwargs, start_names

    return start_names(env_id, check_kwargs(env_id, kwargs))
