"""Landing gear: the aircraft rests on its struts, the loads carry its weight, brakes hold it."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from xv15gym.model import units as U
from xv15gym.model.atmosphere import dryden_initial
from xv15gym.model.frames import quat_from_euler
from xv15gym.model.integrate import SimConfig
from xv15gym.model.params import load_params
from xv15gym.model.pytree import replace
from xv15gym.model.types import Controls, State, calm_environment
from xv15gym.simulate import fly

FINE = SimConfig(substeps=20)  # 1 ms physics steps (same rotor model), the default's reference
_fly = jax.jit(fly)  # compiled once per SimConfig (its fields are static)


def _on_the_gear(p, height, vel_body, omega_body):
    """Wings level, nacelles up, rotor at its helicopter-mode speed, the wheels ``height`` m
    above the ground (attach WL 20 in, 1 ft stroke)."""
    f32 = jnp.float32
    z = lambda *s: jnp.zeros(s, f32)  # noqa: E731
    cg_height = float(p.gear_pos[0, 2] + p.gear_stroke - p.cg_ref[2])
    return State(
        pos_ned=jnp.array([0.0, 0.0, -cg_height - height], f32),
        vel_body=jnp.asarray(vel_body, f32),
        quat=quat_from_euler(f32(0.0), f32(0.0), f32(0.0)),
        omega_body=jnp.asarray(omega_body, f32),
        beta=jnp.full((2, 3), 0.04, f32),
        beta_dot=z(2, 3),
        lam=jnp.full((2, 3), 0.01, f32),
        psi=z(),
        rotor_speed=p.omega_helicopter,
        engine_power=jnp.full(2, 1e5, f32),
        gov_integral=z(),
        swash=z(2, 3),
        surfaces=z(3),
        flap=f32(math.radians(40)),
        nacelle=f32(math.pi / 2),
        gear=f32(1.0),
        sensors=z(11),
        turbulence=dryden_initial(f32),
        time=z(),
    )


def _hold(n, brake, collective=0.0):
    """``n`` env steps of fixed controls: thrust lever down, nacelles at 90, gear down."""
    f32 = jnp.float32
    c = Controls(
        long_stick=f32(0.0),
        lat_stick=f32(0.0),
        pedal=f32(0.0),
        collective=f32(collective),
        nacelle=f32(math.pi / 2),
        flap=f32(math.radians(40)),
        gear=f32(1.0),
        brake=f32(brake),
    )
    return jax.tree_util.tree_map(lambda a: jnp.full((n,), a, f32), c)


@pytest.fixture(scope="module")
def ground_run():
    jax.config.update("jax_enable_x64", False)
    p = load_params()
    x0 = _on_the_gear(p, -0.02, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])  # wheels just touching
    xf, logs = _fly(p, x0, _hold(250, 1.0), calm_environment(), jax.random.PRNGKey(0), SimConfig())
    return p, x0, xf, logs


@pytest.mark.parametrize(
    "height, vel_body, omega_body, brake, collective",
    [
        (0.3, [0.0, 0.0, 2.0], [0.0, 0.0, 0.0], 1.0, 0.0),  # 2 m/s vertical touchdown
        (0.2, [10.0, 0.5, 1.5], [0.1, 0.05, 0.0], 0.3, 0.3),  # rolling, drifting, rolling over
    ],
    ids=["vertical", "rolling"],
)
@pytest.mark.parametrize(
    "stages, load_tol, height_tol",
    [(3, 0.05, 0.01), (4, 0.015, 0.002)],
    ids=["default", "rk4"],
)
def test_touchdown_with_the_default_step_matches_1_ms_steps(
    height, vel_body, omega_body, brake, collective, stages, load_tol, height_tol
):
    """The gear's strut, tyre and friction dynamics at the default physics step (20 ms, 3
    Runge-Kutta stages) and with 4 stages: 3 s from a touchdown against 1 ms steps. Measured:
    peak load factor 3.83 against 3.66 g (vertical; 3.67 g with 4 stages), height within 7 mm
    (0.7 mm), attitude within 0.06 deg, the track within 0.8 cm (rolling, 30 m covered). The
    gear is where the third stage costs accuracy (module notes of ``integrate``)."""
    jax.config.update("jax_enable_x64", False)
    p = load_params()
    x0 = _on_the_gear(p, height, vel_body, omega_body)
    sched = _hold(150, brake, collective)
    env, key = calm_environment(), jax.random.PRNGKey(0)
    _, ref = _fly(p, x0, sched, env, key, FINE)
    _, got = _fly(p, x0, sched, env, key, SimConfig(stages=stages))
    ref, got = ({k: np.asarray(v) for k, v in d.items()} for d in (ref, got))
    assert not ref["diverged"].any() and not got["diverged"].any()
    assert ref["nz_g"].max() > 2.0  # a real impact, not a settle
    assert got["nz_g"].max() == pytest.approx(ref["nz_g"].max(), rel=load_tol)
    assert np.abs(got["altitude_ft"] - ref["altitude_ft"]).max() * U.FT < height_tol
    for k in ("theta_deg", "phi_deg", "psi_deg"):
        assert np.abs(got[k] - ref[k]).max() < 0.1, k
    assert np.abs(got["north_m"] - ref["north_m"]).max() < 0.02
    assert np.abs(got["east_m"] - ref["east_m"]).max() < 0.02


def test_rests_on_the_gear_without_diverging(ground_run):
    _, x0, xf, logs = ground_run
    assert not np.any(np.asarray(logs["diverged"]))
    # Settled: small vertical speed, near-level attitude, CG a little below its touch height.
    assert abs(float(logs["vertical_speed_fpm"][-1])) < 20.0
    assert abs(float(logs["theta_deg"][-1])) < 3.0
    assert abs(float(logs["phi_deg"][-1])) < 0.5
    sink = float(xf.pos_ned[2] - x0.pos_ned[2])
    assert 0.0 < sink < 0.5


def test_brakes_hold_the_aircraft(ground_run):
    _, x0, xf, _ = ground_run
    drift = float(jnp.linalg.norm(xf.pos_ned[:2] - x0.pos_ned[:2]))
    assert drift < 0.5


def test_gear_carries_the_weight_less_rotor_thrust(ground_run):
    p, _, xf, logs = ground_run
    from xv15gym.model.aircraft import derivatives

    c = jax.tree_util.tree_map(lambda a: a[-1], _hold(1, 1.0))  # the run's controls
    # Jitted: op-by-op dispatch of the whole model takes tens of seconds.
    _, o = jax.jit(derivatives)(p, xf, c, calm_environment(), jnp.zeros(3))
    weight = float(p.mass) * U.G0
    thrust = float(jnp.sum(o.thrust))
    carried = float(jnp.sum(o.gear_normal))
    # The thrust lever down still leaves some rotor thrust; the struts take the rest.
    assert carried == pytest.approx(weight - thrust, rel=0.1)
    assert float(o.weight_on_wheels) == 1.0


def test_retracted_gear_does_not_touch(ground_run):
    p, x0, _, _ = ground_run
    from xv15gym.model.frames import dcm_ned_from_body
    from xv15gym.model.landing_gear import gear_loads

    low = replace(x0, pos_ned=x0.pos_ned.at[2].add(0.2))  # wheels 0.2 m into the ground
    args = (p, low.pos_ned, low.vel_body, low.omega_body, dcm_ned_from_body(low.quat), p.cg_ref)
    down = gear_loads(*args, jnp.float32(1.0), jnp.float32(0.0), jnp.float32(0.0))
    up = gear_loads(*args, jnp.float32(0.0), jnp.float32(0.0), jnp.float32(0.0))
    assert float(jnp.sum(down.normal)) > 1e4
    assert float(jnp.sum(up.normal)) == 0.0
