"""Benchmarks of the environments: the Gymnasium env step by step, the native vector env, and
the JAX-native PPO loop (figures printed by ``xv15 bench``, never asserted).

- single: ``gym.make(id).step`` with numpy actions, as a Gymnasium user steps it (wrappers,
  checks, the transfer of each step's results included), and the time to the first ``reset``
  (make, compile, reset) in a fresh process;
- vector: ``gym.make_vec(id, num_envs=N).step`` at several N (rewards, observations and the
  masked autoreset included, numpy in and out);
- training: rejax's PPO on the functional core, rollouts and updates included (compile
  excluded), where rejax is installed.
"""

from __future__ import annotations

import time

import numpy as np

ENV_ID = "XV15-Helo-v0"


def single_env(n: int = 2000, env_id: str = ENV_ID) -> dict:
    """Steps per second of one env through ``gym.make`` (the median of five blocks), and the
    seconds from ``gym.make`` to the first observation (compiles included)."""
    import gymnasium as gym

    import xv15gym  # noqa: F401  (registers the ids)

    t0 = time.perf_counter()
    env = gym.make(env_id)
    env.reset(seed=0)
    t_reset = time.perf_counter() - t0
    a = np.zeros(env.action_space.shape, np.float32)
    env.step(a)  # the step's compile
    t_step = time.perf_counter() - t0 - t_reset
    m = max(1, n // 5)
    blocks = []
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(m):
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        blocks.append(time.perf_counter() - t)
    return {
        "env_first_reset_s": t_reset,
        "env_first_step_compile_s": t_step,
        "env_single_steps_per_s": m / sorted(blocks)[2],
    }


def vector_env(sizes=(1, 64, 1024, 4096), quick: bool = False, env_id: str = ENV_ID) -> dict:
    """Env-steps per second of the native vector env at each N (the median of five blocks)."""
    import gymnasium as gym

    import xv15gym  # noqa: F401

    out = {}
    for nb in sizes:
        venv = gym.make_vec(env_id, num_envs=nb)
        venv.reset(seed=0)
        a = np.zeros(venv.action_space.shape, np.float32)
        for _ in range(3):  # the compile, then the allocator's first large buffers
            venv.step(a)
        # At least 10 steps a block: at N = 4096 a step takes 35-60 ms on a shared host.
        per_block = max(3 if quick else 10, int((10 if quick else 40) * 64 / max(nb, 64)))
        blocks = []
        for _ in range(5):
            t = time.perf_counter()
            for _ in range(per_block):
                venv.step(a)
            blocks.append(time.perf_counter() - t)
        out[str(nb)] = nb * per_block / sorted(blocks)[2]
        venv.close()
    return out


def jax_ppo(quick: bool = False) -> dict:
    """rejax PPO's env-steps per second on XV15-Helo-v0 (2,048 aircraft, 64 steps per
    iteration, 4 epochs of 8 minibatches), or why it was not run."""
    try:
        from xv15gym.rl.train_jax import throughput
    except ImportError as exc:  # pragma: no cover
        return {"error": str(exc)}
    try:
        return throughput(num_envs=512 if quick else 2048, iterations=2 if quick else 5)
    except ImportError as exc:
        return {"error": f"not run: {exc}"}
