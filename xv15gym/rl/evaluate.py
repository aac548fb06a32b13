"""Seeded evaluation of policies on the functional core, against three baselines.

Every episode of every policy is flown to the time limit in one jitted program (a ``vmap`` over
policies and episodes of a ``lax.scan`` over steps), the policies inside it. The baselines:

- ``zero``: zero action, the controls held at their trim (with the SCAS on, it holds attitude);
- ``random``: uniform random actions over the action space, a new one every step;
- ``classical``: the demo flight's scripted pilot (``xv15gym.demo.pilot``) held in its "hover
  over the start" phase: its position, height and heading loops around the SCAS, flying the
  task's point (XV15-Helo-v0 only).

Per episode: the return, the length, how it ended (:data:`ENDINGS`: the termination's reason,
or "time limit" for an episode flown to it), and the task's metrics. A terminated episode's
metrics are held at their last value for the rest of the time limit, so that "mean position
error over the episode" counts a departure as what it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from xv15gym.envs.core import (
    ENGINE_INFO,
    REASON,
    REASONS,
    EnvParams,
    EnvState,
    XV15FunctionalEnv,
)
from xv15gym.io import progress
from xv15gym.model import rng
from xv15gym.model.pytree import pytree_dataclass, replace
from xv15gym.model.signals import SENSORS

Array = jax.Array

# How an evaluated episode ended, by its ``Flown.reasons`` code. The env's reason stays "none"
# on a truncation; every episode here is flown to the time limit, so "none" is that limit.
ENDINGS = ("time limit", *REASONS[1:])


class Policy(Protocol):
    """What the evaluation flies: ``init`` once per episode, ``act`` every step (pure JAX)."""

    name: str

    def init(self, key: Array, state: EnvState, params: EnvParams) -> Any: ...

    def act(self, ps: Any, key: Array, obs: Array, state: EnvState, params: EnvParams): ...


@dataclass(frozen=True)
class Zero:
    """The zero action: every control at its trimmed position."""

    n_actions: int
    name: str = "zero input"

    def init(self, key, state, params):
        return jnp.zeros(())

    def act(self, ps, key, obs, state, params):
        return ps, jnp.zeros(self.n_actions)


@dataclass(frozen=True)
class Random:
    """A uniform random action in [-1, 1] every step."""

    n_actions: int
    name: str = "random"

    def init(self, key, state, params):
        return jnp.zeros(())

    def act(self, ps, key, obs, state, params):
        return ps, rng.uniform(key, self.n_actions, jnp.float32, -1.0, 1.0)


@dataclass(frozen=True)
class Deterministic:
    """A stateless policy ``f(obs) -> action`` (a trained ``MLPPolicy.act``)."""

    fn: Any
    name: str = "trained"

    def init(self, key, state, params):
        return jnp.zeros(())

    def act(self, ps, key, obs, state, params):
        return ps, self.fn(obs)


class ClassicalHover:
    """The demo's scripted pilot in its hover-over-the-start phase, flying the task's point.

    The pilot reads the state relative to the point (its loops null the position, height and
    heading errors to the origin), its controls become actions as displacements from the trim
    over the task's authority (clipped to the action space).
    """

    name = "classical pilot"

    def __init__(self, env: XV15FunctionalEnv, params: EnvParams):
        from xv15gym.demo import Mission, Phase, _pilot_constants, load_demo_pilot, load_envelope

        if env.task.env_id != "XV15-Helo-v0":
            raise ValueError(f"the classical pilot flies XV15-Helo-v0 only, not {env.name}")
        # The point is the origin of the pilot's frame (``_relative``): hover at height 0 there.
        g = load_demo_pilot()
        g = replace(g, mission=replace(g.mission, hover_height=0.0))
        self.mission = Mission(scas=bool(float(params.scas) > 0.5), pilot=g)
        self.phase = Phase.HOVER_OVER_THE_START
        consts = _pilot_constants(params.aircraft.fcc, load_envelope(), self.mission)
        self.consts = {
            k: jnp.asarray(v) if isinstance(v, np.ndarray) else v for k, v in consts.items()
        }

    def _relative(self, state: EnvState):
        """The aircraft as the pilot sees it: the point at the origin, the heading to hold as
        north."""
        x = state.sim
        t = state.target
        i_alt = SENSORS.index["altitude"]
        sens = x.sensors.at[i_alt].add(t[2])
        return replace(x, pos_ned=x.pos_ned - t[:3], sensors=sens)

    def init(self, key, state, params):
        from xv15gym.demo import PilotState

        x, c = state.sim, state.trim
        f = x.vel_body.dtype
        z = jnp.zeros((), f)
        return PilotState(
            phase=jnp.asarray(int(self.phase), jnp.int32),
            phase_time=z,
            lever_int=c.collective.astype(f),
            theta_int=x.sensors[SENSORS.index["theta"]],
            lon_int=c.long_stick.astype(f),
            lat_int=c.lat_stick.astype(f),
            switch=z,
            press_timer=z,
            heading_cmd=state.target[3].astype(f),
        )

    def act(self, ps, key, obs, state, params):
        from xv15gym.demo import pilot

        # Held in its hover phase (its mission program would go on to descend and land).
        ps = replace(
            ps,
            phase=jnp.asarray(int(self.phase), jnp.int32),
            phase_time=jnp.zeros_like(ps.phase_time),
        )
        ps, c = pilot(
            ps, self._relative(state), jnp.zeros(()), self.consts, self.mission, params.dt
        )
        tp, t = params.task, state.trim
        a = jnp.stack(
            [
                (c.long_stick - t.long_stick) / tp.authority.sticks[0],
                (c.lat_stick - t.lat_stick) / tp.authority.sticks[1],
                (c.pedal - t.pedal) / tp.authority.sticks[2],
                (c.collective - t.collective) / tp.authority.lever,
            ]
        )
        return ps, jnp.clip(a, -1.0, 1.0)


@pytree_dataclass
class Flown:
    """One evaluation's per-episode results (leading axis: episodes)."""

    returns: Array
    lengths: Array
    reasons: Array  # REASON codes; 0 ("none"): not terminated, so ended by the time limit
    metric_means: dict
    metric_finals: dict
    traces: dict  # per step, the first few episodes' metrics (for the figure)


