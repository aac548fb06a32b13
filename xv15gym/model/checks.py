"""Input validation for the shells: clear errors before bad values reach the jitted core.

The core itself never raises (it runs under ``jit``); it flags divergence instead
(``integrate.divergence_reason``). Shells call these on host values before stepping.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np

from xv15gym.model.params import Params, load_params
from xv15gym.model.types import Controls, State

# Normalised controls; the nacelle and flap ranges come from the aircraft data.
_CONTROL_RANGES = {
    "long_stick": (-1.0, 1.0),
    "lat_stick": (-1.0, 1.0),
    "pedal": (-1.0, 1.0),
    "collective": (0.0, 1.0),
    "gear": (0.0, 1.0),
    "brake": (0.0, 1.0),
    "sas": (0.0, 1.0),
    "scas": (0.0, 1.0),
    "nacelle_switch": (-1.0, 1.0),
}


@functools.lru_cache(maxsize=1)
def _bundled_params() -> Params:
    return load_params()


def _ranges(params: Params | None) -> dict:
    p = _bundled_params() if params is None else params
    return _CONTROL_RANGES | {
        "nacelle": (0.0, float(p.nacelle_max)),
        "flap": (float(p.flap_settings[0]), float(p.flap_settings[-1])),
    }


def validate_controls(
    c: Controls, batch_shape: tuple[int, ...] = (), params: Params | None = None
) -> None:
    """Raise ValueError naming the control that has the wrong shape, is not finite or is out of
    its range: normalised sticks -1..1, thrust lever 0..1, and the aircraft's nacelle travel and
    flap settings (``params``, default the bundled aircraft: nacelle 0..95 deg, flap 0..75 deg)."""
    ranges = _ranges(params)
    for f in dataclasses.fields(Controls):
        v = np.asarray(getattr(c, f.name))
        if v.shape != batch_shape:
            raise ValueError(f"control {f.name!r} has shape {v.shape}, expected {batch_shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"control {f.name!r} is not finite: {v}")
        lo, hi = ranges[f.name]
        if np.any(v < lo - 1e-6) or np.any(v > hi + 1e-6):
            raise ValueError(f"control {f.name!r} = {v} is outside [{lo:g}, {hi:g}]")


def validate_state(x: State) -> None:
    """Raise ValueError naming the first non-finite state member."""
    for f in dataclasses.fields(State):
        for v in jax.tree_util.tree_leaves(getattr(x, f.name)):
            if not np.all(np.isfinite(np.asarray(v))):
                raise ValueError(f"state member {f.name!r} is not finite")
