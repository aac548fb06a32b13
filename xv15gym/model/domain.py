"""The model's operating domain: the flight conditions it holds for, and their check.

Outside the domain the model still returns numbers, but not the XV-15's: the GTRS tables are held
constant beyond their axes, the ISA model is clipped, the mass data are one aircraft's. So the
Python API (``control_design.trim``) and the ``xv15`` command line check a condition here before
any solve or compile, and refuse it with a one-line :class:`ConditionError` that names the input,
its value with its unit and the range with its basis, e.g. ``flap 200 deg is outside the model's
0 to 75 deg (the GTRS tables' flap settings)``.

The ranges are data (``xv15gym/data/domain.toml``), except where the data they follow exist
already and are read instead of repeated: the flap range is the span of the loaded GTRS wing
tables' flap axis, the nacelle's upper limit the actuator's travel (xv15.toml [actuators]
``nacelle_max_deg``), the lowest altitude the ISA model's. A condition's altitude is above the
flat-earth origin, so its range is the pressure-altitude range less the origin's altitude.

Pure Python and numpy: the aircraft loader (which brings JAX) is imported only when a domain is
built, never at import.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from xv15gym.model import units as U

DOMAIN_FILE = Path(__file__).resolve().parent.parent / "data" / "domain.toml"

# The wing-pylon lift and drag table and the position of its flap axis (alpha, mast, flap): the
# table whose flap settings bound the domain (CR-166536 Tables 4-I..4-IV).
FLAP_TABLE, FLAP_AXIS = "t_wing", 2

# The fields of a trim condition the domain checks (``control_design.trim.TrimCondition``).
CONDITION_FIELDS = ("airspeed", "nacelle", "flap", "weight", "altitude", "gamma", "turn_rate")


class ConditionError(ValueError):
    """A flight condition outside the model's domain; the message is one line per input."""


def _schema() -> dict[str, dict[str, Any]]:
    """domain.toml's sections and keys with their SI factors (``str``: a text key)."""
    return {
        "flap": {"basis": str},
        "nacelle": {"basis": str, "min_deg": U.DEG},
        "airspeed": {"basis": str, "cas_min_kt": U.KT, "cas_max_kt": U.KT},
        "weight": {"basis": str, "min_lb": U.LBF, "max_lb": U.LBF},
        "altitude": {"basis": str, "max_ft": U.FT},
        "gamma": {"basis": str, "max_abs_deg": U.DEG},
        "turn_rate": {"basis": str, "max_abs_deg_s": U.DEG},
    }


def _fmt(x: float) -> str:
    """A number as a message shows it: six significant digits, thousands separated."""
    return f"{x:,.6g}"


@dataclass(frozen=True)
class Limit:
    """The range of one input, SI inside and shown in ``unit`` (``factor`` SI per unit).

    Attributes:
        name: the input as the Python API names it ("flap", "airspeed", ...).
        lo, hi: the range, SI, inclusive.
        unit: the unit the range is shown in ("deg", "kt", "lb", "ft", "deg/s").
        factor: SI per ``unit`` (``xv15gym.model.units``).
        basis: why the range is what it is, quoted in the message.
    """

    name: str
    lo: float
    hi: float
    unit: str
    factor: float
    basis: str

    def problem(self, value: float, label: str | None = None) -> str | None:
        """What is wrong with ``value`` (SI), in one line, or None when it lies in the range.

        ``label`` names the input instead of ``name`` with its unit (the CLI's option, e.g.
        ``--flap-deg``, whose unit is in its name).
        """
        v = float(value)
        shown = _fmt(v / self.factor)
        what = f"{label} {shown}" if label else f"{self.name} {shown} {self.unit}"
        if not math.isfinite(v):
            return f"{what} is not a finite number"
        # Rounding slack (1 ppm): a value converted to SI and back must not fall off a bound.
        slack = 1e-6 * max(abs(self.lo), abs(self.hi), self.factor)
        if self.lo - slack <= v <= self.hi + slack:
            return None
        lo, hi = _fmt(self.lo / self.factor), _fmt(self.hi / self.factor)
        return f"{what} is outside the model's {lo} to {hi} {self.unit} ({self.basis})"