def evaluate(
    env: XV15FunctionalEnv,
    policy: Policy,
    episodes: int = 100,
    seed: int = 0,
    params: EnvParams | None = None,
    traces: int = 4,
) -> Flown:
    """Fly ``episodes`` seeded episodes of ``policy`` to the time limit; one jitted program."""
    return evaluate_all(env, [policy], episodes, seed, params, traces)[0]


def evaluate_all(
    env: XV15FunctionalEnv,
    policies: list[Policy],
    episodes: int = 100,
    seed: int = 0,
    params: EnvParams | None = None,
    traces: int = 4,
) -> list[Flown]:
    """Fly the same ``episodes`` seeded episodes with each of ``policies`` to the time limit,
    all in one jitted program (a ``vmap`` over policy and episode of a ``lax.scan`` over
    steps): each step computes every policy's action and flies the episode's own. The
    policies cost little beside the aircraft, and the program's compile, which is most of an
    evaluation's time, is made once instead of once per policy. Episode ``i`` of every policy
    has the same start, perturbation and draws as ``evaluate`` gives it alone."""
    params = env.default_params if params is None else params
    n_steps = int(params.max_steps_in_episode)
    n_pol = len(policies)
    if n_pol == 0:
        raise ValueError("evaluate_all: no policies")
    _, st0 = jax.eval_shape(env.reset_env, jax.random.PRNGKey(0), params)
    _, _, _, _, info0 = jax.eval_shape(
        env.step_env, jax.random.PRNGKey(0), st0, jnp.zeros(env.num_actions), params
    )
    skip = ("terminated", "truncated", "reason", "discount", *ENGINE_INFO)  # flags, not metrics
    names = sorted(k for k in info0 if k not in skip)

    def episode(which, key):
        k_reset, k_pol, k_run = rng.split(key, 3)
        obs, st = env.reset_env(k_reset, params)
        ps = tuple(pol.init(k_pol, st, params) for pol in policies)
        zero = {m: jnp.zeros(()) for m in names}

        def body(carry, k):
            obs, st, ps, alive, ret, reason, last = carry
            ka, ks = rng.split(k)
            acted = [pol.act(q, ka, obs, st, params) for pol, q in zip(policies, ps, strict=True)]
            ps2 = tuple(q for q, _ in acted)
            actions = jnp.stack([jnp.asarray(a, jnp.float32) for _, a in acted])
            a = actions[which]
            obs2, st2, r, done, info = env.step_env(ks, st, a, params)
            m = {n: jnp.where(alive, info[n], last[n]) for n in names}
            ret = ret + jnp.where(alive, r, 0.0)
            reason = jnp.where(alive & info["terminated"], info["reason"], reason)
            keep = lambda new, old: jax.tree_util.tree_map(  # noqa: E731
                lambda u, v: jnp.where(alive, u, v), new, old
            )
            carry = (keep(obs2, obs), keep(st2, st), keep(ps2, ps), alive & ~done, ret, reason, m)
            return carry, (m, alive)

        init = (obs, st, ps, jnp.asarray(True), jnp.zeros(()), jnp.zeros((), jnp.int32), zero)
        (_, _, _, _, ret, reason, last), (ms, alive) = jax.lax.scan(
            body, init, rng.split(k_run, n_steps)
        )
        length = jnp.sum(alive.astype(jnp.int32))
        return ret, length, reason, {n: jnp.mean(ms[n]) for n in names}, last, ms

    keys = rng.split(jax.random.PRNGKey(seed), episodes)
    which = jnp.repeat(jnp.arange(n_pol, dtype=jnp.int32), episodes)
    all_keys = jnp.tile(keys, (n_pol,) + (1,) * (keys.ndim - 1))
    out = jax.jit(jax.vmap(episode))(which, all_keys)
    ret, length, reason, means, finals, ms = jax.tree_util.tree_map(
        lambda v: np.asarray(v).reshape((n_pol, episodes) + v.shape[1:]), out
    )
    return [
        Flown(
            returns=ret[j],
            lengths=length[j],
            reasons=reason[j],
            metric_means={k: v[j] for k, v in means.items()},
            metric_finals={k: v[j] for k, v in finals.items()},
            traces={k: v[j, :traces] for k, v in ms.items()},
        )
        for j in range(n_pol)
    ]


