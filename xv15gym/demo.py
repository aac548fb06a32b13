"""The demo flight (``xv15 demo``): vertical take-off, hover, conversion through the nacelle
detents, airplane-mode cruise, a turn back, reconversion and a landing near the start, flown by
a scripted pilot through the same controls a human uses (sticks, pedals, thrust lever, nacelle
switch, flap lever, SCAS switch), with the FCC in the loop.

The pilot model is pure JAX and runs inside the same ``lax.scan`` as the aircraft, so the whole
flight is one jitted call. It is a mission program (phases with entry conditions) over classical
pilot loops:

- guidance: altitude, speed and heading targets per phase; on the way home the speed target
  follows the distance to the start (constant-deceleration profile) and the heading points home;
- helicopter technique (nacelle 60 deg and up): thrust lever on climb rate, pitch attitude on
  speed; airplane technique (nacelle 0): pitch attitude on climb rate, thrust lever on speed;
  blended by the nacelle angle in between, with one shared integrator per control so the blend
  is bumpless;
- lateral: coordinated turns (bank from the commanded turn rate) at speed; heading by pedals and
  lateral velocity by bank near hover;
- inner loops: with the SCAS on the pilot moves the stick in proportion to the attitude error
  (the SCAS holds attitude); with the SAS only the pilot closes the attitude loop himself with
  rate damping (more and larger corrections, which the flight reports);
- nacelle switch pressed at corridor speeds (``envelope.toml``): forward when the airspeed
  reaches the next detent's minimum, back when it falls below the next detent's maximum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from xv15gym.model import units as U
from xv15gym.model.fcc import FCCParams, fcc_initial
from xv15gym.model.frames import dcm_ned_from_body
from xv15gym.model.initial import on_ground
from xv15gym.model.integrate import SimConfig, step
from xv15gym.model.params import DATA_DIR, Params, load_toml
from xv15gym.model.pytree import pytree_dataclass, replace
from xv15gym.model.signals import SENSORS
from xv15gym.model.types import Controls, Environment, State

Array = jnp.ndarray
ENVELOPE_FILE = DATA_DIR / "envelope.toml"

_ENVELOPE_SCHEMA: dict[str, dict[str, Any]] = {
    "corridor": {
        "nacelle_deg": (list, 1.0),
        "cas_min_kt": (list, 1.0),
        "cas_max_kt": (list, 1.0),
        "tolerance_kt": 1.0,
    },
    "limits": {
        "bank_deg_max": 1.0,
        "pitch_deg_max": 1.0,
        "load_factor_max_g": 1.0,
        "load_factor_min_g": 1.0,
        "rotor_rpm_min_fraction": 1.0,
        "rotor_rpm_max_fraction": 1.0,
    },
}

PHASES = (
    "take-off and hover",
    "accelerate (helicopter)",
    "convert to 60 deg",
    "convert to airplane",
    "cruise out",
    "turn back",
    "return (airplane)",
    "reconvert to 60 deg",
    "reconvert to helicopter",
    "hover over the start",
    "descend and land",
    "landed",
)


def load_envelope(path: Path = ENVELOPE_FILE) -> dict:
    """The operating envelope (corridor and limits), validated."""
    return load_toml(Path(path), _ENVELOPE_SCHEMA, "envelope file")


@dataclass(frozen=True)
class Mission:
    """Scenario parameters of the demo flight (pilot targets, not aircraft data)."""

    hover_height_ft: float = 60.0
    hover_time_s: float = 12.0
    climb_altitude_ft: float = 1000.0
    cruise_altitude_ft: float = 1500.0
    cruise_cas_kt: float = 180.0
    cruise_out_s: float = 40.0
    deceleration_mps2: float = 0.5
    turn_rate_deg_s: float = 3.0
    land_descent_fpm: float = 250.0
    landed_hold_s: float = 5.0
    duration_s: float = 480.0
    scas: bool = True


@pytree_dataclass
class PilotState:
    phase: Array  # int
    phase_time: Array
    lever_int: Array  # thrust-lever integrator
    theta_int: Array  # pitch-attitude-command integrator, rad
    lon_int: Array  # inner-loop stick integrators
    lat_int: Array
    switch: Array  # nacelle switch output last frame
    press_timer: Array  # s the switch has been held
    heading_cmd: Array


def _wrap(a):
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def _pilot_constants(fp: FCCParams, env_data: dict, m: Mission) -> dict:
    cor = env_data["corridor"]
    nac = np.asarray(cor["nacelle_deg"])
    vmin = np.asarray(cor["cas_min_kt"])
    vmax = np.asarray(cor["cas_max_kt"])
    tol = cor["tolerance_kt"]
    at = lambda v, n: float(np.interp(n, nac, v))  # noqa: E731
    return {
        # forward presses when reaching the next detent's minimum speed (+ tolerance)
        "v_conv60": (at(vmin, 60.0) - tol) * U.KT,
        "v_conv0": (at(vmin, 0.0) + tol) * U.KT,
        # back presses below the next detent's maximum speed (- tolerance)
        "v_reconv60": (at(vmax, 60.0) - tol) * U.KT,
        "v_reconv90": (at(vmax, 90.0) - tol) * U.KT,
        "att_per_stick": np.asarray(fp.attitude_per_stick, dtype=np.float64),
        "yaw_rate_per_pedal": float(fp.yaw_rate_per_pedal),
    }


def pilot(
    ps: PilotState, x: State, wow: Array, k: dict, m: Mission, dt: float
) -> tuple[PilotState, Controls]:
    """One frame of the scripted pilot: instruments (sensors, position) to controls."""
    f = x.vel_body.dtype
    sv = SENSORS.unpack(x.sensors)
    phi, theta, psi = sv.phi, sv.theta, sv.psi
    p, q, r = sv.p, sv.q, sv.r
    ay, cas, h = sv.ay, sv.cas, sv.altitude
    dcm = dcm_ned_from_body(x.quat)
    v_ned = dcm @ x.vel_body
    hdot = -v_ned[2]
    # Ground velocity in heading axes.
    ch, sh = jnp.cos(psi), jnp.sin(psi)
    u_h = ch * v_ned[0] + sh * v_ned[1]
    v_h = -sh * v_ned[0] + ch * v_ned[1]
    north, east = x.pos_ned[0], x.pos_ned[1]
    dist = jnp.sqrt(north * north + east * east + 1e-6)
    bearing_home = jnp.arctan2(-east, -north)
    nac = x.nacelle
    ph = ps.phase
    t_ph = ps.phase_time

    # ---------------- mission program ----------------
    hover_h = m.hover_height_ft * U.FT
    at_detent = lambda deg: jnp.abs(nac - math.radians(deg)) < math.radians(1.0)  # noqa: E731
    v_home = jnp.sqrt(2.0 * m.deceleration_mps2 * jnp.maximum(dist - 30.0, 0.0))
    nxt = ph
    nxt = jnp.where((ph == 0) & (t_ph > m.hover_time_s) & (h > 0.8 * hover_h), 1, nxt)
    nxt = jnp.where((ph == 1) & (cas > k["v_conv60"]), 2, nxt)
    nxt = jnp.where((ph == 2) & at_detent(60.0) & (cas > k["v_conv0"]), 3, nxt)
    nxt = jnp.where((ph == 3) & at_detent(0.0), 4, nxt)
    nxt = jnp.where((ph == 4) & (t_ph > m.cruise_out_s), 5, nxt)
    nxt = jnp.where(
        (ph == 5) & (jnp.abs(_wrap(bearing_home - psi)) < math.radians(10.0)) & (t_ph > 5.0),
        6,
        nxt,
    )
    nxt = jnp.where((ph == 6) & (cas < k["v_reconv60"]) & (t_ph > 2.0), 7, nxt)
    nxt = jnp.where((ph == 7) & at_detent(60.0) & (cas < k["v_reconv90"]), 8, nxt)
    nxt = jnp.where((ph == 8) & (dist < 40.0) & (jnp.abs(u_h) < 3.0), 9, nxt)
    nxt = jnp.where((ph == 9) & (t_ph > 5.0), 10, nxt)
    nxt = jnp.where((ph == 10) & (wow > 0.5), 11, nxt)
    changed = nxt != ph
    t_ph = jnp.where(changed, 0.0, t_ph + dt)
    ph = nxt

    # Nacelle switch: one press (held 0.3 s) on entering a converting phase.
    press = jnp.where(changed & ((ph == 2) | (ph == 3)), -1.0, 0.0)
    press = jnp.where(changed & ((ph == 7) | (ph == 8)), 1.0, press)
    timer = jnp.where(press != 0.0, 0.3, jnp.maximum(ps.press_timer - dt, 0.0))
    switch = jnp.where(press != 0.0, press, jnp.where(timer > 0.0, ps.switch, 0.0))

    # Targets.
    cruise_v = m.cruise_cas_kt * U.KT
    v_cmd = jnp.select(
        [ph <= 0, ph == 1, ph == 2, ph == 3, ph <= 5, ph <= 8, ph >= 9],
        [
            0.0,
            k["v_conv60"] + 8.0 * U.KT,
            k["v_conv0"] + 15.0 * U.KT,
            cruise_v,
            cruise_v,
            jnp.minimum(cruise_v, v_home),
            0.0,
        ],
    )
    h_cmd = jnp.select(
        [ph == 0, ph <= 2, ph <= 7, ph <= 8, ph == 9],
        [
            hover_h,
            m.climb_altitude_ft * U.FT,
            m.cruise_altitude_ft * U.FT,
            jnp.maximum(hover_h, jnp.minimum(m.climb_altitude_ft * U.FT, 0.15 * dist + hover_h)),
            hover_h,
        ],
        default=0.0,
    )
    hdot_cmd = jnp.clip(0.25 * (h_cmd - h), -5.0, 7.5)
    hdot_cmd = jnp.where(ph == 10, -m.land_descent_fpm * U.FPM, hdot_cmd)
    hdot_cmd = jnp.where(ph == 0, jnp.clip(0.5 * (h_cmd - h), -2.5, 2.5), hdot_cmd)
    turn_home = ph >= 5
    hdg_cmd = jnp.where(turn_home & (dist > 60.0), bearing_home, ps.heading_cmd)
    hdg_cmd = jnp.where(ph == 5, psi + jnp.sign(_wrap(bearing_home - psi) + 1e-6) * 1.0, hdg_cmd)
    hdg_cmd = jnp.where(ph <= 4, 0.0, hdg_cmd)
    # Near the start, hold the last heading and fly the position error in heading axes.
    e_n, e_e = -north, -east
    along = ch * e_n + sh * e_e
    cross = -sh * e_n + ch * e_e
    low = ph >= 9
    v_cmd = jnp.where(low, jnp.clip(0.15 * along, -3.0, 3.0), v_cmd)
    vy_cmd = jnp.where(low, jnp.clip(0.15 * cross, -3.0, 3.0), 0.0)

    # ---------------- outer loops ----------------
    w_air = jnp.clip((math.radians(60.0) - nac) / math.radians(60.0), 0.0, 1.0)
    e_v = jnp.where(ph >= 9, v_cmd - u_h, v_cmd - jnp.where(cas > 20.0 * U.KT, cas, u_h))
    e_hd = hdot_cmd - hdot
    # Thrust lever: climb rate (helicopter) blended with speed (airplane).
    lever_rate = (1.0 - w_air) * 0.02 * e_hd + w_air * 0.004 * e_v
    lever_int = jnp.clip(ps.lever_int + dt * lever_rate, 0.0, 1.0)
    lever = lever_int + (1.0 - w_air) * 0.05 * e_hd + w_air * 0.02 * e_v
    # Power stays on in helicopter-mode flight (the governor then holds the rotor speed; at the
    # lower stop a descending rotor overspeeds); idle on the ground.
    floor = jnp.where(ph == 0, 0.0, 0.1 * (1.0 - w_air))
    lever = jnp.where(ph == 11, 0.0, jnp.clip(lever, floor, 1.0))
    lever_int = jnp.where(ph == 11, 0.0, lever_int)
    # Pitch attitude: speed (helicopter) blended with climb rate (airplane).
    th_rate = (1.0 - w_air) * (-0.004) * e_v + w_air * 0.01 * e_hd
    # Below helicopter mode the nose goes no lower than the converted trim attitudes need.
    th_min = jnp.where(nac < math.radians(80.0), math.radians(-6.0), math.radians(-15.0))
    theta_int = jnp.clip(ps.theta_int + dt * th_rate, th_min, math.radians(12.0))
    theta_cmd = theta_int + (1.0 - w_air) * (-0.02) * e_v + w_air * 0.03 * e_hd
    theta_cmd = jnp.clip(theta_cmd, th_min, math.radians(12.0))
    theta_cmd = jnp.where(ph >= 10, 0.0, theta_cmd)
    # Bank: coordinated turn at speed, lateral velocity near hover.
    fast = jnp.clip((cas - 30.0 * U.KT) / (20.0 * U.KT), 0.0, 1.0)
    e_psi = _wrap(hdg_cmd - psi)
    turn = jnp.clip(0.1 * e_psi, -math.radians(m.turn_rate_deg_s), math.radians(m.turn_rate_deg_s))
    phi_turn = jnp.arctan(jnp.maximum(cas, 1.0) * turn / U.G0)
    phi_hover = jnp.clip(0.05 * (vy_cmd - v_h), math.radians(-8.0), math.radians(8.0))
    phi_cmd = fast * phi_turn + (1.0 - fast) * phi_hover
    phi_cmd = jnp.clip(phi_cmd, math.radians(-30.0), math.radians(30.0))

    # ---------------- inner loops (stick, pedals) ----------------
    e_th, e_ph = theta_cmd - theta, phi_cmd - phi
    sth, sph = k["att_per_stick"][0], k["att_per_stick"][1]
    if m.scas:
        # The SCAS holds attitude: stick in proportion to the attitude error, slow trim-out.
        lon_int = ps.lon_int + dt * (-0.5 * e_th / sth)
        lat_int = ps.lat_int + dt * (0.5 * e_ph / sph)
        lon = lon_int - 0.3 * e_th / sth
        lat = lat_int + 0.3 * e_ph / sph
        ped_heading = (1.0 - fast) * jnp.clip(0.5 * e_psi, -0.5, 0.5) / k["yaw_rate_per_pedal"]
        pedal = ped_heading
    else:
        # The pilot closes the attitude loops with rate damping.
        lon_int = ps.lon_int + dt * (-0.6 * e_th)
        lat_int = ps.lat_int + dt * (0.6 * e_ph)
        lon = lon_int - 1.8 * e_th + 0.6 * q
        lat = lat_int + 1.5 * e_ph - 0.4 * p
        pedal = (1.0 - fast) * (1.2 * e_psi - 0.8 * r) - fast * 0.3 * ay
    lon_int = jnp.clip(lon_int, -1.0, 1.0)
    lat_int = jnp.clip(lat_int, -1.0, 1.0)
    on_ground = ph == 11
    c = Controls(
        long_stick=jnp.clip(lon, -1.0, 1.0).astype(f),
        lat_stick=jnp.clip(lat, -1.0, 1.0).astype(f),
        pedal=jnp.clip(pedal, -1.0, 1.0).astype(f),
        collective=lever.astype(f),
        nacelle=nac,
        flap=jnp.where(nac > math.radians(45.0), math.radians(40.0), 0.0).astype(f),
        gear=jnp.where((ph >= 3) & (ph <= 7), 0.0, 1.0).astype(f),
        brake=jnp.where(on_ground | (ph == 0) & (h < 1.0), 1.0, 0.0).astype(f),
        sas=jnp.ones((), f),
        scas=jnp.full((), 1.0 if m.scas else 0.0, f),
        nacelle_switch=switch.astype(f),
    )
    new = PilotState(
        phase=ph,
        phase_time=t_ph,
        lever_int=lever_int,
        theta_int=theta_int,
        lon_int=lon_int,
        lat_int=lat_int,
        switch=switch,
        press_timer=timer,
        heading_cmd=hdg_cmd,
    )
    return new, c


DEMO_COLUMNS = [
    ("phase", "mission phase index (xv15gym.demo.PHASES)"),
    ("scas_on", "1 with the SCAS engaged"),
    ("lat_stick", "pilot lateral stick, -1..1"),
    ("pedal", "pilot pedals, -1..1"),
    ("long_stick", "pilot longitudinal stick, -1..1"),
    ("nacelle_switch", "nacelle switch, +1 toward helicopter, -1 toward airplane"),
    ("nacelle_cmd_deg", "FCC nacelle command, deg"),
    ("flap_deg", "flap position, deg"),
    ("gear", "gear position, 0 up .. 1 down"),
    ("weight_on_wheels", "1 with a wheel on the ground"),
    ("sas_long", "SAS longitudinal stick-equivalent output"),
    ("scas_long", "SCAS longitudinal stick-equivalent output"),
    ("schedule_clamped", "1 when the gain schedule clamped at its edge"),
    ("power_available_shp", "power available, both engines, shp"),
    ("height_agl_ft", "CG height above the ground, ft"),
    ("rotor_rpm_ref", "governed rotor speed, rpm"),
]


def fly_demo(
    params: Params,
    x0: State,
    c0: Controls,
    env: Environment,
    key: Array,
    mission: Mission,
    consts: dict,
    n_steps: int,
    config: SimConfig | None = None,
):
    """Fly the mission from ``x0`` (FCC states included); returns (final state, logs)."""
    from xv15gym.simulate import log_row

    config = SimConfig() if config is None else config
    dt = config.dt
    f = x0.vel_body.dtype
    ps0 = PilotState(
        phase=jnp.zeros((), jnp.int32),
        phase_time=jnp.zeros((), f),
        lever_int=jnp.asarray(c0.collective, f),
        theta_int=jnp.asarray(x0.sensors[SENSORS.index["theta"]], f),
        lon_int=jnp.asarray(c0.long_stick, f),
        lat_int=jnp.asarray(c0.lat_stick, f),
        switch=jnp.zeros((), f),
        press_timer=jnp.zeros((), f),
        heading_cmd=jnp.zeros((), f),
    )

    def body(carry, _):
        x, ps, k, dead, wow = carry
        k, sub = jax.random.split(k)
        ps, c = pilot(ps, x, wow, consts, mission, dt)
        xn, info = step(params, x, c, env, sub, config)
        dead = dead | info.diverged
        xn = jax.tree_util.tree_map(lambda a, b: jnp.where(dead, a, b), x, xn)
        o = info.outputs
        row = log_row(params, xn, info, c, dead)
        fo = info.fcc
        row.update(
            phase=ps.phase,
            scas_on=fo.scas_on.astype(f),
            lat_stick=c.lat_stick,
            pedal=c.pedal,
            long_stick=c.long_stick,
            nacelle_switch=c.nacelle_switch,
            nacelle_cmd_deg=jnp.degrees(fo.nacelle_cmd),
            flap_deg=jnp.degrees(xn.flap),
            gear=xn.gear,
            weight_on_wheels=o.weight_on_wheels,
            sas_long=fo.sas[0],
            scas_long=fo.scas[0],
            schedule_clamped=fo.schedule_clamped.astype(f),
            power_available_shp=2.0 * o.power_available / U.SHP,
            height_agl_ft=o.height_agl / U.FT,
            rotor_rpm_ref=o.omega_ref / U.RPM,
        )
        return (xn, ps, k, dead, o.weight_on_wheels), row

    carry0 = (x0, ps0, key, jnp.asarray(False), jnp.ones((), f))
    (xf, _, _, _, _), logs = jax.lax.scan(body, carry0, None, length=n_steps)
    return xf, logs


# The trim library entry the demo takes off from: hover at sea level at the gross weight.
START_ENTRY = "hover_n90_0kt_0ft_13000lb"


def prepare(mission: Mission):
    """The float32 parameters with the FCC, the initial state on the ground (the trim library's
    sea-level hover's rotor, engine and governor states; no solver) and the pilot
    constants."""
    from xv15gym.model.fcc import load_fcc
    from xv15gym.model.params import load_params
    from xv15gym.model.trim_library import start

    f = jnp.float32
    p = load_params(dtype=f)
    fp = load_fcc(dtype=f)
    pf = replace(p, fcc=fp)
    s = start(START_ENTRY, pf)
    c0 = replace(
        s.controls,
        sas=jnp.ones((), f),
        scas=jnp.full((), 1.0 if mission.scas else 0.0, f),
        nacelle_switch=jnp.zeros((), f),
    )
    x0 = on_ground(s.params, s.state, c0)
    consts = _pilot_constants(fp, load_envelope(), mission)
    return pf, x0, c0, consts


# ----------------------------------------------------------------------------------------------
# Host side: run, judge, summarise, write
# ----------------------------------------------------------------------------------------------
def check_envelope(logs: dict, env_data: dict) -> list:
    """Exceedances of the corridor and the demonstration limits in a flight log, as
    ``[{"what", "time_s", "value", "limit"}]`` (first occurrence of each)."""
    cor, lim = env_data["corridor"], env_data["limits"]
    t = logs["time_s"]
    airborne = logs["weight_on_wheels"] < 0.5
    out = []

    def first(mask, what, value, limit):
        idx = np.nonzero(mask)[0]
        if idx.size:
            i = int(idx[0])
            out.append(
                {
                    "what": what,
                    "time_s": float(t[i]),
                    "value": float(value[i]),
                    "limit": float(limit[i] if np.ndim(limit) else limit),
                }
            )

    nac, cas = logs["nacelle_deg"], logs["cas_kt"]
    vmin = np.interp(nac, cor["nacelle_deg"], cor["cas_min_kt"]) - cor["tolerance_kt"]
    vmax = np.interp(nac, cor["nacelle_deg"], cor["cas_max_kt"]) + cor["tolerance_kt"]
    first(airborne & (cas < vmin) & (logs["height_agl_ft"] > 20.0), "below corridor", cas, vmin)
    first(cas > vmax, "above corridor", cas, vmax)
    first(
        np.abs(logs["phi_deg"]) > lim["bank_deg_max"], "bank", logs["phi_deg"], lim["bank_deg_max"]
    )
    first(
        np.abs(logs["theta_deg"]) > lim["pitch_deg_max"],
        "pitch attitude",
        logs["theta_deg"],
        lim["pitch_deg_max"],
    )
    first(
        logs["nz_g"] > lim["load_factor_max_g"],
        "load factor",
        logs["nz_g"],
        lim["load_factor_max_g"],
    )
    first(
        logs["nz_g"] < lim["load_factor_min_g"],
        "load factor",
        logs["nz_g"],
        lim["load_factor_min_g"],
    )
    omega_ref_rpm = logs["rotor_rpm_ref"]
    frac = logs["rotor_rpm"] / omega_ref_rpm
    first(
        airborne & (frac < lim["rotor_rpm_min_fraction"]),
        "rotor speed low",
        logs["rotor_rpm"],
        lim["rotor_rpm_min_fraction"] * omega_ref_rpm,
    )
    first(
        frac > lim["rotor_rpm_max_fraction"],
        "rotor speed high",
        logs["rotor_rpm"],
        lim["rotor_rpm_max_fraction"] * omega_ref_rpm,
    )
    first(
        logs["power_shp"] > logs["power_available_shp"] * 1.001,
        "engine power",
        logs["power_shp"],
        logs["power_available_shp"],
    )
    first(logs["diverged"] > 0.5, "simulation diverged", logs["diverged"], 0.0)
    return out


def stick_activity(logs: dict, key: str = "long_stick", dt: float = 0.02) -> dict:
    """Pilot workload figures of one control: reversals (sign changes of the stick rate with at
    least 1 % of travel between them), RMS stick rate (travel/s) and total travel."""
    x = np.asarray(logs[key], dtype=np.float64)
    dx = np.diff(x)
    rev, last_ext, direction = 0, x[0], 0
    for v in x[1:]:
        if direction >= 0 and v < last_ext - 0.01:
            rev += direction > 0
            direction, last_ext = -1, v
        elif direction <= 0 and v > last_ext + 0.01:
            rev += direction < 0
            direction, last_ext = 1, v
        elif (direction > 0 and v > last_ext) or (direction < 0 and v < last_ext):
            last_ext = v
    dur = max(len(x) * dt, dt)
    return {
        "reversals": int(rev),
        "reversals_per_min": 60.0 * rev / dur,
        "rms_rate_per_s": float(np.sqrt(np.mean((dx / dt) ** 2))) if dx.size else 0.0,
        "total_travel": float(np.sum(np.abs(dx))),
    }


def crop(logs: dict, mission: Mission) -> dict:
    """The log up to ``landed_hold_s`` after touchdown (or whole if it never landed)."""
    ph = np.asarray(logs["phase"])
    landed = np.nonzero(ph == len(PHASES) - 1)[0]
    if landed.size:
        end = min(len(ph), int(landed[0] + mission.landed_hold_s / 0.02))
        return {k: np.asarray(v)[:end] for k, v in logs.items()}
    return {k: np.asarray(v) for k, v in logs.items()}


def summarise(logs: dict, mission: Mission, exceed: list) -> dict:
    ph = logs["phase"]
    nac = logs["nacelle_deg"]
    hist, last = [], None
    for i in range(len(nac)):
        d = round(float(nac[i]))
        if d in (0, 60, 90) and d != last:
            hist.append({"time_s": round(float(logs["time_s"][i]), 1), "nacelle_deg": d})
            last = d
    landed = bool(np.any(ph == len(PHASES) - 1))
    dist = float(np.hypot(logs["north_m"][-1], logs["east_m"][-1]))
    return {
        "scas_on": bool(mission.scas),
        "completed": landed and not np.any(logs["diverged"] > 0.5),
        "landed": landed,
        "landing_distance_from_start_m": round(dist, 1),
        "flight_time_s": round(float(logs["time_s"][-1]), 1),
        "max_altitude_ft": round(float(np.max(logs["altitude_ft"])), 0),
        "max_cas_kt": round(float(np.max(logs["cas_kt"])), 1),
        "max_distance_from_start_m": round(
            float(np.max(np.hypot(logs["north_m"], logs["east_m"]))), 0
        ),
        "nacelle_history": hist,
        "phases_reached": [PHASES[i] for i in sorted(set(int(v) for v in ph))],
        "envelope_exceedances": exceed,
        "long_stick_activity": stick_activity(logs, "long_stick"),
        "schedule_clamped": bool(np.any(logs["schedule_clamped"] > 0.5)),
    }


def _figures(out: Path, logs: dict, cmp_logs: dict | None) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    t = logs["time_s"]
    fig = plt.figure(figsize=(9, 7))
    ax = fig.add_subplot(projection="3d")
    sc = ax.scatter(
        logs["east_m"],
        logs["north_m"],
        logs["altitude_ft"],
        c=logs["nacelle_deg"],
        s=2,
        cmap="viridis",
    )
    ax.scatter([0], [0], [0], marker="^", s=60, c="k", label="start")
    ax.scatter(
        [logs["east_m"][-1]],
        [logs["north_m"][-1]],
        [logs["altitude_ft"][-1]],
        marker="v",
        s=60,
        c="r",
        label="landing",
    )
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("altitude (ft)")
    fig.colorbar(sc, ax=ax, shrink=0.6, label="nacelle (deg)")
    ax.legend()
    ax.set_title("XV-15 demo flight: take-off, conversion, cruise, reconversion, landing")
    paths.append(out / "trajectory_3d.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(4, 2, figsize=(12, 10), sharex=True)
    panels = [
        ("altitude_ft", "altitude (ft)"),
        ("cas_kt", "CAS (kt)"),
        ("nacelle_deg", "nacelle (deg)"),
        ("theta_deg", "pitch (deg)"),
        ("phi_deg", "roll (deg)"),
        ("psi_deg", "heading (deg)"),
        ("collective_lever", "thrust lever"),
        ("long_stick", "long. stick"),
    ]
    for a, (k, lab) in zip(axs.flat, panels, strict=True):
        a.plot(t, logs[k], lw=1)
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    for a in axs[-1]:
        a.set_xlabel("time (s)")
    fig.suptitle("Demo flight time histories (SCAS %s)" % ("on" if logs["scas_on"][0] else "off"))
    fig.tight_layout()
    paths.append(out / "time_histories.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    if cmp_logs is not None:
        fig, axs = plt.subplots(2, 1, figsize=(11, 7))
        for lg, lab in ((logs, "SCAS on"), (cmp_logs, "SAS only")):
            axs[0].plot(lg["time_s"], lg["long_stick_in"], lw=1, label=lab)
        axs[0].set_xlabel("time (s)")
        axs[0].set_ylabel("long. stick from full aft (in)")
        axs[0].legend()
        axs[0].grid(True, alpha=0.3)
        a1 = stick_activity(logs)
        a2 = stick_activity(cmp_logs)
        names = ["reversals_per_min", "rms_rate_per_s", "total_travel"]
        x = np.arange(len(names))
        axs[1].bar(x - 0.2, [a1[n] for n in names], 0.4, label="SCAS on")
        axs[1].bar(x + 0.2, [a2[n] for n in names], 0.4, label="SAS only")
        axs[1].set_xticks(x, ["reversals / min", "RMS stick rate (1/s)", "total travel"])
        axs[1].legend()
        axs[1].set_title("Pilot longitudinal stick activity")
        fig.tight_layout()
        paths.append(out / "stick_activity.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return [str(p) for p in paths]


def write_log(path: Path, logs: dict) -> list[str]:
    """CSV with the documented columns (simulate.LOG_COLUMNS + DEMO_COLUMNS); returns them."""
    from xv15gym.simulate import LOG_COLUMNS, write_csv

    cols = [c for c, _ in LOG_COLUMNS] + [c for c, _ in DEMO_COLUMNS]
    write_csv(path, logs, cols)
    return cols


def run_flight(mission: Mission, seed: int = 0, prepared=None):
    """Fly the mission (one jitted scan) from the prepared start; return (cropped logs, prepared
    inputs)."""
    from xv15gym.model.types import calm_environment

    pf, x0, c0, k = prepared if prepared is not None else prepare(mission)
    n = int(round(mission.duration_s / 0.02))
    fn = jax.jit(fly_demo, static_argnames=("mission", "n_steps", "config"))
    consts = {a: (jnp.asarray(v) if isinstance(v, np.ndarray) else v) for a, v in k.items()}
    _, logs = fn(pf, x0, c0, calm_environment(), jax.random.PRNGKey(seed), mission, consts, n)
    return crop(jax.tree_util.tree_map(np.asarray, logs), mission), (pf, x0, c0, k)


def _with_scas(prep, on: bool):
    """The prepared inputs with the SCAS switch set (FCC states re-synchronised)."""
    pf, x0, c0, k = prep
    c = replace(c0, scas=jnp.full((), 1.0 if on else 0.0, jnp.float32))
    return pf, replace(x0, fcc=fcc_initial(pf.fcc, x0, c)), c, k


def run_demo(out: Path, compare: bool = True, scas: bool = True, view: bool = False) -> dict:
    """``xv15 demo``: fly, check the envelope, write the log and figures, return the summary."""
    import time

    from xv15gym.model.fcc import warn_clamped_once

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    mission = Mission(scas=scas)
    logs, prep = run_flight(mission)
    env_data = load_envelope()
    exceed = check_envelope(logs, env_data)
    summ = summarise(logs, mission, exceed)
    warn_clamped_once(summ["schedule_clamped"])
    cmp_logs = None
    if compare:
        m2 = Mission(scas=not scas)
        cmp_logs, _ = run_flight(m2, prepared=_with_scas(prep, not scas))
        s2 = summarise(cmp_logs, m2, check_envelope(cmp_logs, env_data))
        summ["comparison"] = {
            "scas_on": s2["scas_on"],
            "completed": s2["completed"],
            "landing_distance_from_start_m": s2["landing_distance_from_start_m"],
            "long_stick_activity": s2["long_stick_activity"],
            "envelope_exceedances": s2["envelope_exceedances"],
        }
    cols = write_log(out / "flight.csv", logs)
    from xv15gym.simulate import LOG_COLUMNS

    doc = dict(LOG_COLUMNS + DEMO_COLUMNS)
    (out / "flight_columns.txt").write_text("\n".join(f"{c}: {doc[c]}" for c in cols) + "\n")
    if cmp_logs is not None:
        write_log(out / "flight_compare.csv", cmp_logs)
    try:
        summ["figures"] = _figures(out, logs, cmp_logs)
    except ImportError:
        summ["figures"] = []
    summ["log"] = str(out / "flight.csv")
    summ["wall_s"] = round(time.perf_counter() - t0, 1)
    if view:
        _view(logs)
    return summ


def _view(logs: dict) -> None:
    """A simple live replay window (matplotlib) where a display exists."""
    import os

    if not os.environ.get("DISPLAY") and os.name != "nt":
        print("xv15 demo --view: no display; figures are in the output folder")
        return
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 7))
    (trace,) = ax.plot([], [], lw=1)
    (dot,) = ax.plot([], [], "ro")
    ax.set_xlim(np.min(logs["east_m"]) - 200, np.max(logs["east_m"]) + 200)
    ax.set_ylim(np.min(logs["north_m"]) - 200, np.max(logs["north_m"]) + 200)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    txt = ax.text(0.02, 0.95, "", transform=ax.transAxes)
    plt.ion()
    plt.show()
    for i in range(0, len(logs["time_s"]), 25):
        trace.set_data(logs["east_m"][:i], logs["north_m"][:i])
        dot.set_data([logs["east_m"][i]], [logs["north_m"][i]])
        txt.set_text(
            f"t {logs['time_s'][i]:.0f} s  {logs['altitude_ft'][i]:.0f} ft  "
            f"{logs['cas_kt'][i]:.0f} kt  nacelle {logs['nacelle_deg'][i]:.0f}"
        )
        plt.pause(0.001)
    plt.ioff()
    plt.show()
