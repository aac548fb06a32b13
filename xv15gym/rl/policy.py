"""Trained policies as plain weights evaluated in JAX: no PyTorch or Flax needed to fly them.

A policy is a multilayer perceptron from the (optionally normalised) observation to the mean
action, clipped to the action space: the deterministic policy of a PPO actor. It is stored as
two files, ``<name>.npz`` (the weights, float32) and ``<name>.json`` (what it flies and how it
was made: the env id and keywords, activation, observation normalisation, the training command,
seed and budget, its evaluation, and the SHA-256 of the weights). Both trainers export to it
(``train_jax`` from rejax's actor, ``train_sb3`` from stable-baselines3's).
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from xv15gym.model.params import DATA_DIR, DataError

POLICY_DIR = DATA_DIR / "policies"
SHIPPED = POLICY_DIR / "helo_ppo"
FORMAT = "xv15gym mlp policy 1"

_ACTIVATIONS = {
    "tanh": jnp.tanh,
    "relu": jax.nn.relu,
    "swish": jax.nn.swish,
    "silu": jax.nn.silu,
}


@dataclass(frozen=True)
class MLPPolicy:
    """A deterministic MLP policy.

    Attributes:
        weights: [(W (n_in, n_out), b (n_out,)), ...]; the last layer gives the action mean.
        activation: name of the hidden layers' activation (:data:`_ACTIVATIONS`).
        obs_mean, obs_std: observation normalisation ((obs - mean) / std), or None.
        action_low, action_high: the action space's bounds.
        env_id: the environment it flies; env_kwargs: its keywords.
        meta: the rest of the record (training command, seed, budget, results).
    """

    weights: tuple
    activation: str
    obs_mean: np.ndarray | None
    obs_std: np.ndarray | None
    action_low: np.ndarray
    action_high: np.ndarray
    env_id: str
    env_kwargs: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.activation not in _ACTIVATIONS:
            raise ValueError(f"unknown activation {self.activation!r}; known {list(_ACTIVATIONS)}")

    def act(self, obs: jax.Array) -> jax.Array:
        """The action for ``obs`` (..., n_obs): pure JAX, jit- and vmap-able."""
        x = jnp.asarray(obs, jnp.float32)
        if self.obs_mean is not None:
            x = (x - jnp.asarray(self.obs_mean)) / jnp.asarray(self.obs_std)
        act = _ACTIVATIONS[self.activation]
        for i, (w, b) in enumerate(self.weights):
            x = x @ jnp.asarray(w) + jnp.asarray(b)
            if i < len(self.weights) - 1:
                x = act(x)
        return jnp.clip(x, jnp.asarray(self.action_low), jnp.asarray(self.action_high))

    # -- files --------------------------------------------------------------------------------
    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<path>.npz`` and ``<path>.json``; returns both paths."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {}
        for i, (w, b) in enumerate(self.weights):
            arrays[f"w{i}"] = np.asarray(w, np.float32)
            arrays[f"b{i}"] = np.asarray(b, np.float32)
        if self.obs_mean is not None:
            arrays["obs_mean"] = np.asarray(self.obs_mean, np.float32)
            arrays["obs_std"] = np.asarray(self.obs_std, np.float32)
        arrays["action_low"] = np.asarray(self.action_low, np.float32)
        arrays["action_high"] = np.asarray(self.action_high, np.float32)
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        data = buf.getvalue()
        npz, js = path.with_suffix(".npz"), path.with_suffix(".json")
        npz.write_bytes(data)
        record = {
            "format": FORMAT,
            "env_id": self.env_id,
            "env_kwargs": self.env_kwargs,
            "activation": self.activation,
            "layers": [list(np.shape(w)) for w, _ in self.weights],
            "weights_sha256": hashlib.sha256(data).hexdigest(),
            **self.meta,
        }
        js.write_text(json.dumps(record, indent=1, allow_nan=False) + "\n", encoding="utf-8")
        return npz, js

    @classmethod
    def load(cls, path: str | Path) -> MLPPolicy:
        """Read ``<path>.npz`` and ``<path>.json`` (``path`` with or without a suffix).

        Raises:
            DataError: naming the file when missing, malformed or not matching its record.
        """
        path = Path(path)
        if path.suffix in (".npz", ".json"):
            path = path.with_suffix("")
        npz, js = path.with_suffix(".npz"), path.with_suffix(".json")
        for f in (npz, js):
            if not f.is_file():
                raise DataError(f"{f}: policy file not found")
        try:
            rec = json.loads(js.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(f"{js}: malformed policy record ({exc})") from exc
        if not isinstance(rec, dict) or rec.get("format") != FORMAT:
            raise DataError(f"{js}: not a policy record of format {FORMAT!r}")
        data = npz.read_bytes()
        if hashlib.sha256(data).hexdigest() != rec.get("weights_sha256"):
            raise DataError(f"{npz}: the weights do not match their record {js}")
        with np.load(io.BytesIO(data)) as z:
            n = len(rec["layers"])
            weights = tuple((z[f"w{i}"], z[f"b{i}"]) for i in range(n))
            norm = "obs_mean" in z.files
            mean = z["obs_mean"] if norm else None
            std = z["obs_std"] if norm else None
            low, high = z["action_low"], z["action_high"]
        meta = {k: v for k, v in rec.items() if k not in _RECORD_KEYS}
        return cls(
            weights=weights,
            activation=rec["activation"],
            obs_mean=mean,
            obs_std=std,
            action_low=low,
            action_high=high,
            env_id=rec["env_id"],
            env_kwargs=dict(rec.get("env_kwargs", {})),
            meta=meta,
        )


_RECORD_KEYS = {"format", "env_id", "env_kwargs", "activation", "layers", "weights_sha256"}


def load_shipped() -> MLPPolicy:
    """The hover policy shipped with the package (``xv15gym/data/policies/helo_ppo``)."""
    return MLPPolicy.load(SHIPPED)


def record_text(meta: dict[str, Any]) -> str:
    """A policy record's training fields as one line (for listings)."""
    keys = ("trainer", "total_timesteps", "seed", "wall_s")
    return ", ".join(f"{k}={meta[k]}" for k in keys if k in meta)
