"""The environments' parameters from constructor keywords, each checked and named when wrong.

``make_env("XV15-Helo-v0", wind_kt=10, turbulence="light")`` returns the functional core
(``core.XV15FunctionalEnv``) with its default ``EnvParams``; the Gymnasium shells take the same
keywords. Nothing here trims: the episodes start from the shipped trim library.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from xv15gym.envs.core import EnvParams, StartSet, XV15FunctionalEnv
from xv15gym.envs.envelope import limits_from_envelope
from xv15gym.envs.tasks import (
    TASKS,
    AirplaneParams,
    AxisAuthority,
    ConversionParams,
    FreeParams,
    HoverParams,
    Task,
)
from xv15gym.model import units as U
from xv15gym.model.initial import Perturbation
from xv15gym.model.integrate import SimConfig
from xv15gym.model.params import DATA_DIR, Params, load_toml
from xv15gym.model.pytree import replace
from xv15gym.model.trim_library import TrimEntry, load_trim_library

TURBULENCE_FILE = DATA_DIR / "turbulence.toml"
ENV_IDS = tuple(TASKS)
F32 = jnp.float32

# Keywords every task takes, with their defaults (None: the task's own).
COMMON_KWARGS: dict[str, Any] = {
    "scas": True,
    "wind_kt": 0.0,
    "turbulence": "none",
    "episode_s": None,
    "action_repeat": 1,
    "perturbation": 1.0,
    "mass_offset_lb": 0.0,
    "cg_offset_in": (0.0, 0.0, 0.0),
    "height_agl_ft": None,
    "engine_failure": None,
    "engine_failure_s": 0.0,
}
# ``engine_failure``: which engine fails (None: neither), as Environment.engine_failed.
ENGINE_FAILURES = {None: (0.0, 0.0), "left": (1.0, 0.0), "right": (0.0, 1.0)}
TASK_KWARGS: dict[str, dict[str, Any]] = {
    "XV15-Helo-v0": {"weight_lb": 13000.0, "altitude_ft": 0.0},
    "XV15-Conversion-v0": {"start_kt": (60.0, 90.0)},
    "XV15-Airplane-v0": {"altitude_ft": None, "start_kt": None},
}
DEFAULT_HEIGHT_AGL_FT = {"XV15-Helo-v0": 100.0, "XV15-Conversion-v0": 1500.0}
DEFAULT_HEIGHT_AGL_FT["XV15-Airplane-v0"] = 1500.0
DEFAULT_HEIGHT_AGL_FT["XV15-Free-v0"] = None  # each start's own (FREE_STARTS)

# XV15-Free-v0's named starts: the trim library entry, whether it is flown from rest on the
# ground, and the height of the ground below it, ft (None: on the ground). Any other entry
# of the trim library is a start too, flown in the air (hover entries 100 ft, others 1,500
# ft above the ground, or ``height_agl_ft``).
FREE_STARTS: dict[str, tuple[str, bool, float | None]] = {
    "ground": ("hover_n90_0kt_0ft_13000lb", True, None),
    "hover": ("hover_n90_0kt_0ft_13000lb", False, 100.0),
    "conversion": ("corridor_n60_120kt_1500ft_13000lb", False, 1500.0),
    "cruise": ("airplane_n0_200kt_1500ft_13000lb", False, 1500.0),
}
TASK_KWARGS["XV15-Free-v0"] = {
    "starts": tuple(FREE_STARTS),
    "frame_hz": 60.0,
    "perturbation": 0.0,
}


@functools.lru_cache(maxsize=1)
def aircraft() -> Params:
    """The bundled aircraft in float32 with its FCC (loaded once per process)."""
    from xv15gym.model.fcc import load_fcc
    from xv15gym.model.params import load_params

    return replace(load_params(dtype=F32), fcc=load_fcc(dtype=F32))


@functools.lru_cache(maxsize=1)
def _library():
    return load_trim_library()


@functools.lru_cache(maxsize=1)
def _envelope():
    from xv15gym.demo import load_envelope

    return load_envelope()


@functools.lru_cache(maxsize=1)
def turbulence_levels() -> dict[str, float]:
    """Named Dryden intensities (W20, m/s) from ``turbulence.toml``."""
    d = load_toml(
        TURBULENCE_FILE,
        {"dryden_w20": {"light_kt": U.KT, "moderate_kt": U.KT, "severe_kt": U.KT}},
        "turbulence levels",
    )["dryden_w20"]
    return {"none": 0.0, **{k.removesuffix("_kt"): v for k, v in d.items()}}


def _number(name: str, v: Any, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {v!r}")
    v = float(v)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name} must be a finite number in [{lo:g}, {hi:g}], got {v!r}")
    return v


def _numbers(name: str, v: Any, lo: float, hi: float) -> list[float]:
    vals = list(v) if isinstance(v, list | tuple) else [v]
    if not vals:
        raise ValueError(f"{name} must not be empty")
    return [_number(name, a, lo, hi) for a in vals]


def _near(v: float, values: list[float]) -> bool:
    return any(abs(v - w) < 1e-6 for w in values)


def _among(name: str, values: list[float], have: list[float]) -> list[float]:
    missing = [v for v in values if not _near(v, have)]
    if missing:
        raise ValueError(
            f"{name}={missing[0]:g}: the trim library has starts at {sorted(set(have))} only "
            "(control_design/data/trim_library.toml; regenerate with `xv15 trim --library`)"
        )
    return values


def _free_starts(kw: dict) -> list[tuple[str, TrimEntry, bool, float]]:
    """XV15-Free-v0's starts: (name, entry, on the ground, ground height below, m)."""
    lib = _library()
    names = kw["starts"]
    if isinstance(names, str):
        names = [names]
    if (
        not isinstance(names, list | tuple)
        or not names
        or not all(isinstance(n, str) for n in names)
    ):
        raise ValueError(f"starts must be a start name or a list of them, got {names!r}")
    entries = {e.name: e for e in lib.entries}
    out = []
    for n in names:
        if n in FREE_STARTS:
            entry, ground, h = FREE_STARTS[n]
        elif n in entries:
            entry, ground = n, False
            h = 100.0 if entries[n].condition["airspeed_kt"] == 0.0 else 1500.0
        else:
            raise ValueError(
                f"start {n!r} is neither one of {list(FREE_STARTS)} nor a trim library entry "
                "(control_design/data/trim_library.toml)"
            )
        if not ground and kw["height_agl_ft"] is not None:
            h = _number("height_agl_ft", kw["height_agl_ft"], 20.0, 50000.0)
        out.append((n, entries[entry], ground, 0.0 if h is None else h * U.FT))
    return out


