"""Policies, evaluation and training: the shipped hover policy flies without PyTorch and beats
the zero and random baselines, the policy files round-trip and refuse edits, the baselines do
what they say, and both trainers run."""

from __future__ import annotations

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from xv15gym.model.params import DataError
from xv15gym.rl.policy import SHIPPED, MLPPolicy, load_shipped


def _policy(n_obs=17, n_act=4, seed=0, norm=True):
    r = np.random.default_rng(seed)
    w = (
        (r.normal(size=(n_obs, 8)).astype(np.float32), r.normal(size=8).astype(np.float32)),
        (r.normal(size=(8, n_act)).astype(np.float32), r.normal(size=n_act).astype(np.float32)),
    )
    return MLPPolicy(
        weights=w,
        activation="tanh",
        obs_mean=np.full(n_obs, 0.1, np.float32) if norm else None,
        obs_std=np.full(n_obs, 2.0, np.float32) if norm else None,
        action_low=-np.ones(n_act, np.float32),
        action_high=np.ones(n_act, np.float32),
        env_id="XV15-Helo-v0",
        env_kwargs={"action_repeat": 5},
        meta={"trainer": "test", "seed": seed},
    )


def test_a_policy_is_an_mlp_on_normalised_observations_clipped_to_the_action_space():
    pol = _policy()
    obs = np.random.default_rng(1).normal(size=(5, 17)).astype(np.float32)
    (w0, b0), (w1, b1) = pol.weights
    want = np.clip(np.tanh(((obs - 0.1) / 2.0) @ w0 + b0) @ w1 + b1, -1.0, 1.0)
    got = jax.jit(jax.vmap(pol.act))(jnp.asarray(obs))
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-6)


def test_policy_files_round_trip_and_refuse_edited_weights(tmp_path):
    pol = _policy(norm=False)
    npz, js = pol.save(tmp_path / "p")
    back = MLPPolicy.load(tmp_path / "p.npz")
    obs = jnp.linspace(-1.0, 1.0, 17)
    np.testing.assert_array_equal(np.asarray(back.act(obs)), np.asarray(pol.act(obs)))
    assert back.env_kwargs == {"action_repeat": 5} and back.meta["trainer"] == "test"
    data = bytearray(npz.read_bytes())
    data[-20] ^= 0xFF
    npz.write_bytes(bytes(data))
    with pytest.raises(DataError, match="do not match"):
        MLPPolicy.load(tmp_path / "p")
    with pytest.raises(DataError, match="not found"):
        MLPPolicy.load(tmp_path / "none")
    js.write_text("{", encoding="utf-8")
    with pytest.raises(DataError, match="malformed"):
        MLPPolicy.load(tmp_path / "p")


def test_the_shipped_policy_loads_without_pytorch_or_flax():
    code = (
        "import sys, json, numpy as np; "
        "from xv15gym.rl.policy import load_shipped; p = load_shipped(); "
        "a = np.asarray(p.act(np.zeros(17, np.float32))); "
        "bad = [m for m in ('torch', 'flax', 'rejax', 'stable_baselines3') if m in sys.modules]; "
        "print(json.dumps({'shape': list(a.shape), 'bad': bad}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=120
    )
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    assert rec == {"shape": [4], "bad": []}


def test_the_shipped_policy_records_how_it_was_trained():
    p = load_shipped()
    assert p.env_id == "XV15-Helo-v0"
    for key in ("trainer", "command", "seed", "total_timesteps", "wall_s", "hyperparameters"):
        assert key in p.meta, key
    assert p.meta["command"].startswith("xv15 train")
    assert json.loads(SHIPPED.with_suffix(".json").read_text())["weights_sha256"]


def test_evaluate_contract_the_shipped_policy_beats_zero_input_and_random(tmp_path, capsys):
    """`xv15 evaluate --json` flies the shipped policy and the three baselines on the same
    seeds (short episodes here; the README's table is of 100 episodes of 60 s)."""
    from xv15gym.cli import main

    kw = json.dumps({"episode_s": 20.0})
    code = main(
        ["evaluate", "--episodes", "8", "--env-kwargs", kw, "--out", str(tmp_path), "--json"]
    )
    assert code == 0
    rec = json.loads(capsys.readouterr().out)
    res = rec["results"]
    assert set(res) == {"trained policy", "zero input", "random", "classical pilot"}
    err = {k: v["mean_position_error_m"] for k, v in res.items()}
    assert err["trained policy"] < err["zero input"] and err["trained policy"] < err["random"]
    assert res["trained policy"]["crash_rate"] == 0.0
    # The classical pilot holds the point; hands off (zero input) the aircraft drifts away.
    assert res["classical pilot"]["survival_rate"] == 1.0 and err["classical pilot"] < 10.0
    assert err["zero input"] > 2.0 * err["classical pilot"]
    for f in ("evaluation.json", "evaluation.md", "evaluation.png"):
        assert (tmp_path / f).is_file()


def test_jax_native_ppo_trains_and_exports_a_policy():
    pytest.importorskip("rejax")
    from xv15gym.rl.train_jax import train_ppo

    seen = []
    # In a process with x64 on (after a trim, say): the trainer keeps rejax in float32.
    with jax.enable_x64(True):
        pol, hist = train_ppo(
            "XV15-Helo-v0",
            {"episode_s": 2.0},
            total_timesteps=2 * 64 * 16,
            num_envs=64,
            num_steps=16,
            num_minibatches=4,
            eval_every=64 * 8,  # half an iteration: one per iteration, not an overshoot
            eval_episodes=4,
            progress=lambda s, r, n: seen.append(s),
        )
    assert hist["env_steps"] == [1024, 2048] and len(hist["mean_return"]) == 2
    assert seen == [1024, 2048]
    assert np.asarray(pol.act(jnp.zeros(17))).shape == (4,)
    assert pol.meta["total_timesteps"] == 2048


def test_train_contract_sb3_writes_policy_logs_checkpoints_and_curve(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from xv15gym.cli import main

    out = tmp_path / "sb3"
    args = ["train", "--trainer", "sb3", "--timesteps", "2048", "--num-envs", "8"]
    args += ["--env-kwargs", json.dumps({"episode_s": 1.0}), "--out", str(out), "--quiet"]
    assert main(args) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["trainer"] == "sb3" and rec["env_steps"] >= 2048
    for f in (
        "policy.npz",
        "policy.json",
        "history.json",
        "learning_curve.png",
        "monitor.monitor.csv",
    ):
        assert (out / f).is_file(), f
    assert any((out / "tensorboard").rglob("events.out.tfevents.*"))
    assert (out / "checkpoints" / "final.zip").is_file()
    pol = MLPPolicy.load(out / "policy")
    assert pol.meta["trainer"].startswith("stable-baselines3")
    # 8 envs of 128 steps: the mini-batch is the whole rollout of 1024, and recorded so.
    assert pol.meta["hyperparameters"]["batch_size"] == 1024
    assert np.asarray(pol.act(jnp.zeros(17))).shape == (4,)


def test_train_refuses_a_bad_keyword_before_any_compile(capsys):
    from xv15gym.cli import main

    assert main(["train", "--env-kwargs", json.dumps({"wind": 3}), "--quiet"]) == 2
    assert "wind" in capsys.readouterr().err
