"""Engine failures in the environments: the ``engine_failure`` keywords (a failure at a time
into each episode) and ``XV15Env.fail_engine`` (an instructor's failure at any moment), with
the live engine driving both rotors through the interconnect."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import xv15gym  # noqa: F401  (registers the envs)
from xv15gym.model import units as U

HOVER = {"perturbation": 0.0}


def _engines(env):
    """(engine power per engine, shp; rotor rpm; altitude, m) of the env's current state."""
    sim = env.unwrapped.unravel(env.unwrapped.flat_state).sim
    power = np.asarray(sim.engine_power, np.float64) / U.SHP
    return power, float(sim.rotor_speed) / U.RPM, -float(sim.pos_ned[2])


def _fly(env, seconds):
    zero = np.zeros(env.action_space.shape, np.float32)
    info = None
    for _ in range(int(round(seconds / 0.02))):
        info = env.step(zero)[4]
    return info


def test_an_engine_fails_at_its_time_and_the_other_drives_both_rotors():
    env = gym.make("XV15-Helo-v0", engine_failure="left", engine_failure_s=1.0, **HOVER)
    env.reset(seed=0)
    p0, rpm0, h0 = _engines(env)
    assert env.unwrapped.engines_failed == (False, False)
    info = _fly(env, 0.96)
    p1, _, h1 = _engines(env)
    assert p1 == pytest.approx(p0, rel=0.02)  # both still running
    assert (info["engine_failed_left"], info["engine_failed_right"]) == (0.0, 0.0)
    info = _fly(env, 3.0)
    p2, rpm2, h2 = _engines(env)
    assert env.unwrapped.engines_failed == (True, False)
    assert (info["engine_failed_left"], info["engine_failed_right"]) == (1.0, 0.0)  # in info
    assert p2[0] < 0.01 * p0[0]  # run down
    # The lever held, the live engine gives what it gave; the governor holds the rotor speed
    # on one shaft for both rotors by taking collective off, and the aircraft sinks.
    assert p2[1] == pytest.approx(p0[1], rel=0.03)
    assert abs(rpm2 / rpm0 - 1.0) < 0.02
    assert h2 < h1 - 3.0, (h0, h1, h2)
    # A new episode starts with both engines again, and fails the same one at its time.
    env.reset(seed=1)
    assert env.unwrapped.engines_failed == (False, False)
    env.close()


def test_the_instructor_fails_an_engine_in_flight_until_the_reset():
    env = gym.make("XV15-Helo-v0", **HOVER)
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.fail_engine("left")
    env.reset(seed=0)
    p0 = _engines(env)[0]
    _fly(env, 0.5)
    env.unwrapped.fail_engine("right")
    _fly(env, 3.0)
    p = _engines(env)[0]
    assert env.unwrapped.engines_failed == (False, True)
    assert p[1] < 0.01 * p0[1] and p[0] == pytest.approx(p0[0], rel=0.03)
    env.reset(seed=0)
    assert env.unwrapped.engines_failed == (False, False)
    with pytest.raises(ValueError, match="left' or 'right"):
        env.unwrapped.fail_engine("both")
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"engine_failure": "middle"}, "engine_failure must be one of"),
        ({"engine_failure": 1}, "engine_failure must be one of"),
        ({"engine_failure_s": -1.0}, "engine_failure_s"),
        ({"engine_failure_s": float("nan")}, "engine_failure_s"),
    ],
)
def test_a_bad_engine_failure_keyword_is_refused_naming_it(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("XV15-Helo-v0", **kwargs)
