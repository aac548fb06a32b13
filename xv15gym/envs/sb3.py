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

Needs the ``rl`` extra (stable-baselines3, hence PyTorch).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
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
        obs, _ = self.venv.reset(seed=seed)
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

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        f = getattr(self.venv, method_name)
        return [f(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs
