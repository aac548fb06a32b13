"""Evaluate a hover policy against zero input, random actions and the classical pilot.

    python examples/evaluate.py [--policy PATH|shipped] [--episodes 100] [--out DIR]

The same as ``xv15 evaluate``: every episode flies the policy's environment (its keywords are in
the policy's record) to the time limit, all episodes in one jitted program, the same seeds for
every policy; a table (Markdown and JSON) and a figure are written to ``--out``. Needs neither
PyTorch nor a trainer: the policy's weights fly in JAX.
"""

from __future__ import annotations

import argparse

from xv15gym.cli import main as xv15


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="shipped")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/evaluate")
    args = ap.parse_args(argv)
    return xv15(
        ["evaluate", "--policy", args.policy, "--episodes", str(args.episodes)]
        + ["--seed", str(args.seed), "--out", args.out]
    )


if __name__ == "__main__":
    raise SystemExit(main())