def start_names(env_id: str, kw: dict) -> list[str]:
    """The names of the starts of ``env_id`` (``reset(options={"start": name})``)."""
    if env_id == "XV15-Free-v0":
        return [n for n, *_ in _free_starts(kw)]
    return [e.name for e in _starts(env_id, kw)]


def _starts(env_id: str, kw: dict) -> list[TrimEntry]:
    lib = _library()
    if env_id == "XV15-Free-v0":
        return [e for _, e, _, _ in _free_starts(kw)]
    if env_id == "XV15-Helo-v0":
        hover = lib.select("hover")
        weights = _among(
            "weight_lb",
            _numbers("weight_lb", kw["weight_lb"], 0.0, 1e5),
            [e.condition["weight_lb"] for e in hover],
        )
        alts = _among(
            "altitude_ft",
            _numbers("altitude_ft", kw["altitude_ft"], -1e3, 1e5),
            [e.condition["altitude_ft"] for e in hover],
        )
        return [
            e
            for e in hover
            if _near(e.condition["weight_lb"], weights) and _near(e.condition["altitude_ft"], alts)
        ]
    if env_id == "XV15-Conversion-v0":
        lo, hi = _pair("start_kt", kw["start_kt"])
        line = lib.select("corridor", nacelle_deg=90.0)
        found = [e for e in line if lo <= e.condition["airspeed_kt"] <= hi]
        if not found:
            have = [e.condition["airspeed_kt"] for e in line]
            raise ValueError(f"start_kt={kw['start_kt']}: no helicopter-mode start in it {have}")
        return found
    entries = lib.select("airplane")
    if kw["altitude_ft"] is not None:
        alts = _among(
            "altitude_ft",
            _numbers("altitude_ft", kw["altitude_ft"], -1e3, 1e5),
            [e.condition["altitude_ft"] for e in entries],
        )
        entries = [
            e for e in entries if any(abs(e.condition["altitude_ft"] - a) < 1e-6 for a in alts)
        ]
    if kw["start_kt"] is not None:
        kts = _among(
            "start_kt",
            _numbers("start_kt", kw["start_kt"], 0.0, 400.0),
            [e.condition["airspeed_kt"] for e in entries],
        )
        entries = [
            e for e in entries if any(abs(e.condition["airspeed_kt"] - k) < 1e-6 for k in kts)
        ]
    return entries


