"""A native Gymnasium vector env: N aircraft stepped in one jitted ``vmap`` per step.

Registered as each id's ``vector_entry_point``, so ``gym.make_vec("XV15-Helo-v0", num_envs=N)``
builds it (keywords go to the task, as for ``gym.make``). The episode states stay on the device
between steps; one call steps all N aircraft and resets the finished ones inside the same jitted
program. A reset is computed only on steps where some env needs one, and only for those envs
while they are few (``reset_capacity``: gathered, reset and scattered back); when more end
together, every env's reset is computed and selected.

Autoreset (``metadata["autoreset_mode"]``, chosen with ``autoreset_mode=``):

- ``AutoresetMode.NEXT_STEP`` (Gymnasium's default): an env that ended on step t is reset on
  step t + 1, whose action it ignores; that step returns the new episode's first observation
  with reward 0 and terminated = truncated = False.
- ``AutoresetMode.SAME_STEP``: an env that ends is reset in the same step; the returned
  observation is the new episode's first, the final one is in ``info["final_obs"]`` (an object
  array, None where no episode ended) and the final info in ``info["final_info"]``, each with
  its ``_``-prefixed mask, as Gymnasium's own vector envs give them.

Seeding: ``reset(seed=s)`` seeds env i with ``s + i``; env i then runs exactly the episodes of
a single ``XV15Env`` reset with seed ``s + i`` and given the same actions (a test checks it).
"""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from xv15gym.envs.core import REASONS
from xv15gym.envs.gym_env import check_action, compiled, key_of_seed, pack, readout_of
from xv15gym.envs.gym_env import reset_row as packed_reset
from xv15gym.model import rng
from xv15gym.model.types import sim_time

_MODES = {m.value: m for m in AutoresetMode if m is not AutoresetMode.DISABLED}


def _mode(mode) -> AutoresetMode:
    if isinstance(mode, AutoresetMode) and mode is not AutoresetMode.DISABLED:
        return mode
    if isinstance(mode, str) and mode in _MODES:
        return _MODES[mode]
    raise ValueError(
        f"autoreset_mode must be AutoresetMode.NEXT_STEP or SAME_STEP (or {list(_MODES)}), "
        f"got {mode!r}"
    )


class XV15VectorEnv(gym.vector.VectorEnv):
    """``num_envs`` aircraft of one XV-15 task, batched on the device.

    Args:
        num_envs: number of aircraft.
        env_id: the task (``XV15-Helo-v0`` etc.).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP`` (or their
            values, ``"NextStep"``, ``"SameStep"``).
        render_mode: None or ``"rgb_array"`` (the flight display of env 0).
        **kwargs: the task's keywords, as for ``gym.make``; ``max_episode_steps`` (as
            ``gym.make`` takes it) sets the episode's length in env steps instead of
            ``episode_s``.
    """

    def __init__(
        self,
        num_envs: int = 1,
        env_id: str = "XV15-Helo-v0",
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **kwargs,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.mode = _mode(autoreset_mode)
        steps = kwargs.pop("max_episode_steps", None)
        self._c = compiled(env_id, kwargs)
        if steps is not None:
            # gym.make's time limit, which gym.make_vec passes on as a keyword: the same
            # episode length as the task's own ``episode_s``.
            if "episode_s" in kwargs:
                raise ValueError("give max_episode_steps or episode_s, not both")
            if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
                raise ValueError(f"max_episode_steps must be a positive integer, got {steps!r}")
            kwargs = {**kwargs, "episode_s": steps * self._c.core.default_params.dt}
            self._c = compiled(env_id, kwargs)
        core = self._c.core
        if core.task.uses_step_info:
            raise ValueError(
                f"{env_id} is not batched: its info (the flight log's columns) reads each "
                "model step, which the vector env's reset rows do not have; use gym.make "
                "for it, or the functional core (xv15gym.make_env) under jax.vmap"
            )
        self.core = core
        self.env_id = env_id
        self.num_envs = num_envs
        self.render_mode = render_mode
        params = core.default_params
        self.metadata = {
            "autoreset_mode": self.mode,
            "render_modes": ["rgb_array"],
            "render_fps": round(1.0 / params.dt),
        }
        self.single_action_space = core.action_space().to_gymnasium()
        self.single_observation_space = core.observation_space().to_gymnasium()
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._n_obs = self.single_observation_space.shape[0]
        self.metric_names = self._c.metric_names
        self._fns = _batched(self._c, self.mode is AutoresetMode.SAME_STEP)
        self._states = None
        self._keys = None
        self._autoreset = None
        self._display = None

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; the vector env has none")
        n = self.num_envs
        if seed is None and self._keys is not None:
            keys = self._keys
        else:
            if seed is None:
                seeds = [int(s) for s in self.np_random.integers(0, 2**31 - 1, size=n)]
            elif isinstance(seed, int):
                seeds = [seed + i for i in range(n)]
            else:
                seeds = [int(s) for s in seed]
                if len(seeds) != n:
                    raise ValueError(f"seed: {len(seeds)} seeds for {n} envs")
            keys = jnp.stack([key_of_seed(s) for s in seeds])
        self._states, self._keys, rows = self._fns["reset"](keys)
        self._autoreset = jnp.zeros(n, bool)
        rows = np.array(rows)
        return rows[:, : self._n_obs], self._info(rows[:, self._n_obs + 3 :])

    def step(self, actions):
        if self._states is None:
            raise RuntimeError("call reset() before step()")
        a = check_action(actions, self.action_space.shape, "actions")
        self._states, self._keys, out, final, self._autoreset = self._fns["step"](
            self._states, self._keys, jnp.asarray(a), self._autoreset
        )
        out = np.array(out)  # writable (a view of a JAX array is read-only)
        n = self._n_obs
        obs = out[:, :n]
        reward = out[:, n]
        term = out[:, n + 1] > 0.5
        trunc = out[:, n + 2] > 0.5
        info = self._info(out[:, n + 3 :])
        if self.mode is AutoresetMode.SAME_STEP:
            done = term | trunc
            if done.any():
                final = np.asarray(final)
                idx = np.nonzero(done)[0]
                fo = np.full(self.num_envs, None, dtype=object)
                for i in idx:
                    fo[i] = final[i, :n]
                info["final_obs"], info["_final_obs"] = fo, done
                finfo = self._info(final[:, n + 3 :], mask=done)
                info["final_info"], info["_final_info"] = finfo, done
        return obs, reward, term, trunc, info

    def _info(self, cols: np.ndarray, mask: np.ndarray | None = None) -> dict:
        """The info dict of the packed columns [reason, metrics..., time]."""
        m = np.ones(self.num_envs, bool) if mask is None else mask
        info = {"reason": np.asarray(REASONS, dtype=object)[cols[:, 0].astype(int)], "_reason": m}
        for j, name in enumerate(self.metric_names):
            info[name], info[f"_{name}"] = cols[:, 1 + j].astype(np.float64), m
        info["time_s"], info["_time_s"] = np.round(cols[:, -1].astype(np.float64), 6), m
        return info

    def render(self):
        """The flight display of env 0 (``rgb_array``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None")
            return None
        from xv15gym.display import FlightDisplay

        first = jax.tree_util.tree_map(lambda a: a[0], self._states)
        if self._display is None:
            self._display = FlightDisplay()
        return self._display.rgb(readout_of(self._fns["readout"](first)))


def reset_capacity(num_envs: int) -> int:
    """How many envs one step resets by gathering them (more are reset by a reset of every
    env and a select): a sixteenth of the batch, at least 8."""
    return min(num_envs, max(8, num_envs // 16))


def _batched(c, same_step: bool, capacity=reset_capacity) -> dict:
    """The batched reset and step of a :class:`gym_env.Compiled` configuration, bound to its
    configuration vector (the jitted programs are made once per configuration structure and
    mode, as the single env's are). ``capacity(num_envs)``: :func:`reset_capacity`."""
    progs = c.programs
    fns = progs.batched.get((same_step, capacity))
    if fns is None:
        fns = progs.batched[same_step, capacity] = _make_batched(progs, same_step, capacity)
    cfg = c.cfg
    return {
        "reset": lambda keys: fns["reset"](keys, cfg),
        "step": lambda *args: fns["step"](*args, cfg),
        "readout": lambda st: fns["readout"](st, cfg),
    }


def _make_batched(progs, same_step: bool, capacity) -> dict:
    from xv15gym.envs.gym_env import readout

    core = progs.core

    def reset_row(key, params):
        # A new episode's state, key and packed row, as the step's rows are packed.
        key, k = rng.split(key)
        st, row = packed_reset(core, k, params, -1, progs.metric_names)
        return st, key, row

    def step_one(st, key, action, params):
        key, k = rng.split(key)
        obs, st2, reward, done, info = core.step_env(k, st, action, params)
        return st2, key, obs, reward, info

    def pack_one(obs, reward, info, time):
        return pack(obs, reward, info, time, progs.metric_names)

    def select(mask, a, b):
        return jax.tree_util.tree_map(
            lambda u, v: jnp.where(mask.reshape(mask.shape + (1,) * (u.ndim - 1)), u, v), a, b
        )

    n_obs = core.observation_space().shape[0]

    def reset_where(mask, keys_from, carry, params, keep):
        """``carry`` = (states, keys, rows) with the envs of ``mask`` started anew from
        ``keys_from``; ``keep(rows_reset, rows)`` chooses the columns the step keeps.

        Up to ``capacity`` envs are reset by gathering them, resetting only those and
        scattering them back; more than that (or all, as when every episode reaches its time
        limit together) by a reset of every env and a select. A step with no env to reset
        does neither (``lax.switch``: one branch runs)."""
        n = mask.shape[0]
        k = capacity(n)

        def sparse(carry):
            idx = jnp.nonzero(mask, size=k, fill_value=n)[0]  # n: no env (dropped below)
            read = jnp.minimum(idx, n - 1)  # the filler's reads land on a real env, unused
            new = jax.vmap(reset_row, in_axes=(0, None))(keys_from[read], params)
            new = (*new[:2], keep(new[2], carry[2][read]))
            return jax.tree_util.tree_map(lambda u, v: u.at[idx].set(v, mode="drop"), carry, new)

        def dense(carry):
            new = jax.vmap(reset_row, in_axes=(0, None))(keys_from, params)
            new = (*new[:2], keep(new[2], carry[2]))
            return select(mask, new, carry)

        count = jnp.sum(mask)
        branch = jnp.where(count == 0, 0, jnp.where(count <= k, 1, 2))
        return jax.lax.switch(branch, (lambda c: c, sparse, dense), carry)

    def step(states, keys, actions, autoreset, cfg):
        params = progs.params_of(cfg)
        step_all = jax.vmap(step_one, in_axes=(0, 0, 0, None))
        st, keys_s, obs, reward, info = step_all(states, keys, actions, params)
        out = jax.vmap(pack_one)(obs, reward, info, sim_time(st.sim))
        done = info["terminated"] | info["truncated"]
        if same_step:
            # The finished envs start their next episode in this step. Gymnasium's same-step
            # convention: the row (observation, info) is the new episode's; reward and the
            # end flags are the step's.
            def keep(new, rows):
                return new.at[:, n_obs : n_obs + 3].set(rows[:, n_obs : n_obs + 3])

            st2, keys2, out2 = reset_where(done, keys_s, (st, keys_s, out), params, keep)
            return st2, keys2, out2, out, jnp.zeros_like(done)

        # NEXT_STEP: the envs that ended last step are reset now instead of stepped (their
        # keys advance as a single env's reset() advances its key).
        st, keys_s, out = reset_where(
            autoreset, keys, (st, keys_s, out), params, lambda new, rows: new
        )
        return st, keys_s, out, out, done & ~autoreset

    def reset(keys, cfg):
        return jax.vmap(reset_row, in_axes=(0, None))(keys, progs.params_of(cfg))

    return {
        "reset": jax.jit(reset),
        "step": jax.jit(step),
        "readout": jax.jit(lambda st, cfg: readout(st, progs.params_of(cfg))),
    }
