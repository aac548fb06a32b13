"""Named signal layouts: every vector that crosses a module boundary, defined once.

A :class:`Layout` lists a vector's components (name, unit, description and, where they mean
something, bounds), as python-control's named signals and gymnax's ``EnvState`` do, so that code
reads a component by its name (``SENSORS.index["cas"]`` or ``SENSORS.unpack(v).cas``) instead of
by a literal position. The sensor vector is defined here; the trim unknowns and conditions sit
beside their builder (``initial``), the environments' observations and actions beside their
tasks (``xv15gym.envs.tasks``).
"""

from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Signal:
    """One component of a vector: name, SI unit, meaning, (optional) bounds and scale.

    A scaled vector (an observation) holds value / ``scale``; its bounds are then on the scaled
    value. Unscaled vectors leave ``scale`` at 1 and give the bounds in ``unit``."""

    name: str
    unit: str
    description: str
    low: float = -math.inf
    high: float = math.inf
    scale: float = 1.0


class Layout:
    """An ordered set of scalar signals: the layout of one vector.

    Attributes:
        name: what the vector is (for messages).
        signals: the components, in order.
        names: their names.
        index: name -> position.
        size: number of components.
    """

    def __init__(self, name: str, signals: Sequence[Signal]):
        names = tuple(s.name for s in signals)
        if len(set(names)) != len(names):
            raise ValueError(f"layout {name!r}: duplicate signal names in {names}")
        self.name = name
        self.signals = tuple(signals)
        self.names = names
        self.index = {n: i for i, n in enumerate(names)}
        self.size = len(names)
        type_name = "".join(ch for ch in name.title() if ch.isalnum()) or "Layout"
        self._tuple = namedtuple(f"{type_name}View", names)  # noqa: PYI024

    def __len__(self) -> int:
        return self.size

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, {list(self.names)})"

    def require(self, names: Sequence[str]) -> None:
        """Raise unless the layout's names are exactly ``names`` in that order (a code that
        builds the vector component by component checks its order against the layout)."""
        if tuple(names) != self.names:
            raise AssertionError(f"layout {self.name!r} is {self.names}, code builds {names}")

    def slice(self, first: str, last: str) -> slice:
        """The positions from ``first`` to ``last`` inclusive."""
        return slice(self.index[first], self.index[last] + 1)

    def unpack(self, vec):
        """The components of ``vec`` (..., size) by name (a namedtuple of (...) arrays)."""
        if vec.shape[-1] != self.size:
            raise ValueError(
                f"{self.name}: vector of length {vec.shape[-1]}, layout has {self.size}"
            )
        return self._tuple(*(vec[..., i] for i in range(self.size)))

    def low(self, dtype=np.float32) -> np.ndarray:
        return np.array([s.low for s in self.signals], dtype=dtype)

    def high(self, dtype=np.float32) -> np.ndarray:
        return np.array([s.high for s in self.signals], dtype=dtype)

    def scales(self, dtype=np.float32) -> np.ndarray:
        return np.array([s.scale for s in self.signals], dtype=dtype)

    def table(self) -> str:
        """The layout as a Markdown table (index, name, unit, scale, range, meaning)."""
        rows = [
            "| index | name | unit | scale | range | meaning |",
            "|---|---|---|---|---|---|",
        ]
        for i, s in enumerate(self.signals):
            rng = "" if math.isinf(s.low) and math.isinf(s.high) else f"{s.low:g} .. {s.high:g}"
            rows.append(f"| {i} | `{s.name}` | {s.unit} | {s.scale:g} | {rng} | {s.description} |")
        return "\n".join(rows)


# The sensor vector ``State.sensors``: first-order lags of the measured quantities
# (``aircraft.derivatives``, time constants in ``xv15.toml [sensors]``), read by the FCC, the
# scripted pilot and the environments.
SENSORS = Layout(
    "sensors",
    [
        Signal("phi", "rad", "roll attitude"),
        Signal("theta", "rad", "pitch attitude"),
        Signal("psi", "rad", "heading"),
        Signal("p", "rad/s", "roll rate"),
        Signal("q", "rad/s", "pitch rate"),
        Signal("r", "rad/s", "yaw rate"),
        Signal("ax", "m/s^2", "specific force, body x"),
        Signal("ay", "m/s^2", "specific force, body y (lateral acceleration)"),
        Signal("az", "m/s^2", "specific force, body z (-g x normal load factor)"),
        Signal("cas", "m/s", "calibrated airspeed"),
        Signal("altitude", "m", "altitude above the NED origin"),
    ],
)
