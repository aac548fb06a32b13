"""The Gymnasium environments: checkers, determinism, one compile, rendering, the vector env and
its autoreset, the SB3 adapter, and bad input."""

from __future__ import annotations

import os
import subprocess
import sys

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import xv15gym
from xv15gym.envs.core import REASON
from xv15gym.envs.gym_env import XV15Env, compiled
from xv15gym.envs.vector import XV15VectorEnv
from xv15gym.model.pytree import replace

IDS = list(xv15gym.ENV_IDS)
# The options each id is checked with besides its defaults.
OPTIONS = [{}, {"scas": False}, {"wind_kt": 15.0, "turbulence": "moderate"}]


def test_import_of_the_envs_imports_neither_casadi_nor_control():
    code = (
        "import sys, xv15gym.envs, xv15gym.envs.gym_env, xv15gym.envs.vector; "
        "bad = [m for m in ('casadi', 'control') if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_every_id_is_registered_with_its_vector_entry_point():
    for env_id in IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point == "xv15gym.envs.gym_env:XV15Env"
        assert spec.vector_entry_point == "xv15gym.envs.vector:XV15VectorEnv"


@pytest.mark.parametrize("options", OPTIONS, ids=["default", "sas-only", "wind-turbulence"])
@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_checkers_pass(env_id, options):
    env = gym.make(env_id, render_mode="rgb_array", **options)
    check_env(env.unwrapped)
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(gym.make(env_id, **options).unwrapped, warn=True)


def _rollout(env, seed, n=60):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-0.3, 0.3, env.action_space.shape))
        out.append(np.concatenate([obs, [r, term, trunc]]))
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return out


def test_the_same_seed_gives_identical_rollouts_and_another_seed_does_not():
    a = _rollout(gym.make("XV15-Helo-v0", turbulence="light"), 3)
    b = _rollout(gym.make("XV15-Helo-v0", turbulence="light"), 3)
    c = _rollout(gym.make("XV15-Helo-v0", turbulence="light"), 4)
    assert all(np.array_equal(u, v) for u, v in zip(a, b, strict=True))
    assert not np.array_equal(a[1], c[1])


def test_seeds_past_32_bits_give_other_episodes_and_small_seeds_keep_theirs():
    from xv15gym.envs.gym_env import key_of_seed

    np.testing.assert_array_equal(key_of_seed(7), jax.random.PRNGKey(7))
    keys = {tuple(np.asarray(key_of_seed(s)).tolist()) for s in (0, 7, 2**32, 2**32 + 7, 2**64)}
    assert len(keys) == 5
    env = gym.make("XV15-Helo-v0")
    o7, _ = env.reset(seed=7)
    o_big, _ = env.reset(seed=2**32 + 7)
    assert not np.allclose(o7, o_big)
    with pytest.raises(ValueError):
        key_of_seed(-1)


def test_reset_info_has_the_step_infos_keys_and_a_vector_resets_too():
    env = gym.make("XV15-Helo-v0")
    _, info0 = env.reset(seed=0)
    _, _, _, _, info1 = env.step(np.zeros(4, np.float32))
    assert set(info0) == set(info1) and info0["time_s"] == 0.0
    assert info0["position_error_m"] > 0.0  # the start's seeded offset
    assert info1["time_s"] == 0.02  # to the microsecond, not float32's 0.0199999...
    venv = XV15VectorEnv(3, "XV15-Helo-v0")
    _, vinfo = venv.reset(seed=0)
    np.testing.assert_allclose(vinfo["position_error_m"][0], info0["position_error_m"], 1e-5)


def test_the_hover_tasks_ground_speed_is_horizontal():
    from xv15gym.model.frames import dcm_ned_from_body

    core = compiled("XV15-Helo-v0", {}).core
    params = core.default_params
    _, st = core.reset_env(jax.random.PRNGKey(0), params)
    down = jnp.asarray([1.0, 2.0, 8.0], st.sim.vel_body.dtype)  # m/s north, east, down
    sim = replace(st.sim, vel_body=dcm_ned_from_body(st.sim.quat).T @ down)
    m = core.task.metrics(replace(st, sim=sim), params)
    assert float(m["ground_speed_m_s"]) == pytest.approx(np.hypot(1.0, 2.0), rel=1e-5)