def summary(f: Flown, params: EnvParams) -> dict:
    """Aggregates of an evaluation: mean and spread of return and metrics, the end of the
    episodes (reason counts), crash and success rates. Success: flown to the time limit
    (truncated, not terminated); for XV15-Helo-v0 also within 10 m and 10 deg of the point at
    the end."""
    n = len(f.returns)
    survived = f.reasons == REASON["none"]
    ok = survived.copy()
    if "position_error_m" in f.metric_finals:
        ok &= (f.metric_finals["position_error_m"] < 10.0) & (
            f.metric_finals["heading_error_deg"] < 10.0
        )
    out: dict[str, Any] = {
        "episodes": n,
        "episode_s": float(params.max_steps_in_episode) * params.dt,
        "mean_return": float(np.mean(f.returns)),
        "std_return": float(np.std(f.returns)),
        "success_rate": float(np.mean(ok)),
        "survival_rate": float(np.mean(survived)),
        "crash_rate": float(
            np.mean((f.reasons == REASON["crash"]) | (f.reasons == REASON["ground contact"]))
        ),
        "ended_by": ended_by(f.reasons),
        "mean_length_s": float(np.mean(f.lengths)) * params.dt,
    }
    for k, v in f.metric_means.items():
        out[f"mean_{k}"] = float(np.mean(v))
        out[f"p90_{k}"] = float(np.percentile(v, 90))
    return out


