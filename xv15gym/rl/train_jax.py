"""JAX-native training: rejax's PPO on the functional core, rollouts and updates in one jitted
program (``xv15 train --trainer jax``).

rejax (a well-kept JAX RL library on gymnax's interface) takes ``XV15FunctionalEnv`` as it is:
its PPO vmaps the env's ``step`` (with autoreset) over ``num_envs`` aircraft, collects
``num_steps`` per iteration and updates the actor and critic, all under one ``jax.jit``.
Progress reaches the host from inside the program at every evaluation (``jax.debug.callback``).
The trained actor is exported as an :class:`~xv15gym.rl.policy.MLPPolicy` (its mean action and
the observation normalisation), which flies without rejax, Flax or PyTorch.

rejax needs gymnax, whose releases pin Gymnasium below 1.4 although it runs with 1.4: install
with ``pip install 'xv15gym[jaxrl]'`` (Gymnasium 1.3 then) or, keeping Gymnasium 1.4, ``pip
install --no-deps rejax gymnax`` beside ``flax optax distrax chex seaborn`` (what ``.ci/run``
does).
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from xv15gym.envs.make import make_env
from xv15gym.rl.policy import MLPPolicy


def _float32(fn):
    """Run ``fn`` with JAX's float32 default even in a process that has x64 on (after a trim,
    say): rejax casts observations to Python's ``float`` (float64 under x64), which breaks its
    float32 normalisation state; the env and the policy are float32 by design."""

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with jax.enable_x64(False):
            return fn(*args, **kwargs)

    return wrapped


def _rejax():
    try:
        import rejax
        from rejax.evaluate import evaluate as rejax_evaluate
    except ImportError as exc:  # pragma: no cover - only without the extra
        raise ImportError(
            "JAX-native training needs rejax: pip install 'xv15gym[jaxrl]' (see "
            "xv15gym/rl/train_jax.py for keeping Gymnasium 1.4)"
        ) from exc
    return rejax, rejax_evaluate


@_float32
def train_ppo(
    env_id: str = "XV15-Helo-v0",
    env_kwargs: dict | None = None,
    total_timesteps: int = 6_000_000,
    num_envs: int = 256,
    num_steps: int = 32,
    num_epochs: int = 4,
    num_minibatches: int = 4,
    learning_rate: float = 3e-4,
    gamma: float = 0.99,
    gae_lambda: float = 0.95,
    hidden: tuple[int, ...] = (64, 64),
    activation: str = "tanh",
    seed: int = 0,
    eval_every: int = 1_000_000,
    eval_episodes: int = 64,
    progress=None,
) -> tuple[MLPPolicy, dict[str, Any]]:
    """Train PPO (rejax) on ``env_id`` with ``env_kwargs``; returns the policy and a history.

    The defaults update on 8,192 env steps per iteration in minibatches of 2,048 (as
    ``train_sb3``'s do): on XV15-Helo-v0 more sample-efficient than larger batches of more
    aircraft, which step faster but learn less per step (``docs/training.md``).

    Args:
        eval_every: env steps between evaluations, at least one iteration (``num_envs *
            num_steps``); the run's steps are ``total_timesteps`` rounded up to iterations.
        progress: None, or a callable ``(env_steps, mean_return, mean_length_steps)`` called
            at every evaluation from inside the jitted program.

    Returns:
        (policy, history) with history: ``env_steps``, ``mean_return``, ``mean_length_s``
        (one entry per evaluation), ``compile_s``, ``train_s``, ``env_steps_per_s``.
    """
    rejax, rejax_evaluate = _rejax()
    # rejax trains in whole iterations between evaluations: with evaluations more often than
    # one iteration, each would round up to one and the run would overshoot its budget (20
    # evaluations of 20,000 steps on 64 aircraft ran 40,960). At most one per iteration.
    eval_every = max(eval_every, num_envs * num_steps)
    kw = dict(env_kwargs or {})
    env = make_env(env_id, **kw)
    params = env.default_params
    max_steps = int(params.max_steps_in_episode)

    def eval_callback(algo, ts, key):
        act = algo.make_act(ts)
        lengths, returns = rejax_evaluate(act, key, env, params, eval_episodes, max_steps)
        if progress is not None:
            jax.debug.callback(
                lambda s, r, n: progress(int(s), float(r), float(n)),
                ts.global_step,
                returns.mean(),
                lengths.mean(),
            )
        return lengths, returns

    algo = rejax.PPO.create(
        env=env,
        env_params=params,
        num_envs=num_envs,
        num_steps=num_steps,
        num_epochs=num_epochs,
        num_minibatches=num_minibatches,
        total_timesteps=total_timesteps,
        learning_rate=learning_rate,
        gamma=gamma,
        gae_lambda=gae_lambda,
        clip_eps=0.2,
        ent_coef=0.0,
        vf_coef=0.5,
        max_grad_norm=0.5,
        normalize_observations=True,
        agent_kwargs={"hidden_layer_sizes": tuple(hidden), "activation": activation},
        eval_freq=eval_every,
        skip_initial_evaluation=True,
    )
    algo = algo.replace(eval_callback=eval_callback)
    t0 = time.perf_counter()
    train = jax.jit(algo.train).lower(jax.random.PRNGKey(seed)).compile()
    t1 = time.perf_counter()
    ts, (lengths, returns) = train(jax.random.PRNGKey(seed))
    jax.block_until_ready(ts)
    t2 = time.perf_counter()
    n_evals = int(np.asarray(returns).shape[0])
    # rejax rounds each evaluation's share up to whole iterations of num_envs x num_steps.
    per_eval = math.ceil(eval_every / (num_envs * num_steps)) * num_envs * num_steps
    steps_done = [(i + 1) * per_eval for i in range(n_evals)]
    total_done = int(ts.global_step)
    policy = export_actor(
        ts.actor_ts.params,
        ts.obs_rms_state,
        env,
        activation,
        env_id,
        kw,
        meta={
            "trainer": "rejax PPO (xv15gym/rl/train_jax.py)",
            "total_timesteps": total_done,
            "seed": seed,
            "hyperparameters": {
                "num_envs": num_envs,
                "num_steps": num_steps,
                "num_epochs": num_epochs,
                "num_minibatches": num_minibatches,
                "learning_rate": learning_rate,
                "gamma": gamma,
                "gae_lambda": gae_lambda,
                "hidden": list(hidden),
                "activation": activation,
            },
            "wall_s": round(t2 - t0, 1),
        },
    )
    history = {
        "env_steps": steps_done,
        "mean_return": [float(v) for v in np.asarray(returns).mean(axis=1)],
        "mean_length_s": [float(v) * params.dt for v in np.asarray(lengths).mean(axis=1)],
        "compile_s": t1 - t0,
        "train_s": t2 - t1,
        "env_steps_per_s": total_done / (t2 - t1),
    }
    return policy, history


def export_actor(
    actor_params, rms, env, activation: str, env_id: str, env_kwargs: dict, meta: dict
) -> MLPPolicy:
    """An :class:`MLPPolicy` of rejax's Gaussian actor: its hidden layers and mean head, with
    the observation normalisation rejax applied ((obs - mean) / sqrt(var + 1e-8))."""
    p = jax.device_get(actor_params)["params"]
    feats = p["features"]
    layers = [
        (np.asarray(feats[f"Dense_{i}"]["kernel"]), np.asarray(feats[f"Dense_{i}"]["bias"]))
        for i in range(len(feats))
    ]
    layers.append((np.asarray(p["action_mean"]["kernel"]), np.asarray(p["action_mean"]["bias"])))
    space = env.action_space()
    return MLPPolicy(
        weights=tuple(layers),
        activation=activation,
        obs_mean=np.asarray(rms.mean, np.float32),
        obs_std=np.sqrt(np.asarray(rms.var, np.float64) + 1e-8).astype(np.float32),
        action_low=space.low,
        action_high=space.high,
        env_id=env_id,
        env_kwargs=env_kwargs,
        meta={**meta, "action_std_at_end": [math.exp(float(v)) for v in p["action_log_std"]]},
    )


@_float32
def throughput(
    env_id: str = "XV15-Helo-v0", num_envs: int = 2048, iterations: int = 5, **ppo: Any
) -> dict[str, float]:
    """Env-steps per second of rejax's PPO training loop on ``env_id`` (rollouts and updates
    included, compile excluded), for the benchmark."""
    rejax, _ = _rejax()
    env = make_env(env_id)
    num_steps = ppo.pop("num_steps", 64)
    total = num_envs * num_steps * iterations
    algo = rejax.PPO.create(
        env=env,
        env_params=env.default_params,
        num_envs=num_envs,
        num_steps=num_steps,
        num_epochs=ppo.pop("num_epochs", 4),
        num_minibatches=ppo.pop("num_minibatches", 8),
        total_timesteps=total,
        eval_freq=total,
        skip_initial_evaluation=True,
        normalize_observations=True,
        agent_kwargs={"hidden_layer_sizes": (64, 64), "activation": "tanh"},
        **ppo,
    )
    algo = algo.replace(eval_callback=lambda a, ts, k: jnp.zeros(()))
    t0 = time.perf_counter()
    train = jax.jit(algo.train).lower(jax.random.PRNGKey(0)).compile()
    t1 = time.perf_counter()
    ts, _ = train(jax.random.PRNGKey(0))
    jax.block_until_ready(ts)
    t2 = time.perf_counter()
    done = int(ts.global_step)
    return {
        "num_envs": num_envs,
        "env_steps": done,
        "compile_s": t1 - t0,
        "env_steps_per_s": done / (t2 - t1),
    }