def test_a_step_after_termination_repeats_the_end_with_a_warning():
    env = gym.make("XV15-Helo-v0")
    env.reset(seed=0)
    down = np.array([0.0, 0.0, 0.0, -1.0], np.float32)  # lever full down: it sinks
    for _ in range(1000):
        obs, _, term, trunc, info = env.step(down)
        if term or trunc:
            break
    assert term and info["reason"] in ("ground contact", "crash")
    with pytest.warns(UserWarning, match="after the episode terminated"):
        obs2, r2, term2, trunc2, info2 = env.step(down)
    np.testing.assert_array_equal(obs2, obs)
    assert (r2, term2, trunc2) == (0.0, True, False) and info2 == info
    env.reset(seed=1)
    assert not env.step(down)[2]  # flying again


def test_a_pickled_env_flies_on_from_the_same_state():
    import pickle

    env = XV15Env("XV15-Helo-v0", wind_kt=5.0)
    env.reset(seed=4)
    a = np.array([0.1, -0.1, 0.0, 0.05], np.float32)
    for _ in range(5):
        env.step(a)
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = copy.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_step_and_reset_compile_once_per_configuration_structure():
    env = XV15Env("XV15-Helo-v0")
    progs = compiled("XV15-Helo-v0", {}).programs
    for seed in range(3):
        env.reset(seed=seed)
        for k in range(5):
            env.step(np.full(4, 0.1 * k, np.float32))
    env.reset(options={"start": env.start_names[0]})
    assert progs.step._cache_size() == 1
    assert progs.reset._cache_size() == 1
    # Other keyword values (SCAS off, wind, a time limit) run the same compiled programs.
    other = XV15Env("XV15-Helo-v0", scas=False, wind_kt=10.0, episode_s=5.0)
    assert (
        compiled("XV15-Helo-v0", {"scas": False, "wind_kt": 10.0, "episode_s": 5.0}).programs
        is progs
    )
    other.reset(seed=0)
    other.step(np.zeros(4, np.float32))
    assert progs.step._cache_size() == 1 and progs.reset._cache_size() == 1


def test_rgb_array_renders_the_flight_display_and_it_moves_with_the_state():
    env = gym.make("XV15-Helo-v0", render_mode="rgb_array")
    env.reset(seed=0)
    img0 = env.render()
    assert img0.shape == (480, 640, 3) and img0.dtype == np.uint8
    for _ in range(100):  # full right stick: the aircraft banks
        env.step(np.array([0.0, 1.0, 0.0, 0.0], np.float32))
    img1 = env.render()
    assert img1.shape == img0.shape
    changed = np.mean(np.any(img0 != img1, axis=-1))
    assert changed > 0.05, changed
    r = env.unwrapped.readout()
    assert r.phi_deg > 3.0  # right bank on the display's attitude


def test_human_render_mode_opens_a_window_headless():
    env = gym.make("XV15-Helo-v0", render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    env.step(np.zeros(4, np.float32))
    env.close()


# ------------------------------------------------------------------------------------------------
# Vector env
# ------------------------------------------------------------------------------------------------
def test_make_vec_builds_the_native_vector_env():
    venv = gym.make_vec("XV15-Helo-v0", num_envs=3, scas=False)
    assert isinstance(venv.unwrapped, XV15VectorEnv)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 17) and venv.observation_space.contains(obs)
    obs, r, term, trunc, info = venv.step(np.zeros((3, 4), np.float32))
    assert r.shape == term.shape == trunc.shape == (3,)
    assert set(info["reason"]) == {"none"}
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP


def test_env_i_of_the_vector_env_equals_the_single_env_with_its_seed():
    n, seed = 4, 20
    venv = XV15VectorEnv(n, "XV15-Helo-v0", episode_s=0.6)
    single = XV15Env("XV15-Helo-v0", episode_s=0.6)
    ov, _ = venv.reset(seed=seed)
    os_, _ = single.reset(seed=seed + 2)
    np.testing.assert_allclose(ov[2], os_, atol=1e-6)
    rng = np.random.default_rng(0)
    ends, single_done = 0, False
    for _ in range(70):  # two episodes of 30 steps and the resets between them
        a = rng.uniform(-0.5, 0.5, (n, 4)).astype(np.float32)
        ov, rv, tv, uv, _ = venv.step(a)
        if single_done:
            os_, _ = single.reset()
            rs, ts, us = 0.0, False, False
        else:
            os_, rs, ts, us, _ = single.step(a[2])
        single_done = ts or us
        ends += single_done
        np.testing.assert_allclose(ov[2], os_, atol=1e-4)
        assert rv[2] == pytest.approx(rs, abs=1e-5) and (tv[2], uv[2]) == (ts, us)
    assert ends == 2


