"""stable-baselines3 PPO on the batched adapter (``xv15 train --trainer sb3``).

All aircraft step in one jitted call per step (``envs.sb3.XV15SB3VecEnv``); SB3 runs its usual
loop around it: a progress bar, TensorBoard logs (``<out>/tensorboard``), checkpoints
(``<out>/checkpoints``), the episodes' returns (``VecMonitor``, ``<out>/monitor.csv``). The
trained actor is exported as an :class:`~xv15gym.rl.policy.MLPPolicy` (no PyTorch needed to
fly it). Needs the ``rl`` extra.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any

import numpy as np

from xv15gym.rl.policy import MLPPolicy


def train_ppo(
    env_id: str = "XV15-Helo-v0",
    env_kwargs: dict | None = None,
    total_timesteps: int = 1_000_000,
    num_envs: int = 64,
    out: str | Path = "out/train_sb3",
    seed: int = 0,
    n_steps: int = 128,
    batch_size: int = 2048,
    n_epochs: int = 4,
    learning_rate: float = 3e-4,
    gamma: float = 0.99,
    hidden: tuple[int, ...] = (64, 64),
    checkpoint_every: int = 500_000,
    progress: bool = True,
) -> tuple[MLPPolicy, dict[str, Any]]:
    """Train SB3 PPO; write its logs and checkpoints under ``out``; return the policy and a
    history (``env_steps``, ``mean_return`` per finished episode, ``train_s``).

    ``batch_size`` is the largest mini-batch: it is capped at the rollout of ``n_steps *
    num_envs`` transitions (:func:`minibatch_size`), and the policy's record holds the size
    used."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.vec_env import VecMonitor

    from xv15gym.envs.sb3 import XV15SB3VecEnv

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kw = dict(env_kwargs or {})
    venv = VecMonitor(
        XV15SB3VecEnv(env_id, num_envs=num_envs, seed=seed, **kw), filename=str(out / "monitor")
    )
    try:
        import tensorboard  # noqa: F401

        tb = str(out / "tensorboard")
    except ImportError:  # pragma: no cover - tensorboard comes with the rl extra
        tb = None
    batch = minibatch_size(n_steps, num_envs, batch_size)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=batch,
        n_epochs=n_epochs,
        learning_rate=learning_rate,
        gamma=gamma,
        policy_kwargs={
            "net_arch": {"pi": list(hidden), "vf": list(hidden)},
            "activation_fn": torch.nn.Tanh,
        },
        tensorboard_log=tb,
        seed=seed,
        device="cpu",
        verbose=0,
    )
    ckpt = CheckpointCallback(
        save_freq=max(1, checkpoint_every // num_envs), save_path=str(out / "checkpoints")
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=total_timesteps, callback=ckpt, progress_bar=progress)
    wall = time.perf_counter() - t0
    model.save(out / "checkpoints" / "final")
    policy = export_policy(
        model,
        venv,
        env_id,
        kw,
        meta={
            "trainer": "stable-baselines3 PPO (xv15gym/rl/train_sb3.py)",
            "total_timesteps": int(model.num_timesteps),
            "seed": seed,
            "hyperparameters": {
                "num_envs": num_envs,
                "n_steps": n_steps,
                "batch_size": batch,
                "n_epochs": n_epochs,
                "learning_rate": learning_rate,
                "gamma": gamma,
                "hidden": list(hidden),
                "activation": "tanh",
            },
            "wall_s": round(wall, 1),
        },
    )
    steps, returns = read_monitor(out / "monitor.monitor.csv", num_envs)
    history = {
        "env_steps": steps,
        "mean_return": returns,
        "train_s": wall,
        "env_steps_per_s": model.num_timesteps / wall,
    }
    venv.close()
    return policy, history


def minibatch_size(n_steps: int, num_envs: int, batch_size: int = 2048) -> int:
    """PPO's mini-batch: ``batch_size`` transitions, or the whole rollout of ``n_steps *
    num_envs`` where that is smaller (SB3 warns of a mini-batch larger than its buffer). The
    default 64 envs of 128 steps keep 2048, the shipped policy's recipe."""
    return min(batch_size, n_steps * num_envs)


def export_policy(model, venv, env_id: str, env_kwargs: dict, meta: dict) -> MLPPolicy:
    """An :class:`MLPPolicy` of SB3's actor: ``mlp_extractor.policy_net`` (Linear, Tanh, ...)
    and ``action_net`` (the Gaussian's mean)."""
    import torch

    layers = []
    for m in list(model.policy.mlp_extractor.policy_net) + [model.policy.action_net]:
        if isinstance(m, torch.nn.Linear):
            w = m.weight.detach().cpu().numpy().T.astype(np.float32)
            b = m.bias.detach().cpu().numpy().astype(np.float32)
            layers.append((w, b))
    space = venv.action_space
    return MLPPolicy(
        weights=tuple(layers),
        activation="tanh",
        obs_mean=None,
        obs_std=None,
        action_low=np.asarray(space.low, np.float32),
        action_high=np.asarray(space.high, np.float32),
        env_id=env_id,
        env_kwargs=env_kwargs,
        meta=meta,
    )


def read_monitor(path: Path, num_envs: int) -> tuple[list[int], list[float]]:
    """(env steps at the end of each finished episode, the mean return of the last 100) from
    SB3's ``VecMonitor`` file; the steps counted over all envs."""
    if not Path(path).is_file():
        return [], []
    with Path(path).open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    steps, means, window = [], [], []
    total = 0
    for r in rows:
        total += int(r["l"])
        window = (window + [float(r["r"])])[-100:]
        steps.append(total)
        means.append(float(np.mean(window)))
    return steps, means