def _pair(name: str, v: Any) -> tuple[float, float]:
    vals = _numbers(name, v, 0.0, 400.0)
    if len(vals) != 2 or vals[0] > vals[1]:
        raise ValueError(f"{name} must be a pair (low, high) with low <= high, got {v!r}")
    return vals[0], vals[1]


def _task_params(task: Task, kw: dict | None = None):
    """The task's parameters (``kw``: the checked keywords; None: the defaults)."""
    f = lambda v: jnp.asarray(np.asarray(v, dtype=np.float64), F32)  # noqa: E731
    if task.env_id == "XV15-Free-v0":
        starts = _free_starts(check_kwargs(task.env_id, {}) if kw is None else kw)
        return FreeParams(
            on_ground=f([1.0 if g else 0.0 for _, _, g, _ in starts]),
            height_agl=f([h for *_, h in starts]),
        )
    if task.env_id == "XV15-Helo-v0":
        return HoverParams(
            authority=AxisAuthority(sticks=f([0.5, 0.5, 0.5]), lever=f(0.25)),
            departure_distance=f(50.0),
            departure_heading=f(math.radians(90.0)),
            position_scale=f(5.0),
            velocity_scale=f(2.0),
            heading_scale=f(math.radians(10.0)),
            rate_scale=f(math.radians(10.0)),
            action_rate_weight=f(0.05),
        )
    if task.env_id == "XV15-Conversion-v0":
        return ConversionParams(
            authority=AxisAuthority(sticks=f([0.5, 0.5, 0.5]), lever=f(0.3)),
            departure_altitude=f(150.0),
            departure_heading=f(math.radians(45.0)),
            success_cas=f(140.0 * U.KT),
            success_hold=f(5.0),
            altitude_scale=f(15.0),
            heading_scale=f(math.radians(5.0)),
            progress_weight=f(5.0),
            action_rate_weight=f(0.05),
            flap_schedule=f(np.radians([40.0, 20.0, 0.0])),
        )
    return AirplaneParams(
        authority=AxisAuthority(sticks=f([0.5, 1.0, 0.5]), lever=f(0.3)),
        altitude_change=f(150.0),
        heading_change=f(math.radians(90.0)),
        cas_range=f(np.asarray([160.0, 220.0]) * U.KT),
        departure_altitude=f(300.0),
        altitude_scale=f(30.0),
        heading_scale=f(math.radians(8.0)),
        cas_scale=f(5.0 * U.KT),
        action_rate_weight=f(0.05),
    )


def _perturbation(task: Task, factor: float) -> Perturbation:
    f = lambda v: jnp.asarray(np.asarray(v, dtype=np.float64) * factor, F32)  # noqa: E731
    if task.env_id in ("XV15-Helo-v0", "XV15-Free-v0"):
        return Perturbation(
            position=f([2.0, 2.0, 1.0]),
            velocity=f([0.5, 0.5, 0.3]),
            attitude=f(np.radians([2.0, 2.0, 5.0])),
            rates=f(np.radians([1.0, 1.0, 1.0])),
        )
    return Perturbation(
        position=f([0.0, 0.0, 0.0]),
        velocity=f([0.5, 0.3, 0.3]),
        attitude=f(np.radians([1.0, 1.0, 2.0])),
        rates=f(np.radians([0.5, 0.5, 0.5])),
    )


def check_kwargs(env_id: str, kwargs: dict) -> dict:
    """The keywords of ``env_id`` with their defaults filled in.

    Raises:
        ValueError: naming an unknown env id.
        TypeError: naming an unknown keyword (with the known ones).
    """
    if env_id not in TASKS:
        raise ValueError(f"unknown XV-15 environment {env_id!r}; known: {list(ENV_IDS)}")
    known = {**COMMON_KWARGS, **TASK_KWARGS[env_id]}
    bad = sorted(set(kwargs) - set(known))
    if bad:
        raise TypeError(f"{env_id}: unknown keyword argument(s) {bad}; known: {sorted(known)}")
    return {**known, **kwargs}