def test_next_step_autoreset_resets_on_the_step_after_the_end():
    venv = XV15VectorEnv(2, "XV15-Helo-v0", episode_s=0.1)  # 5 steps
    venv.reset(seed=0)
    zeros = np.zeros((2, 4), np.float32)
    for _ in range(4):
        _, _, term, trunc, _ = venv.step(zeros)
        assert not (term.any() or trunc.any())
    _, _, term, trunc, info = venv.step(zeros)
    assert trunc.all() and not term.any()
    obs, r, term, trunc, info = venv.step(zeros)  # the reset step: action ignored
    assert np.all(r == 0.0) and not (term.any() or trunc.any())
    assert np.all(info["time_s"] == 0.0)
    assert venv.observation_space.contains(obs)


@pytest.mark.parametrize("same_step", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_a_few_resets_by_gather_equal_every_envs_reset_and_select(same_step):
    # Three of four envs reset: gathered (the default capacity, here 4: the program the
    # tests above compiled) and by the full masked reset (capacity 2) the results are the
    # same; the other env's row is the plain step's (the same program with no env to reset).
    # Same-step mode shares the code: slow, for its compiles.
    from xv15gym.envs.vector import _batched, reset_capacity

    n = 4
    venv = XV15VectorEnv(n, "XV15-Helo-v0", episode_s=0.6)
    venv.reset(seed=3)
    states, keys = venv._states, venv._keys
    mask = np.zeros(n, bool)
    mask[[0, 1, 3]] = True
    a = np.random.default_rng(1).uniform(-0.5, 0.5, (n, 4)).astype(np.float32)
    if same_step:
        # Three episodes reach their time limit this step.
        last = venv._c.params.max_steps_in_episode - 1
        states = replace(states, steps=jnp.where(mask, last, states.steps))
        ends = jnp.zeros(n, bool)
    else:
        ends = jnp.asarray(mask)

    def run(capacity):
        fns = _batched(venv._c, same_step, capacity)
        return fns["step"](states, keys, jnp.asarray(a), ends)

    assert reset_capacity(n) == 4
    sparse, dense = run(reset_capacity), run(lambda n: 2)
    # Equal to float32 rounding (the two programs fuse differently).
    leaves = jax.tree_util.tree_leaves
    for u, v in zip(leaves(sparse), leaves(dense), strict=True):
        np.testing.assert_allclose(np.asarray(u), np.asarray(v), rtol=1e-5, atol=1e-6)
    out, final = np.asarray(sparse[2]), np.asarray(sparse[3])
    if same_step:
        np.testing.assert_array_equal(out[~mask], final[~mask])  # the step's own rows
        assert np.all(final[mask, -1] > 0.0)  # the final rows: the ended episodes' clocks
    else:
        plain = _batched(venv._c, False)["step"](states, keys, jnp.asarray(a), ends & False)
        np.testing.assert_allclose(out[~mask], np.asarray(plain[2])[~mask], rtol=1e-5, atol=1e-6)
    assert np.all(out[mask, -1] == 0.0) and np.all(out[~mask, -1] > 0.0)


def test_make_vec_takes_gym_makes_max_episode_steps():
    venv = gym.make_vec("XV15-Helo-v0", num_envs=2, max_episode_steps=3)
    venv.reset(seed=0)
    zeros = np.zeros((2, 4), np.float32)
    truncs = [venv.step(zeros)[3].all() for _ in range(3)]
    assert truncs == [False, False, True]
    with pytest.raises(ValueError, match="not both"):
        XV15VectorEnv(2, "XV15-Helo-v0", max_episode_steps=3, episode_s=1.0)
    with pytest.raises(ValueError, match="max_episode_steps must be a positive integer"):
        XV15VectorEnv(2, "XV15-Helo-v0", max_episode_steps=0)


def test_same_step_autoreset_gives_the_final_observation_in_info():
    venv = XV15VectorEnv(2, "XV15-Helo-v0", episode_s=0.1, autoreset_mode="SameStep")
    venv.reset(seed=0)
    zeros = np.zeros((2, 4), np.float32)
    for _ in range(4):
        obs, _, _, trunc, info = venv.step(zeros)
        assert "final_obs" not in info
    obs, _, term, trunc, info = venv.step(zeros)
    assert trunc.all() and info["_final_obs"].all()
    final = np.stack(info["final_obs"])
    assert final.shape == obs.shape and not np.allclose(final, obs)
    assert list(info["final_info"]["reason"]) == ["none", "none"]
    assert np.all(info["time_s"] == 0.0)  # the new episodes' clocks


def test_domain_randomisation_is_a_vmap_over_params():
    import jax
    import jax.numpy as jnp

    from xv15gym.model.pytree import replace

    env = xv15gym.make_env("XV15-Helo-v0")
    p = env.default_params
    masses = jnp.asarray([-300.0, 0.0, 300.0])  # kg added to the start's mass
    ps = replace(p, mass_offset=masses)
    # in_axes: every member shared but the mass offset.
    axes = replace(jax.tree_util.tree_map(lambda _: None, p), mass_offset=0)

    def fly(params, key):
        _, st = env.reset_env(key, params)

        def body(_, st):
            return env.step_env(key, st, jnp.zeros(4), params)[1]

        return jax.lax.fori_loop(0, 25, body, st).sim.pos_ned[2]

    z = jax.jit(jax.vmap(fly, in_axes=(axes, None)))(ps, jax.random.PRNGKey(0))
    # Heavier sinks, lighter climbs from the same trim (NED z is down).
    assert z[0] < z[1] < z[2]


# ------------------------------------------------------------------------------------------------
# SB3
# ------------------------------------------------------------------------------------------------
def test_sb3_ppo_runs_a_few_thousand_steps_on_the_adapter():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from xv15gym.envs.sb3 import XV15SB3VecEnv

    venv = XV15SB3VecEnv("XV15-Helo-v0", num_envs=16, seed=0, episode_s=1.0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=256, n_epochs=2, verbose=0, seed=0)
    model.learn(total_timesteps=3072)
    assert model.num_timesteps >= 3072


def test_sb3_adapter_meets_the_vecenv_contract():
    pytest.importorskip("stable_baselines3")
    from xv15gym.envs.sb3 import XV15SB3VecEnv

    venv = XV15SB3VecEnv("XV15-Helo-v0", num_envs=2, episode_s=0.1)
    venv.seed(7)
    obs = venv.reset()
    assert obs.shape == (2, 17)
    for _ in range(5):
        obs, rew, dones, infos = venv.step(np.zeros((2, 4), np.float32))
    assert dones.all() and len(infos) == 2
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (17,)
        assert not np.allclose(info["terminal_observation"], obs[0])


# ------------------------------------------------------------------------------------------------
# Bad input
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([np.nan, 0, 0, 0], np.float32), "finite"),
        (np.array([np.inf, 0, 0, 0], np.float32), "finite"),
        (np.zeros(3, np.float32), "shape"),
        (np.zeros((1, 4), np.float32), "shape"),
        (["a", "b", "c", "d"], "numeric"),
    ],
)
def test_bad_actions_are_refused_with_a_clear_error(action, match):
    env = gym.make("XV15-Helo-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    obs, *_ = env.step(np.zeros(4, np.float32))  # nothing lost: the env steps on
    assert np.all(np.isfinite(obs))


def test_out_of_range_actions_are_clipped_to_the_action_space():
    a = XV15Env("XV15-Helo-v0")
    b = XV15Env("XV15-Helo-v0")
    a.reset(seed=1)
    b.reset(seed=1)
    oa, ra, *_ = a.step(np.array([5.0, -7.0, 2.0, -3.0], np.float32))
    ob, rb, *_ = b.step(np.array([1.0, -1.0, 1.0, -1.0], np.float32))
    np.testing.assert_array_equal(oa, ob)
    assert ra == rb


def test_a_non_finite_action_in_the_core_ends_the_episode_without_nan():
    import jax
    import jax.numpy as jnp

    env = xv15gym.make_env("XV15-Helo-v0")
    p = env.default_params
    obs, st = env.reset_env(jax.random.PRNGKey(0), p)
    obs, st, r, done, info = jax.jit(env.step_env)(
        jax.random.PRNGKey(1), st, jnp.array([jnp.nan, 0, 0, 0]), p
    )
    assert bool(done) and int(info["reason"]) == REASON["invalid action"]
    assert np.all(np.isfinite(np.asarray(obs))) and float(r) == 0.0


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"wind": 3.0}, TypeError, "wind"),
        ({"wind_kt": -1.0}, ValueError, "wind_kt"),
        ({"wind_kt": float("nan")}, ValueError, "wind_kt"),
        ({"turbulence": "strong"}, ValueError, "turbulence"),
        ({"scas": "yes"}, ValueError, "scas"),
        ({"episode_s": 0.0}, ValueError, "episode_s"),
        ({"action_repeat": 0}, ValueError, "action_repeat"),
        ({"weight_lb": 99999.0}, ValueError, "weight_lb"),
        ({"cg_offset_in": (1.0, 2.0)}, ValueError, "cg_offset_in"),
    ],
)
def test_invalid_keywords_are_rejected_by_name(kwargs, error, match):
    with pytest.raises(error, match=match):
        gym.make("XV15-Helo-v0", **kwargs)


