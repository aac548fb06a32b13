"""Gymnasium environments of the XV-15 on a functional JAX core.

- ``core``: the pure functional env (gymnax's interface: ``reset_env``/``step_env`` on
  pytrees, params as an argument) and its ``EnvParams``/``EnvState``;
- ``tasks``: XV15-Helo-v0, XV15-Conversion-v0, XV15-Airplane-v0 (their manuals:
  ``xv15gym.envs.manuals``);
- ``make``: the core's params from constructor keywords, checked;
- ``gym_env``, ``vector``, ``sb3``: the Gymnasium env, the native vector env and the
  stable-baselines3 ``VecEnv`` adapter.

Importing this package imports neither CasADi nor python-control (a test checks it).
"""

from xv15gym.envs.core import REASONS, EnvParams, EnvState, XV15FunctionalEnv
from xv15gym.envs.make import make_env, make_params
from xv15gym.envs.registration import ENV_IDS, register_envs

__all__ = [
    "ENV_IDS",
    "REASONS",
    "EnvParams",
    "EnvState",
    "XV15FunctionalEnv",
    "make_env",
    "make_params",
    "register_envs",
]
