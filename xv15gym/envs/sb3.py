"""An adapter that meets stable-baselines3's ``VecEnv`` contract, over the native vector env.

SB3 does not take a ``gymnasium.vector.VectorEnv``; its own contract (``VecEnv``): ``reset()``
returns the observations only; ``step_wait()`` returns ``(obs, rewards, dones, infos)`` with
``infos`` a list of dicts, the finished envs reset in the same step, the last observation of a
finished episode in ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``
True where the clock (not the aircraft's fate) ended it, so that SB3 bootstraps the value there.
This adapter runs :class:`vector.XV15VectorEnv` in its same-step autoreset mode: all N aircraft
in one jitted call per step.

    from stable_baselines3 import PPO
    from xv15gym.envs.sb3 import XV15SB3VecEnv

    PPO("MlpPolicy", XV15SB3VecEnv("XV15-Helo-v0", num_envs=16)).learn(100_000)

The per-env part of the contract (``get_attr``, ``set_attr``, ``env_method``, ``get_images``)
assumes N separate envs; here the N aircraft are one batched env, so each call is either
honoured with one result per index or refused with an error naming the limitation (see the
methods), never applied N times or to the wrong envs.

Needs the ``rl`` extra (stable-baselines3, hence PyTorch).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices
except ImportError as exc:  # pragma: no cover - only without the extra
    raise ImportError(
        "xv15gym.envs.sb3 needs stable-baselines3: pip install 'xv15gym[rl]' (it pulls PyTorch; "
        "install the PyTorch build for your platform first)"
    ) from exc

from gymnasium.vector import AutoresetMode

from xv15gym.envs.vector import XV15VectorEnv


class XV15SB3VecEnv(VecEnv):
    """``num_envs`` aircraft of an XV-15 task as an SB3 ``VecEnv``.

    Args:
        env_id: the task.
        num_envs: number of aircraft.
        seed: seed of the first reset (env i gets ``seed + i``); ``seed()`` sets it too.
        **kwargs: the task's keywords, as for ``gym.make``.
    """

    def __init__(
        self, env_id: str = "XV15-Helo-v0", num_envs: int = 8, seed: int | None = None, **kwargs
    ):
        self.venv = XV15VectorEnv(
            num_envs, env_id, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs
        )
        super().__init__(
            num_envs, self.venv.single_observation_space, self.venv.single_action_space
        )
        self.env_id = env_id
        self.render_mode = None
        self._first_seed = seed
        self._actions: np.ndarray | None = None

    # -- the contract -----------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        seed = self._first_seed
        if self._seeds and self._seeds[0] is not None:
            seed = self._seeds[0]
        obs, info = self.venv.reset(seed=seed)
        self.reset_infos = [_info_of(info, i) for i in range(self.num_envs)]
        self._first_seed = None
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(
            (self.num_envs, *self.action_space.shape)
        )

    def step_wait(self):
        obs, reward, term, trunc, info = self.venv.step(self._actions)
        done = term | trunc
        infos: list[dict[str, Any]] = []
        final = info.get("final_obs")
        for i in range(self.num_envs):
            d: dict[str, Any] = {"reason": info["reason"][i]}
            for name in self.venv.metric_names:
                d[name] = float(info[name][i])
            if done[i]:
                d["terminal_observation"] = final[i]
                d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                d["reason"] = info["final_info"]["reason"][i]
            infos.append(d)
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    # -- the per-env part: one batched env behind N indices ----------------------------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """One value per index. The aircraft share every attribute of the batched env, so each
        index gets the same value: ``observation_space`` and ``action_space`` are the single
        env's, any other name is read from the vector env (``env_id``, ``render_mode``,
        ``metadata``, ``metric_names``, ...); a name it lacks raises ``AttributeError``."""
        idx = self._indices(indices)
        value = getattr(self.venv, _SINGLE.get(attr_name, attr_name))
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the batched env, so of all N envs at once.

        Raises:
            NotImplementedError: ``indices`` name some but not all envs (one env's attribute
                cannot differ from the others'), or ``attr_name`` is a space (the task's).
        """
        idx = self._indices(indices)
        if attr_name in _SINGLE:
            raise NotImplementedError(
                f"XV15SB3VecEnv.set_attr({attr_name!r}): the spaces are the task's and fixed"
            )
        self._require_all(idx, f"set_attr({attr_name!r})")
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        """Call a per-env method of all N envs at once: one call of the batched env, one result
        per index, as a single env's method returns it.

        - ``reset``: resets all N (``seed=s`` seeds env i with ``s + i``, as the vector env
          does); env i's result is ``(obs_i, info_i)``, its part of the vector env's info. The
          next ``step()`` goes on from these starts, and what the adapter's ``reset()``
          returned before is stale, as with SB3's ``DummyVecEnv``.
        - ``render``: None for each index (the adapter has no render mode), any ``indices``.
        - ``close``: closes the batched env; None for each index.

        Raises:
            NotImplementedError: another method (the batched env has no per-env methods, and
                its own return batched results), or ``reset``/``close`` of some but not all
                envs (the N aircraft reset and close together).
        """
        idx = self._indices(indices)
        if method_name == "render":
            return [None for _ in idx]
        if method_name == "reset":
            self._require_all(idx, "env_method('reset')")
            obs, info = self.venv.reset(*method_args, **method_kwargs)
            return [(obs[i], _info_of(info, i)) for i in idx]
        if method_name == "close":
            self._require_all(idx, "env_method('close')")
            self.venv.close(*method_args, **method_kwargs)
            return [None for _ in idx]
        raise NotImplementedError(
            f"XV15SB3VecEnv.env_method({method_name!r}): the {self.num_envs} aircraft are one "
            "batched env with no per-env methods; only 'reset', 'render' and 'close' are "
            "supported"
        )

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        """False for each index: the aircraft are in no Gymnasium wrapper."""
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """None for each env, with a warning, as SB3's ``DummyVecEnv`` does without the
        ``rgb_array`` render mode: the adapter has no render mode (the vector env draws the
        display of env 0 only, not one image per env)."""
        warnings.warn(
            "XV15SB3VecEnv has no render mode, so get_images() has no images (None per env)",
            stacklevel=2,
        )
        return [None for _ in range(self.num_envs)]

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        """``indices`` as a list of env numbers in 0..N-1 (negative ones count from the end)."""
        n = self.num_envs
        out = []
        for i in self._get_indices(indices):
            j = int(i)
            if not -n <= j < n:
                raise IndexError(f"env index {j} out of range for {n} envs")
            out.append(j % n)
        return out

    def _require_all(self, idx: list[int], what: str) -> None:
        if sorted(idx) != list(range(self.num_envs)):
            raise NotImplementedError(
                f"XV15SB3VecEnv.{what} with indices {idx}: the {self.num_envs} aircraft are one "
                "batched env, so this applies to all of them or none (indices=None)"
            )


def _info_of(info: dict, i: int) -> dict[str, Any]:
    """Env ``i``'s part of a Gymnasium vector env's info (each key's row ``i`` where its
    ``_key`` mask is set)."""
    out = {}
    for k, v in info.items():
        if k.startswith("_") or not info.get(f"_{k}", np.ones(i + 1, bool))[i]:
            continue
        out[k] = _info_of(v, i) if isinstance(v, dict) else v[i]
    return out


# The per-env names of the batched env's attributes.
_SINGLE = {"observation_space": "single_observation_space", "action_space": "single_action_space"}