def test_a_render_mode_the_env_does_not_have_is_rejected():
    with pytest.raises(ValueError, match="render_mode"):
        XV15Env("XV15-Helo-v0", render_mode="ascii")


def test_reset_options_name_the_start_and_reject_unknown_ones():
    env = XV15Env("XV15-Helo-v0", weight_lb=[11000.0, 13000.0])
    assert len(env.start_names) == 2
    env.reset(seed=0, options={"start": "hover_n90_0kt_0ft_11000lb"})
    with pytest.raises(ValueError, match="not one of"):
        env.reset(options={"start": "nowhere"})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"wind": 3})


def test_the_corridor_band_interpolates_the_envelope_file():
    import jax.numpy as jnp

    from xv15gym.demo import load_envelope
    from xv15gym.envs.envelope import corridor_band, limits_from_envelope
    from xv15gym.model import units as U
    from xv15gym.model.params import load_params

    data = load_envelope()
    lim = limits_from_envelope(data, load_params().t_wing)
    cor = data["corridor"]
    for deg in (0.0, 7.5, 30.0, 62.0, 77.0, 88.0, 90.0, 95.0):
        lo, hi = corridor_band(lim, jnp.float32(np.radians(deg)))
        want_lo = np.interp(deg, cor["nacelle_deg"], cor["cas_min_kt"])
        want_hi = np.interp(deg, cor["nacelle_deg"], cor["cas_max_kt"])
        assert float(lo) / U.KT == pytest.approx(want_lo, abs=1e-3)
        assert float(hi) / U.KT == pytest.approx(want_hi, abs=1e-3)