def make_params(env_id: str, **kwargs: Any) -> EnvParams:
    """The ``EnvParams`` of ``env_id`` for the given keywords (the manual lists them).

    Raises:
        TypeError: an unknown keyword (named). ValueError: a bad value (named, with its range).
    """
    kw = check_kwargs(env_id, kwargs)
    task = TASKS[env_id]
    if not isinstance(kw["scas"], bool | np.bool_):
        raise ValueError(f"scas must be True or False, got {kw['scas']!r}")
    wind = _number("wind_kt", kw["wind_kt"], 0.0, 60.0) * U.KT
    turb = kw["turbulence"]
    levels = turbulence_levels()
    if isinstance(turb, str):
        if turb not in levels:
            raise ValueError(f"turbulence must be one of {list(levels)} or W20 in kt, got {turb!r}")
        w20 = levels[turb]
    else:
        w20 = _number("turbulence", turb, 0.0, 90.0) * U.KT
    episode = task.episode_s if kw["episode_s"] is None else kw["episode_s"]
    episode = _number("episode_s", episode, 0.02, 86400.0)
    rep = kw["action_repeat"]
    if isinstance(rep, bool) or not isinstance(rep, int | np.integer) or not 1 <= rep <= 100:
        raise ValueError(f"action_repeat must be an integer in [1, 100], got {rep!r}")
    pert = _number("perturbation", kw["perturbation"], 0.0, 10.0)
    dm = _number("mass_offset_lb", kw["mass_offset_lb"], -3000.0, 3000.0) * U.LBF / U.G0
    cg = kw["cg_offset_in"]
    if not (isinstance(cg, list | tuple | np.ndarray) and len(cg) == 3):
        raise ValueError(f"cg_offset_in must be 3 numbers (x fwd, y right, z down), got {cg!r}")
    cg = [_number("cg_offset_in", v, -20.0, 20.0) * U.IN for v in cg]
    h = DEFAULT_HEIGHT_AGL_FT[env_id] if kw["height_agl_ft"] is None else kw["height_agl_ft"]
    h = 0.0 if h is None else _number("height_agl_ft", h, 20.0, 50000.0) * U.FT
    sim = SimConfig()
    if "frame_hz" in kw:
        sim = SimConfig(dt=1.0 / _number("frame_hz", kw["frame_hz"], 20.0, 200.0))
    if kw["engine_failure"] not in ENGINE_FAILURES:
        raise ValueError(
            f"engine_failure must be one of {list(ENGINE_FAILURES)}, got {kw['engine_failure']!r}"
        )
    failed = ENGINE_FAILURES[kw["engine_failure"]]
    t_fail = _number("engine_failure_s", kw["engine_failure_s"], 0.0, 86400.0)
    starts = _starts(env_id, kw)
    z, pv, acc = _library().arrays(starts)
    steps = max(1, int(round(episode / (rep * sim.dt))))
    ac = aircraft()
    return EnvParams(
        aircraft=ac,
        starts=StartSet(
            z=jnp.asarray(z, F32), pv=jnp.asarray(pv, F32), accel=jnp.asarray(acc, F32)
        ),
        scas=jnp.asarray(1.0 if kw["scas"] else 0.0, F32),
        wind_speed=jnp.asarray(wind, F32),
        turbulence_w20=jnp.asarray(w20, F32),
        mass_offset=jnp.asarray(dm, F32),
        cg_offset=jnp.asarray(cg, F32),
        perturbation=_perturbation(task, pert),
        height_agl=jnp.asarray(h, F32),
        engine_failed=jnp.asarray(failed, F32),
        engine_failure_time=jnp.asarray(t_fail, F32),
        limits=limits_from_envelope(_envelope(), ac.t_wing, F32),
        task=_task_params(task, kw),
        max_steps_in_episode=jnp.asarray(steps, jnp.int32),
        action_repeat=rep,
        sim=sim,
    )


def make_env(env_id: str, **kwargs: Any) -> XV15FunctionalEnv:
    """The functional core of ``env_id`` with its default params from ``kwargs``."""
    params = make_params(env_id, **kwargs)
    return XV15FunctionalEnv(TASKS[env_id], params)