@dataclass(frozen=True)
class Domain:
    """The model's operating domain: one :class:`Limit` per condition input (SI).

    ``altitude`` is the altitude above the flat-earth origin (a trim condition's), ``airspeed``
    calibrated airspeed, ``weight`` a force (N).
    """

    airspeed: Limit
    nacelle: Limit
    flap: Limit
    weight: Limit
    altitude: Limit
    gamma: Limit
    turn_rate: Limit

    def problems(self, labels: Mapping[str, str] | None = None, **values: float | None) -> list:
        """One line per input of ``values`` (SI, by limit name; None skipped) that is outside
        its limit; ``labels`` names inputs as the caller knows them (CLI options)."""
        labels = labels or {}
        out = []
        for name, v in values.items():
            if v is None:
                continue
            limit = getattr(self, name, None)
            if not isinstance(limit, Limit):
                raise TypeError(f"no limit named {name!r} in the model's domain")
            msg = limit.problem(v, labels.get(name))
            if msg:
                out.append(msg)
        # A flight-path angle needs a flight path: at zero airspeed the trim would ignore it.
        airspeed, gamma = values.get("airspeed"), values.get("gamma")
        if airspeed is not None and gamma and abs(airspeed) < 0.1 * U.KT:
            out.append(
                f"{labels.get('gamma', 'gamma')} {math.degrees(gamma):g} deg needs airspeed: "
                f"at {labels.get('airspeed', 'airspeed')} 0 the flight path has no direction "
                "(a vertical climb is not a trim condition of this model)"
            )
        return out

    def check(self, labels: Mapping[str, str] | None = None, **values: float | None) -> None:
        """Raise :class:`ConditionError` naming every input of ``values`` (SI) outside its
        limit, on one line; see :meth:`problems`."""
        bad = self.problems(labels, **values)
        if bad:
            raise ConditionError("; ".join(bad))

    def check_condition(self, cond: Any, labels: Mapping[str, str] | None = None) -> None:
        """Check a trim condition (``control_design.trim.TrimCondition`` or any object with its
        fields: airspeed, nacelle, flap, altitude, gamma, turn_rate, weight; weight None is the
        data file's gross weight, not checked)."""
        self.check(labels, **condition_values(cond))


def condition_values(cond: Any) -> dict[str, Any]:
    """The checked fields of a trim condition, by name."""
    return {name: getattr(cond, name) for name in CONDITION_FIELDS}


def table_axis_span(table: Any, axis: int) -> tuple[float, float]:
    """First and last grid point (SI) of axis ``axis`` of a loaded ``tables.Table``."""
    x0 = float(np.asarray(table.x0, dtype=np.float64)[axis])
    dx = 1.0 / float(np.asarray(table.inv_dx, dtype=np.float64)[axis])
    n = np.shape(table.values)[axis]
    return x0, x0 + (n - 1) * dx


def load_domain(params: Any = None, path: str | Path = DOMAIN_FILE) -> Domain:
    """The domain of an aircraft: ``params`` (a loaded ``Params``; default the bundled aircraft,
    loaded once) with the ranges of the domain file ``path``.

    Raises:
        DataError: naming the file and key when the domain file is missing, malformed, has an
            unknown or missing key, or a range that is empty.
    """
    if params is None and Path(path) == DOMAIN_FILE:
        return _bundled_domain()
    if params is None:
        params = _bundled_params()
    return _build(params, Path(path))


@functools.lru_cache(maxsize=1)
def _bundled_params() -> Any:
    from xv15gym.model.params import load_params

    return load_params()


@functools.lru_cache(maxsize=1)
def _bundled_domain() -> Domain:
    return _build(_bundled_params(), DOMAIN_FILE)


def _settle(value: Any, factor: float) -> float:
    """A loaded value (SI, possibly float32) rounded to 0.001 of its unit: a float32 table axis
    ends some 1e-6 deg off its printed 75 deg, which the range must show and hold exactly."""
    return round(float(value) / factor, 3) * factor


def _build(params: Any, path: Path) -> Domain:
    from xv15gym.model.atmosphere import H_MIN_M
    from xv15gym.model.params import DataError, load_toml

    d = load_toml(path, _schema(), "domain file")
    origin = _settle(params.origin_alt, U.FT)

    def limit(name: str, lo: float, hi: float, unit: str, factor: float, basis=None) -> Limit:
        if not lo < hi:
            raise DataError(f"{path}: [{name}] gives an empty range")
        return Limit(name, lo, hi, unit, factor, basis or d[name]["basis"])

    flap = table_axis_span(getattr(params, FLAP_TABLE), FLAP_AXIS)
    top = d["altitude"]["max_ft"]
    alt_basis = d["altitude"]["basis"]
    if origin != 0.0:
        alt_basis += (
            f"; pressure altitude {_fmt(H_MIN_M / U.FT)} to {_fmt(top / U.FT)} ft,"
            f" the origin at {_fmt(origin / U.FT)} ft"
        )
    air, wt = d["airspeed"], d["weight"]
    gamma, turn = d["gamma"]["max_abs_deg"], d["turn_rate"]["max_abs_deg_s"]
    return Domain(
        airspeed=limit("airspeed", air["cas_min_kt"], air["cas_max_kt"], "kt", U.KT),
        nacelle=limit(
            "nacelle", d["nacelle"]["min_deg"], _settle(params.nacelle_max, U.DEG), "deg", U.DEG
        ),
        flap=limit("flap", *(_settle(x, U.DEG) for x in flap), "deg", U.DEG),
        weight=limit("weight", wt["min_lb"], wt["max_lb"], "lb", U.LBF),
        altitude=limit("altitude", H_MIN_M - origin, top - origin, "ft", U.FT, alt_basis),
        gamma=limit("gamma", -gamma, gamma, "deg", U.DEG),
        turn_rate=limit("turn_rate", -turn, turn, "deg/s", U.DEG),
    )
