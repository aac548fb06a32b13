"""The nonlinear model with the FCC is stable at trim with the SCAS on and off.

From the trim library's hover (nacelle 90 deg, 0 kt, sea level), helicopter mode at 40 KCAS
(1,500 ft; where the SAS-only linear loop keeps a slow pitch-heave divergence, time to double
above 50 s: see test_design) and airplane mode (nacelle 0, 180 KCAS, 1,500 ft), the ground 300 m
below the start, the aircraft is disturbed (body rates +2 deg/s in roll and pitch, +1 deg/s in
yaw; +1, +0.5, +0.5 m/s along the body axes) and flown hands-off for 45 s with the SAS only and
with the SCAS on (the default step, float32, 50 Hz frames). The disturbance must die out: no
divergence, and the attitude excursion of the last 10 s well below that of the first 15 s."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from xv15gym.model.fcc import load_fcc
from xv15gym.model.params import load_params
from xv15gym.model.pytree import replace
from xv15gym.model.trim_library import start
from xv15gym.model.types import calm_environment
from xv15gym.simulate import fly

DT = 0.02
N = int(45.0 / DT)
# Trim library entries (xv15gym/data/trim_library.json).
POINTS = {
    "hover": "hover_n90_0kt_0ft_13000lb",
    "heli-40kt": "corridor_n90_40kt_1500ft_13000lb",
    "airplane": "airplane_n0_180kt_1500ft_13000lb",
}


@pytest.fixture(scope="module")
def disturbed():
    pf = replace(load_params(dtype=jnp.float32), fcc=load_fcc())
    runner = jax.jit(fly)
    # The ground 300 m below the start (a sea-level hover trim's CG is at the origin).
    env = replace(calm_environment(), ground_altitude=jnp.float32(-300.0))
    f = jnp.float32

    def run(name, scas):
        p, x, c = start(POINTS[name], pf, scas=scas)
        x = replace(
            x,
            omega_body=x.omega_body + jnp.asarray(np.radians([2.0, 2.0, 1.0]), f),
            vel_body=x.vel_body + jnp.asarray([1.0, 0.5, 0.5], f),
        )
        sched = jax.tree_util.tree_map(lambda a: jnp.full((N,), a, f), c)
        _, logs = runner(p, x, sched, env, jax.random.PRNGKey(0))
        return {k: np.asarray(v) for k, v in logs.items()}

    return run


@pytest.mark.parametrize("scas", [0.0, 1.0], ids=["sas-only", "scas-on"])
@pytest.mark.parametrize("name", list(POINTS))
def test_a_disturbance_from_trim_dies_out(disturbed, name, scas):
    logs = disturbed(name, scas)
    assert not logs["diverged"].any()
    early, late = slice(0, int(15.0 / DT)), slice(N - int(10.0 / DT), N)
    for col in ("theta_deg", "phi_deg"):
        d = np.abs(logs[col] - logs[col][0])
        assert np.max(d[early]) > 0.1, col  # the disturbance was felt
        assert np.max(d[late]) < 0.75 * np.max(d[early]), col
        assert np.max(d) < 5.0, col
    # Body rates back near zero (deg/s).
    for col in ("p_deg_s", "q_deg_s", "r_deg_s"):
        assert np.max(np.abs(logs[col][late])) < 0.5, col
