"""Trim the XV-15 at 80 kt in helicopter mode, fly a longitudinal-stick doublet, print the response.

    python examples/trim_and_fly.py

Shows the functional core: trim (CasADi on the JAX model, float64 within the trimmer's own scope)
-> cast the state to float32 -> ``xv15gym.simulate.fly`` runs the whole schedule in one jitted
``lax.scan``. (To start from a trim without a solver, take it from the shipped trim library:
``xv15gym.start(name, params)``; this example shows the trim itself.)
"""

import math

import jax
import jax.numpy as jnp
import numpy as np

from control_design.trim import TrimCondition, Trimmer, sim_state, summary
from xv15gym.model import units as U
from xv15gym.model.params import load_params
from xv15gym.model.pytree import replace
from xv15gym.model.types import calm_environment
from xv15gym.simulate import fly


def main() -> None:
    tr = Trimmer()
    r = tr.trim(
        TrimCondition(
            airspeed=80 * U.KT, nacelle=math.radians(90), flap=math.radians(40), altitude=300.0
        )
    )
    s = summary(tr.params, r)
    print(
        f"trim: pitch {s['pitch_deg']:.2f} deg, stick {s['long_stick_in']:.2f} in, "
        f"power {s['power_shp']:.0f} shp"
    )
    p = load_params()
    x0, c0 = sim_state(r, params=tr.params)
    n = 500  # 10 s
    t = np.arange(n) * 0.02
    doublet = np.where((t > 1.0) & (t <= 2.0), 0.05, 0.0) - np.where(
        (t > 2.0) & (t <= 3.0), 0.05, 0.0
    )
    sched = jax.tree_util.tree_map(lambda a: jnp.full((n,), a, jnp.float32), c0)
    sched = replace(sched, long_stick=sched.long_stick + jnp.asarray(doublet, jnp.float32))
    _, logs = jax.jit(fly)(p, x0, sched, calm_environment(), jax.random.PRNGKey(0))
    for k in (50, 100, 150, 200, 300, 499):
        print(
            f"t={float(logs['time_s'][k]):5.2f} s  theta {float(logs['theta_deg'][k]):6.2f} deg  "
            f"q {float(logs['q_deg_s'][k]):6.2f} deg/s  CAS {float(logs['cas_kt'][k]):5.1f} kt  "
            f"alt {float(logs['altitude_ft'][k]):6.0f} ft"
        )


if __name__ == "__main__":
    main()
