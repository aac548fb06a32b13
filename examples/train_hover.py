"""Train a hover policy on XV15-Helo-v0 and compare it with the baselines.

    python examples/train_hover.py [--trainer jax|sb3] [--timesteps N] [--out DIR]

The same as ``xv15 train`` then ``xv15 evaluate``: with ``--trainer jax`` rejax's PPO runs on
the functional core, rollouts and updates in one jitted program (the ``jaxrl`` extra); with
``--trainer sb3`` stable-baselines3's PPO runs on the batched adapter (the ``rl`` extra), with
TensorBoard logs and checkpoints. The shipped policy (``xv15gym/data/policies/helo_ppo``) was
made with the command its record names; this trains one like it, in moderate turbulence with
the policy acting every 0.1 s (5 model steps per env step).
"""

from __future__ import annotations

import argparse

from xv15gym.cli import main as xv15


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trainer", choices=["jax", "sb3"], default="sb3")
    ap.add_argument("--timesteps", type=int, default=None, help="sb3 2,000,000; jax 6,000,000")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/train_hover")
    args = ap.parse_args(argv)
    common = ["--turbulence", "moderate", "--action-repeat", "5"]
    steps = args.timesteps or (2_000_000 if args.trainer == "sb3" else 6_000_000)
    code = xv15(
        ["train", "--env", "XV15-Helo-v0", "--trainer", args.trainer]
        + ["--timesteps", str(steps), "--seed", str(args.seed), "--out", args.out]
        + common
    )
    if code:
        return code
    return xv15(["evaluate", "--policy", f"{args.out}/policy", "--out", f"{args.out}/evaluate"])


if __name__ == "__main__":
    raise SystemExit(main())
