"""Step one XV-15 frame by frame from Python, the way an interactive shell does (a Gymnasium env,
a piloted loop): a hover from the trim library, then 10 s of 50 Hz frames with a lever pulse.

    python examples/step_frame_by_frame.py [--frames N]

What makes such a loop fast on a CPU (``xv15 bench`` measures it):
- JAX's runtime on one core (``xv15gym.runtime.one_core_runtime``), called before anything
  uses JAX: a step is many tiny kernels, and hand-offs between cores cost more
  than they do.
- The state stays on the device as one flat vector between calls: one buffer in and out per
  frame instead of one per ``State`` member.
- The frame returns only what the loop reads (here altitude, CAS, the divergence flag); XLA
  drops the rest of the step's outputs, and with them most of the model evaluation that
  ``StepInfo.outputs`` would cost in full.
The compiles run on the one core too (slower than with both: a process that mostly compiles
should keep JAX's default runtime).
"""

from __future__ import annotations

import argparse
import time

from xv15gym.runtime import one_core_runtime


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=500, help="50 Hz frames to fly (default 10 s)")
    args = ap.parse_args(argv)
    if args.frames < 1:
        ap.error("--frames must be at least 1")
    cpu = one_core_runtime()  # first, before JAX is used

    import jax
    import jax.numpy as jnp
    from jax.flatten_util import ravel_pytree

    from xv15gym.model import units as U
    from xv15gym.model.integrate import step
    from xv15gym.model.params import load_params
    from xv15gym.model.pytree import replace
    from xv15gym.model.trim_library import start
    from xv15gym.model.types import calm_environment

    # The sea-level hover of the shipped trim library (no solver), the ground 150 m below.
    p, x0, c0 = start("hover_n90_0kt_0ft_13000lb", load_params(dtype=jnp.float32))
    env = replace(calm_environment(), ground_altitude=jnp.float32(-150.0))
    flat0, unravel = ravel_pytree(x0)

    @jax.jit
    def frame(v, collective, key):
        new, info = step(p, unravel(v), replace(c0, collective=collective), env, key)
        out = info.outputs
        return ravel_pytree(new)[0], out.altitude, out.cas, info.diverged

    # Calm air: the key only feeds the turbulence, which is off. With turbulence, give every
    # frame its own key (e.g. jax.random.fold_in(key, frame) inside the jitted frame).
    key = jax.random.PRNGKey(0)
    # The two lever positions as device scalars, made once (a new array per frame is a transfer
    # to the device per frame, a sizeable share of a frame's cost).
    lever_trim = jnp.asarray(c0.collective, jnp.float32)
    lever_up = lever_trim + 0.05
    v = flat0
    t0 = time.perf_counter()
    jax.block_until_ready(frame(v, lever_trim, key))  # compile
    t_compile = time.perf_counter() - t0
    alt, cas, diverged = [], [], False
    t0 = time.perf_counter()
    for k in range(args.frames):
        # A thrust-lever pulse of +0.05 between 1 and 3 s, as a pilot or an agent would give.
        v, h, vc, div = frame(v, lever_up if 50 <= k < 150 else lever_trim, key)
        alt.append(h)
        cas.append(vc)
        if k % 50 == 49 and bool(div):  # the flag is checked once a second: no sync per frame
            diverged = True
            break
    jax.block_until_ready(v)
    wall = time.perf_counter() - t0
    diverged = diverged or bool(div)
    n = len(alt)
    alt_ft = [float(a) / U.FT for a in alt]
    res = {
        "runtime": "default" if cpu is None else f"one core (CPU {cpu})",
        "compile_s": round(t_compile, 2),
        "frames": n,
        "us_per_frame": round(1e6 * wall / n, 1),
        "realtime_factor": round(n * 0.02 / wall, 1),
        "altitude_start_ft": round(alt_ft[0], 1),
        "altitude_end_ft": round(alt_ft[-1], 1),
        "cas_end_kt": round(float(cas[-1]) / U.KT, 2),
        "diverged": diverged,
    }
    for k, val in res.items():
        print(f"{k}: {val}")
    return res


if __name__ == "__main__":
    main()