def ended_by(reasons: np.ndarray) -> dict[str, int]:
    """How many episodes ended each way (:data:`ENDINGS`, those that occur), from the episodes'
    reason codes (``Flown.reasons``, shape (episodes,)): "time limit" counts the truncated."""
    r = np.asarray(reasons)
    counts = {name: int(np.sum(r == i)) for i, name in enumerate(ENDINGS)}
    return {k: v for k, v in counts.items() if v}


def markdown_table(results: dict[str, dict]) -> str:
    """The summaries of several policies as one Markdown table."""
    keys = [
        k for k in next(iter(results.values())) if k.startswith("mean_") and k != "mean_length_s"
    ]
    head = ["policy", *keys, "success_rate", "crash_rate", "survival_rate"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, s in results.items():
        vals = [f"{s[k]:.3g}" for k in keys] + [f"{s[k]:.0%}" for k in head[-3:]]
        rows.append("| " + " | ".join([name, *vals]) + " |")
    return "\n".join(rows)


def figure(results: dict[str, Flown], params: EnvParams, path: Path, metric: str) -> Path:
    """Bars of the metric's episode means per policy and a few of its time histories."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    names = list(results)
    means = [float(np.mean(results[n].metric_means[metric])) for n in names]
    p90 = [float(np.percentile(results[n].metric_means[metric], 90)) for n in names]
    a1.bar(names, means, color="tab:blue", label="mean")
    a1.scatter(names, p90, color="k", marker="_", s=400, label="90th percentile")
    a1.set_ylabel(metric.replace("_", " "))
    a1.set_title("episode means")
    a1.legend()
    t = np.arange(results[names[0]].traces[metric].shape[1]) * params.dt
    for i, n in enumerate(names):
        tr = results[n].traces[metric]
        for j in range(tr.shape[0]):
            a2.plot(t, tr[j], color=f"C{i}", lw=1, alpha=0.8, label=n if j == 0 else None)
    a2.set_xlabel("time (s)")
    a2.set_ylabel(metric.replace("_", " "))
    a2.set_title("first episodes")
    a2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def learning_curve(history: dict, path: Path, title: str) -> Path:
    """The training history's mean return against env steps, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(np.asarray(history["env_steps"]) / 1e6, history["mean_return"], marker=".")
    ax.set_xlabel("env steps (millions)")
    ax.set_ylabel("mean episode return")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def compare(
    policy,
    episodes: int = 100,
    seed: int = 0,
    env_kwargs: dict | None = None,
    baselines: bool = True,
) -> tuple[dict[str, dict], dict[str, Flown], EnvParams]:
    """A trained ``MLPPolicy`` and the baselines on the policy's env, the same seeds for all.

    Returns (summaries, per-episode results, the env's params)."""
    from xv15gym.envs.make import make_env

    kw = {**policy.env_kwargs, **(env_kwargs or {})}
    env = make_env(policy.env_id, **kw)
    params = env.default_params
    pols: list = [Deterministic(policy.act, name="trained policy")]
    if baselines:
        pols += [Zero(env.num_actions), Random(env.num_actions)]
        if policy.env_id == "XV15-Helo-v0":
            pols.append(ClassicalHover(env, params))
    # One program flies every pilot's episodes (its compile is most of the time).
    with progress().bar(1, f"{episodes} episodes each of {len(pols)} pilots", unit="run") as bar:
        runs = evaluate_all(env, pols, episodes, seed, params)
        bar.update()
    flown = {pol.name: f for pol, f in zip(pols, runs, strict=True)}
    return {n: summary(f, params) for n, f in flown.items()}, flown, params
