"""The SB3 adapter's per-env calls (one batched env behind N indices: one result per index, or
a clear refusal), the SB3 trainer's mini-batch, and the evaluation's count of how episodes
ended."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from xv15gym.envs.core import REASON
from xv15gym.rl.evaluate import Flown, ended_by, summary
from xv15gym.rl.train_sb3 import minibatch_size

N = 4


@pytest.fixture(scope="module")
def venv():
    pytest.importorskip("stable_baselines3")
    from xv15gym.envs.sb3 import XV15SB3VecEnv

    v = XV15SB3VecEnv("XV15-Helo-v0", num_envs=N, seed=0, episode_s=0.1)
    v.reset()
    yield v
    v.close()


def _count_resets(venv, monkeypatch) -> list:
    calls = []
    reset = venv.venv.reset

    def counted(**kw):
        calls.append(kw)
        return reset(**kw)

    monkeypatch.setattr(venv.venv, "reset", counted)
    return calls


def test_env_method_reset_resets_the_batch_once_and_returns_one_result_per_env(venv, monkeypatch):
    calls = _count_resets(venv, monkeypatch)
    out = venv.env_method("reset", seed=3)
    assert len(calls) == 1 and len(out) == N
    want, want_info = venv.venv.reset(seed=3)
    for i, (obs, info) in enumerate(out):
        assert obs.shape == (17,)
        np.testing.assert_array_equal(obs, want[i])
        assert info == {k: v[i] for k, v in want_info.items() if not k.startswith("_")}
    assert len(venv.reset_infos) == N
    # All envs in another order: still one reset, the results in the order asked.
    out = venv.env_method("reset", seed=3, indices=[3, 2, 1, 0])
    np.testing.assert_array_equal(np.stack([o for o, _ in out]), want[::-1])


def test_per_env_calls_on_some_of_the_envs_are_refused(venv, monkeypatch):
    calls = _count_resets(venv, monkeypatch)
    with pytest.raises(NotImplementedError, match="one batched env"):
        venv.env_method("reset", indices=[0, 2])
    with pytest.raises(NotImplementedError, match="one batched env"):
        venv.env_method("reset", indices=1)
    assert calls == []
    with pytest.raises(NotImplementedError, match="only 'reset', 'render' and 'close'"):
        venv.env_method("step", np.zeros(4, np.float32))
    with pytest.raises(IndexError, match="out of range"):
        venv.env_method("render", indices=[N])
    assert venv.env_method("render", indices=[0, 1]) == [None, None]


def test_set_attr_applies_to_all_envs_or_is_refused(venv):
    before = venv.venv.env_id
    with pytest.raises(NotImplementedError, match="all of them or none"):
        venv.set_attr("env_id", "other", indices=[1])
    assert venv.venv.env_id == before
    with pytest.raises(NotImplementedError, match="spaces"):
        venv.set_attr("action_space", venv.action_space)
    try:
        venv.set_attr("env_id", "renamed")
        assert venv.get_attr("env_id") == ["renamed"] * N
        venv.set_attr("env_id", before, indices=range(N))
        assert venv.get_attr("env_id", indices=[2]) == [before]
    finally:
        venv.venv.env_id = before


def test_get_attr_gives_each_env_its_own_space_and_the_shared_values(venv):
    spaces = venv.get_attr("observation_space")
    assert len(spaces) == N and all(s.shape == (17,) for s in spaces)
    assert venv.get_attr("action_space", indices=0)[0].shape == (4,)
    assert venv.get_attr("render_mode", indices=[0, 3]) == [None, None]
    assert venv.has_attr("metric_names") and not venv.has_attr("no_such_attribute")
    assert venv.env_is_wrapped(object, indices=[1, 2]) == [False, False]


def test_get_images_warns_and_gives_none_per_env_as_sb3_does_without_rgb_array(venv):
    with pytest.warns(UserWarning, match="no render mode"):
        assert venv.get_images() == [None] * N


def test_the_sb3_minibatch_fits_the_rollout_and_keeps_the_shipped_recipe():
    assert minibatch_size(128, 4) == 512  # `--num-envs 4`: the whole rollout of 4 x 128
    assert minibatch_size(128, 64) == 2048  # the default, the shipped policy's
    assert minibatch_size(128, 16, batch_size=256) == 256


def _flown(reasons) -> Flown:
    n = len(reasons)
    return Flown(
        returns=np.zeros(n),
        lengths=np.full(n, 10),
        reasons=np.asarray(reasons, np.int32),
        metric_means={},
        metric_finals={},
        traces={},
    )


def test_an_episode_flown_to_the_time_limit_is_counted_as_ended_by_it():
    """`xv15 evaluate` once said ``"ended_by": {"none": 100}`` of 100 episodes all truncated."""
    params = SimpleNamespace(max_steps_in_episode=10, dt=0.1)
    reasons = [REASON["none"], REASON["crash"], REASON["none"], REASON["departure"]]
    want = {"time limit": 2, "crash": 1, "departure": 1}
    assert ended_by(np.asarray(reasons)) == want
    s = summary(_flown(reasons), params)
    assert s["ended_by"] == want
    assert s["survival_rate"] == 0.5 and s["crash_rate"] == 0.25
    assert summary(_flown([REASON["none"]] * 3), params)["ended_by"] == {"time limit": 3}