def test_the_committed_environment_manuals_are_current():
    """On failure: python -m xv15gym.envs.manuals > docs/environments.md"""
    from pathlib import Path

    from xv15gym.envs.manuals import all_manuals

    doc = Path(__file__).resolve().parents[2] / "docs" / "environments.md"
    assert doc.read_text(encoding="utf-8") == all_manuals()


@pytest.mark.parametrize("env_id", xv15gym.ENV_IDS)
def test_observations_and_rewards_stay_float32_in_a_process_with_x64_on(env_id):
    # After a trim in the same process (x64 on), the envs keep their float32 observations,
    # rewards and state, as the RL libraries' float32 buffers expect (traced only).
    import jax
    import jax.numpy as jnp

    from xv15gym.envs.make import make_env

    with jax.enable_x64(True):
        core = make_env(env_id)
        params = core.default_params
        key = jax.random.PRNGKey(0)
        obs, st = jax.eval_shape(core.reset_env, key, params)
        obs2, st2, reward, _, _ = jax.eval_shape(
            core.step_env, key, st, jnp.zeros(core.num_actions, jnp.float32), params
        )
    assert obs.dtype == obs2.dtype == reward.dtype == jnp.float32
    wide = [a for a in jax.tree_util.tree_leaves(st2) if a.dtype == jnp.float64]
    assert not wide


def test_the_stall_warning_sounds_near_the_wings_cl_max_in_the_air_only():
    import math

    import jax.numpy as jnp

    from control_design.envelope import stall_alpha_deg
    from xv15gym.demo import load_envelope
    from xv15gym.envs.envelope import limits_from_envelope, stall_warning
    from xv15gym.model import units as U
    from xv15gym.model.params import load_params

    p = load_params()
    lim = limits_from_envelope(load_envelope(), p.t_wing)
    margin_deg = load_envelope()["stall_warning"]["alpha_margin_deg"]
    f = jnp.float32
    for nac, flap in ((0.0, 0.0), (30.0, 20.0), (60.0, 40.0), (90.0, 40.0)):
        a_stall = stall_alpha_deg(p, nac, flap)  # the envelope's, off the same table
        nac_r, flap_r = f(math.radians(nac)), f(math.radians(flap))

        def warn(alpha_deg, cas_kt=150.0, airborne=True, nac_r=nac_r, flap_r=flap_r):
            w, m = stall_warning(
                lim, f(math.radians(alpha_deg)), f(cas_kt * U.KT), nac_r, flap_r, airborne
            )
            return bool(w), math.degrees(float(m))

        assert warn(a_stall - margin_deg - 0.3)[0] is False
        on, m = warn(a_stall - margin_deg + 0.3)
        assert on and m == pytest.approx(margin_deg - 0.3, abs=1e-3)
        assert warn(a_stall + 5.0)[0] is True  # past the stall it goes on sounding
        assert warn(a_stall + 5.0, cas_kt=30.0)[0] is False  # the rotors carry the weight
        assert warn(a_stall + 5.0, airborne=False)[0] is False
