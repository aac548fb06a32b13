#!/usr/bin/env bash
# Install xv15gym with every extra its test suite uses into the active Python environment:
# the README's second command and CI (.ci/run) both run this file.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install -q --upgrade pip
# The rl extra (stable-baselines3) needs PyTorch. Pin the CPU build first: on the project's
# build machines it is already on disk, and an unpinned torch would pull a multi-GB CUDA build.
# Elsewhere, install the PyTorch build for your platform from pytorch.org instead.
python -m pip install -q torch==2.13.0
python -m pip install -q -e ".[sim,design,bench,render,rl,dev]"
# JAX-native training: rejax and gymnax without gymnax's Gymnasium<1.4 pin (they run with 1.4),
# then what they need besides.
python -m pip install -q --no-deps "rejax>=0.1.3" "gymnax>=1.1"
python -m pip install -q flax optax distrax chex seaborn pyyaml
