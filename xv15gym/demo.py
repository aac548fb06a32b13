"""The demo flight (``xv15 demo``): vertical take-off, hover, conversion through the nacelle
detents, airplane-mode cruise, a turn back, reconversion and a landing near the start, flown by
a scripted pilot through the same controls a human uses (sticks, pedals, thrust lever, nacelle
switch, flap lever, SCAS switch), with the FCC in the loop.

The pilot model is pure JAX and runs inside the same ``lax.scan`` as the aircraft, so the whole
flight is one jitted call. It is a mission program (phases with entry conditions) over classical
pilot loops:

- guidance: altitude, speed and heading targets per phase; on the way home the speed target
  follows the distance to the start (constant-deceleration profile) and the heading points home;
- helicopter technique (nacelle at the conversion detent and up): thrust lever on climb rate,
  pitch attitude on speed; airplane technique (nacelle 0): pitch attitude on climb rate, thrust
  lever on speed; blended by the nacelle angle in between, with one shared integrator per
  control so the blend is bumpless;
- lateral: coordinated turns (bank from the commanded turn rate) at speed; heading by pedals and
  lateral velocity by bank near hover;
- inner loops: with the SCAS on the pilot moves the stick in proportion to the attitude error
  (the SCAS holds attitude); with the SAS only the pilot closes the attitude loop himself with
  rate damping (more and larger corrections, which the flight reports);
- nacelle switch pressed at corridor speeds (``envelope.toml``): forward when the airspeed
  reaches the next detent's minimum, back when it falls below the next detent's maximum.

Every target, threshold, gain and limit of the pilot and its mission is in ``demo_pilot.toml``
with its basis (:func:`load_demo_pilot`, strict, converted to SI once); the phases are the
:class:`Phase` enum.
"""

from __future__ import annotations

import enum
import sys
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from xv15gym.io import atomic_path, progress, writable_dir, write_text
from xv15gym.model import units as U
from xv15gym.model.fcc import FCCParams, fcc_initial
from xv15gym.model.frames import dcm_ned_from_body
from xv15gym.model.initial import on_ground
from xv15gym.model.integrate import SimConfig, step
from xv15gym.model.params import DATA_DIR, DataError, Params, load_toml
from xv15gym.model.pytree import pytree_dataclass, replace
from xv15gym.model.signals import SENSORS
from xv15gym.model.types import Controls, Environment, State
from xv15gym.simulate import PILOT_COLUMNS

Array = jnp.ndarray
ENVELOPE_FILE = DATA_DIR / "envelope.toml"

_ENVELOPE_SCHEMA: dict[str, dict[str, Any]] = {
    "corridor": {
        "nacelle_deg": (list, 1.0),
        "cas_min_kt": (list, 1.0),
        "cas_max_kt": (list, 1.0),
        "tolerance_kt": 1.0,
        "judged_above_agl_ft": 1.0,
    },
    "limits": {
        "bank_deg_max": 1.0,
        "pitch_deg_max": 1.0,
        "load_factor_max_g": 1.0,
        "load_factor_min_g": 1.0,
        "rotor_rpm_min_fraction": 1.0,
        "rotor_rpm_max_fraction": 1.0,
        "power_available_factor_max": 1.0,
    },
    "stall_warning": {
        "alpha_margin_deg": 1.0,
        "cas_min_kt": 1.0,
    },
    "touchdown": {
        "sink_rate_fpm_max": 1.0,
        "ground_speed_kt_max": 1.0,
        "yaw_rate_deg_s_max": 1.0,
        "bank_deg_max": 1.0,
        "distance_from_start_m_max": 1.0,
    },
}

DEMO_PILOT_FILE = DATA_DIR / "demo_pilot.toml"
# The frame the demo flies and logs at (fly_demo's default SimConfig).
FRAME_S = SimConfig().dt


class Phase(enum.IntEnum):
    """The mission phases in flying order: the value is the log's ``phase`` column, ``label``
    the name the summary gives it (the member's name spelled out)."""

    label: str

    def __new__(cls, value: int, label: str) -> Phase:
        obj = int.__new__(cls, value)
        obj._value_ = value
        obj.label = label
        return obj

    TAKE_OFF_AND_HOVER = 0, "take-off and hover"
    ACCELERATE_HELICOPTER = 1, "accelerate (helicopter)"
    CONVERT_TO_60_DEG = 2, "convert to 60 deg"
    CONVERT_TO_AIRPLANE = 3, "convert to airplane"
    CRUISE_OUT = 4, "cruise out"
    TURN_BACK = 5, "turn back"
    RETURN_AIRPLANE = 6, "return (airplane)"
    RECONVERT_TO_60_DEG = 7, "reconvert to 60 deg"
    RECONVERT_TO_HELICOPTER = 8, "reconvert to helicopter"
    HOVER_OVER_THE_START = 9, "hover over the start"
    DESCEND_AND_LAND = 10, "descend and land"
    LANDED = 11, "landed"


PHASES = tuple(p.label for p in Phase)


def load_envelope(path: Path = ENVELOPE_FILE) -> dict:
    """The operating envelope (corridor and limits), validated."""
    return load_toml(Path(path), _ENVELOPE_SCHEMA, "envelope file")


# ----------------------------------------------------------------------------------------------
# The pilot's data (demo_pilot.toml), in SI: one frozen dataclass per section, each field read
# from the TOML key named in its metadata and multiplied by the unit factor there. The values
# are Python floats, so that a Mission is hashable and its numbers enter the jitted flight as
# constants, as static arguments do.
# ----------------------------------------------------------------------------------------------
def _key(name: str, unit: float = 1.0) -> Any:
    """A field read from the TOML key ``name`` (its unit in the name), times ``unit`` to SI."""
    return field(metadata={"key": name, "unit": unit})


@dataclass(frozen=True)
class MissionPlan:
    """[mission]: targets and timing of the flight."""

    hover_height: float = _key("hover_height_ft", U.FT)  # m
    hover_time: float = _key("hover_time_s")
    climb_altitude: float = _key("climb_altitude_ft", U.FT)  # m
    cruise_altitude: float = _key("cruise_altitude_ft", U.FT)  # m
    cruise_cas: float = _key("cruise_cas_kt", U.KT)  # m/s
    outbound_heading: float = _key("outbound_heading_deg", U.DEG)  # rad
    cruise_out_time: float = _key("cruise_out_s")
    turn_rate: float = _key("turn_rate_deg_s", U.DEG)  # rad/s
    turn_back_direction: float = _key("turn_back_direction")  # +1 right, -1 left
    land_descent_rate: float = _key("land_descent_fpm", U.FPM)  # m/s
    landed_hold: float = _key("landed_hold_s")
    duration: float = _key("duration_s")


@dataclass(frozen=True)
class PhaseEntry:
    """[program]: the mission program's phase entry conditions."""

    lift_off_height_fraction: float = _key("lift_off_height_fraction")
    detent_tolerance: float = _key("detent_tolerance_deg", U.DEG)  # rad
    turn_back_heading_tolerance: float = _key("turn_back_heading_tolerance_deg", U.DEG)  # rad
    turn_back_min_time: float = _key("turn_back_min_s")
    return_min_time: float = _key("return_min_s")
    hover_entry_distance: float = _key("hover_entry_distance_m")
    hover_entry_speed: float = _key("hover_entry_speed_mps")
    hover_before_descent: float = _key("hover_before_descent_s")


@dataclass(frozen=True)
class Conversion:
    """[conversion]: the detents flown and the speed margins and switch press around them."""

    helicopter_detent: float = _key("helicopter_detent_deg", U.DEG)  # rad
    conversion_detent: float = _key("conversion_detent_deg", U.DEG)  # rad
    airplane_detent: float = _key("airplane_detent_deg", U.DEG)  # rad
    accelerate_margin: float = _key("accelerate_margin_kt", U.KT)  # m/s
    convert_margin: float = _key("convert_margin_kt", U.KT)  # m/s
    switch_press_time: float = _key("switch_press_s")


@dataclass(frozen=True)
class Guidance:
    """[guidance]: speed, height and heading targets from the position."""

    home_deceleration: float = _key("home_deceleration_mps2")
    home_stop_short: float = _key("home_stop_short_m")
    home_heading_min_distance: float = _key("home_heading_min_distance_m")
    turn_heading_lead: float = _key("turn_heading_lead_rad")
    approach_slope: float = _key("approach_slope_m_per_m")
    climb_rate_gain: float = _key("climb_rate_gain_per_s")
    climb_rate_max: float = _key("climb_rate_max_mps")
    descent_rate_max: float = _key("descent_rate_max_mps")
    hover_climb_rate_gain: float = _key("hover_climb_rate_gain_per_s")
    hover_climb_rate_max: float = _key("hover_climb_rate_max_mps")
    position_gain: float = _key("position_gain_per_s")
    position_speed_max: float = _key("position_speed_max_mps")
    airspeed_feedback_min: float = _key("airspeed_feedback_min_kt", U.KT)  # m/s


@dataclass(frozen=True)
class Technique:
    """[technique]: the blend of helicopter and airplane technique by nacelle angle."""

    helicopter_technique_nacelle: float = _key("helicopter_technique_nacelle_deg", U.DEG)  # rad


@dataclass(frozen=True)
class ThrustLever:
    """[thrust_lever]: PI on climb rate (helicopter) and on speed (airplane); lever 0..1."""

    climb_rate_integral_gain: float = _key("climb_rate_integral_gain_per_m")
    climb_rate_gain: float = _key("climb_rate_gain_s_per_m")
    speed_integral_gain: float = _key("speed_integral_gain_per_m")
    speed_gain: float = _key("speed_gain_s_per_m")
    helicopter_floor: float = _key("helicopter_floor_lever")
    landed_rate: float = _key("landed_lever_rate_per_s")


@dataclass(frozen=True)
class Pitch:
    """[pitch]: the pitch-attitude command, PI on speed (helicopter) and on climb rate
    (airplane); gains in rad per m/s (rad/s per m/s for the integrals), limits in rad."""

    speed_integral_gain: float = _key("speed_integral_gain_rad_per_m")
    speed_gain: float = _key("speed_gain_rad_s_per_m")
    climb_rate_integral_gain: float = _key("climb_rate_integral_gain_rad_per_m")
    climb_rate_gain: float = _key("climb_rate_gain_rad_s_per_m")
    converted_below_nacelle: float = _key("converted_below_nacelle_deg", U.DEG)
    theta_min_converted: float = _key("theta_min_converted_deg", U.DEG)
    theta_min_helicopter: float = _key("theta_min_helicopter_deg", U.DEG)
    theta_max: float = _key("theta_max_deg", U.DEG)
    landing_theta_band: float = _key("landing_theta_band_deg", U.DEG)


@dataclass(frozen=True)
class Bank:
    """[bank]: coordinated turns at speed, lateral velocity near hover, blended by airspeed."""

    coordination_start: float = _key("coordination_start_kt", U.KT)  # m/s
    coordination_blend: float = _key("coordination_blend_kt", U.KT)  # m/s
    heading_gain: float = _key("heading_gain_per_s")
    coordination_speed_min: float = _key("coordination_speed_min_mps")
    lateral_velocity_gain: float = _key("lateral_velocity_gain_rad_s_per_m")
    hover_bank_max: float = _key("hover_bank_max_deg", U.DEG)  # rad
    bank_max: float = _key("bank_max_deg", U.DEG)  # rad


@dataclass(frozen=True)
class ScasPilot:
    """[scas_pilot]: inner loops with the SCAS on (stick on the attitude error)."""

    attitude_gain: float = _key("attitude_gain_stick_per_stick")
    attitude_integral_gain: float = _key("attitude_integral_gain_per_s")
    bank_rate_gain: float = _key("rate_command_bank_gain_per_s")
    heading_gain: float = _key("heading_gain_per_s")
    yaw_rate_max: float = _key("yaw_rate_max_rad_s")


@dataclass(frozen=True)
class SasPilot:
    """[sas_pilot]: inner loops with the SAS only (the pilot closes the attitude loops)."""

    pitch_gain: float = _key("pitch_gain_per_rad")
    pitch_integral_gain: float = _key("pitch_integral_gain_per_rad_s")
    pitch_rate_gain: float = _key("pitch_rate_gain_s_per_rad")
    roll_gain: float = _key("roll_gain_per_rad")
    roll_integral_gain: float = _key("roll_integral_gain_per_rad_s")
    roll_rate_gain: float = _key("roll_rate_gain_s_per_rad")
    heading_gain: float = _key("heading_gain_per_rad")
    yaw_rate_gain: float = _key("yaw_rate_gain_s_per_rad")
    lateral_accel_gain: float = _key("lateral_accel_gain_s2_per_m")


@dataclass(frozen=True)
class Configuration:
    """[configuration]: flaps by nacelle angle, wheel brakes."""

    flap_down_nacelle: float = _key("flap_down_nacelle_deg", U.DEG)  # rad
    flap_down: float = _key("flap_down_deg", U.DEG)  # rad
    brake_release_height: float = _key("brake_release_height_m")


@dataclass(frozen=True)
class DemoPilot:
    """The demo pilot and its mission (``demo_pilot.toml``), SI; one member per section."""

    mission: MissionPlan
    program: PhaseEntry
    conversion: Conversion
    guidance: Guidance
    technique: Technique
    thrust_lever: ThrustLever
    pitch: Pitch
    bank: Bank
    scas_pilot: ScasPilot
    sas_pilot: SasPilot
    configuration: Configuration


def _sections() -> dict[str, type]:
    hints = typing.get_type_hints(DemoPilot)
    return {f.name: hints[f.name] for f in fields(DemoPilot)}


def load_demo_pilot(path: str | Path = DEMO_PILOT_FILE) -> DemoPilot:
    """The demo pilot's data, converted to SI.

    Raises:
        DataError: naming the file, section and key for a missing or malformed file, a missing,
            unknown or non-finite key, or a section without its source.
    """
    sections = _sections()
    schema = {
        name: {f.metadata["key"]: f.metadata["unit"] for f in fields(cls)}
        for name, cls in sections.items()
    }
    d = load_toml(Path(path), schema, "demo pilot file")
    if d["mission"]["turn_back_direction"] not in (-1.0, 1.0):
        raise DataError(f"{path}: [mission] turn_back_direction must be 1 (right) or -1 (left)")
    return DemoPilot(
        **{
            name: cls(**{f.name: d[name][f.metadata["key"]] for f in fields(cls)})
            for name, cls in sections.items()
        }
    )


@dataclass(frozen=True)
class Mission:
    """The demo flight: its pilot and mission data (by default the bundled
    ``demo_pilot.toml``, read when the Mission is made) and the SCAS switch. Hashable: the
    jitted flight takes it as a static argument."""

    scas: bool = True
    pilot: DemoPilot = field(default_factory=load_demo_pilot)


@pytree_dataclass
class PilotState:
    phase: Array  # Phase, int32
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
    """What the pilot takes from the corridor and the FCC: the nacelle-switch speeds (m/s) and
    the SCAS's attitude per stick (rad), roll rate per stick (rad/s) and yaw rate per pedal
    (rad/s)."""
    cv = m.pilot.conversion
    det = np.asarray(fp.detents, dtype=np.float64)
    for name in ("helicopter_detent", "conversion_detent", "airplane_detent"):
        if not np.any(np.abs(det - getattr(cv, name)) < 1e-6):
            raise DataError(
                f"demo pilot [conversion] {name}_deg = {np.degrees(getattr(cv, name)):g} is not "
                f"one of the FCC's nacelle detents {np.round(np.degrees(det), 3).tolist()}"
            )
    cor = env_data["corridor"]
    nac = np.asarray(cor["nacelle_deg"]) * U.DEG
    vmin = np.asarray(cor["cas_min_kt"])
    vmax = np.asarray(cor["cas_max_kt"])
    tol = cor["tolerance_kt"]
    at = lambda v, n: float(np.interp(n, nac, v))  # noqa: E731
    return {
        # Forward presses near the next detent's minimum speed, back presses below the next
        # detent's maximum speed, the corridor's tolerance on the side that keeps inside it.
        "v_conv60": (at(vmin, cv.conversion_detent) - tol) * U.KT,
        "v_conv0": (at(vmin, cv.airplane_detent) + tol) * U.KT,
        "v_reconv60": (at(vmax, cv.conversion_detent) - tol) * U.KT,
        "v_reconv90": (at(vmax, cv.helicopter_detent) - tol) * U.KT,
        "att_per_stick": np.asarray(fp.attitude_per_stick, dtype=np.float64),
        "roll_rate_per_stick": float(fp.roll_rate_per_stick),
        "yaw_rate_per_pedal": float(fp.yaw_rate_per_pedal),
    }


def pilot(
    ps: PilotState, x: State, wow: Array, k: dict, m: Mission, dt: float
) -> tuple[PilotState, Controls]:
    """One frame of the scripted pilot: instruments (sensors, position) to controls."""
    P = Phase
    g = m.pilot
    mi, pr, cv, gd = g.mission, g.program, g.conversion, g.guidance
    lv, pt, bk, cf = g.thrust_lever, g.pitch, g.bank, g.configuration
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
    # (1e-6 m^2 keeps the square root differentiable over the start.)
    dist = jnp.sqrt(north * north + east * east + 1e-6)
    bearing_home = jnp.arctan2(-east, -north)
    nac = x.nacelle
    ph = ps.phase
    t_ph = ps.phase_time

    # ---------------- mission program ----------------
    hover_h = mi.hover_height
    at_detent = lambda a: jnp.abs(nac - a) < pr.detent_tolerance  # noqa: E731
    v_home = jnp.sqrt(2.0 * gd.home_deceleration * jnp.maximum(dist - gd.home_stop_short, 0.0))
    nxt = ph
    nxt = jnp.where(
        (ph == P.TAKE_OFF_AND_HOVER)
        & (t_ph > mi.hover_time)
        & (h > pr.lift_off_height_fraction * hover_h),
        P.ACCELERATE_HELICOPTER,
        nxt,
    )
    nxt = jnp.where(
        (ph == P.ACCELERATE_HELICOPTER) & (cas > k["v_conv60"]), P.CONVERT_TO_60_DEG, nxt
    )
    nxt = jnp.where(
        (ph == P.CONVERT_TO_60_DEG) & at_detent(cv.conversion_detent) & (cas > k["v_conv0"]),
        P.CONVERT_TO_AIRPLANE,
        nxt,
    )
    nxt = jnp.where(
        (ph == P.CONVERT_TO_AIRPLANE) & at_detent(cv.airplane_detent), P.CRUISE_OUT, nxt
    )
    nxt = jnp.where((ph == P.CRUISE_OUT) & (t_ph > mi.cruise_out_time), P.TURN_BACK, nxt)
    nxt = jnp.where(
        (ph == P.TURN_BACK)
        & (jnp.abs(_wrap(bearing_home - psi)) < pr.turn_back_heading_tolerance)
        & (t_ph > pr.turn_back_min_time),
        P.RETURN_AIRPLANE,
        nxt,
    )
    nxt = jnp.where(
        (ph == P.RETURN_AIRPLANE) & (cas < k["v_reconv60"]) & (t_ph > pr.return_min_time),
        P.RECONVERT_TO_60_DEG,
        nxt,
    )
    nxt = jnp.where(
        (ph == P.RECONVERT_TO_60_DEG) & at_detent(cv.conversion_detent) & (cas < k["v_reconv90"]),
        P.RECONVERT_TO_HELICOPTER,
        nxt,
    )
    nxt = jnp.where(
        (ph == P.RECONVERT_TO_HELICOPTER)
        & (dist < pr.hover_entry_distance)
        & (jnp.abs(u_h) < pr.hover_entry_speed),
        P.HOVER_OVER_THE_START,
        nxt,
    )
    nxt = jnp.where(
        (ph == P.HOVER_OVER_THE_START) & (t_ph > pr.hover_before_descent),
        P.DESCEND_AND_LAND,
        nxt,
    )
    nxt = jnp.where((ph == P.DESCEND_AND_LAND) & (wow > 0.5), P.LANDED, nxt)
    changed = nxt != ph
    t_ph = jnp.where(changed, 0.0, t_ph + dt)
    ph = nxt

    # Nacelle switch: one press on entering a converting phase (-1 toward airplane, +1 back).
    press = jnp.where(
        changed & ((ph == P.CONVERT_TO_60_DEG) | (ph == P.CONVERT_TO_AIRPLANE)), -1.0, 0.0
    )
    press = jnp.where(
        changed & ((ph == P.RECONVERT_TO_60_DEG) | (ph == P.RECONVERT_TO_HELICOPTER)), 1.0, press
    )
    timer = jnp.where(press != 0.0, cv.switch_press_time, jnp.maximum(ps.press_timer - dt, 0.0))
    switch = jnp.where(press != 0.0, press, jnp.where(timer > 0.0, ps.switch, 0.0))

    # Targets.
    cruise_v = mi.cruise_cas
    v_cmd = jnp.select(
        [
            ph <= P.TAKE_OFF_AND_HOVER,
            ph == P.ACCELERATE_HELICOPTER,
            ph == P.CONVERT_TO_60_DEG,
            ph == P.CONVERT_TO_AIRPLANE,
            ph <= P.TURN_BACK,
            ph <= P.RECONVERT_TO_HELICOPTER,
            ph >= P.HOVER_OVER_THE_START,
        ],
        [
            0.0,
            k["v_conv60"] + cv.accelerate_margin,
            k["v_conv0"] + cv.convert_margin,
            cruise_v,
            cruise_v,
            jnp.minimum(cruise_v, v_home),
            0.0,
        ],
    )
    h_cmd = jnp.select(
        [
            ph == P.TAKE_OFF_AND_HOVER,
            ph <= P.CONVERT_TO_60_DEG,
            ph <= P.RECONVERT_TO_60_DEG,
            ph <= P.RECONVERT_TO_HELICOPTER,
            ph == P.HOVER_OVER_THE_START,
        ],
        [
            hover_h,
            mi.climb_altitude,
            mi.cruise_altitude,
            jnp.maximum(
                hover_h, jnp.minimum(mi.climb_altitude, gd.approach_slope * dist + hover_h)
            ),
            hover_h,
        ],
        default=0.0,
    )
    hdot_cmd = jnp.clip(gd.climb_rate_gain * (h_cmd - h), -gd.descent_rate_max, gd.climb_rate_max)
    hdot_cmd = jnp.where(ph == P.DESCEND_AND_LAND, -mi.land_descent_rate, hdot_cmd)
    hdot_cmd = jnp.where(
        ph == P.TAKE_OFF_AND_HOVER,
        jnp.clip(
            gd.hover_climb_rate_gain * (h_cmd - h),
            -gd.hover_climb_rate_max,
            gd.hover_climb_rate_max,
        ),
        hdot_cmd,
    )
    # Home: the bearing to the start from the turn back on, until the hover over it; from then
    # on (``low``) the last heading is held down to the ground, whatever the drift (the position
    # is flown in heading axes below), so the aircraft never turns round near it.
    low = ph >= P.HOVER_OVER_THE_START
    homing = (ph >= P.TURN_BACK) & ~low & (dist > gd.home_heading_min_distance)
    hdg_cmd = jnp.where(homing, bearing_home, ps.heading_cmd)
    # In the turn back, lead the heading round in the mission's direction: home lies dead
    # astern there, where the shorter way would be decided by rounding noise.
    hdg_cmd = jnp.where(
        ph == P.TURN_BACK, psi + mi.turn_back_direction * gd.turn_heading_lead, hdg_cmd
    )
    hdg_cmd = jnp.where(ph <= P.CRUISE_OUT, mi.outbound_heading, hdg_cmd)
    # Near the start, hold the last heading and fly the position error in heading axes.
    e_n, e_e = -north, -east
    along = ch * e_n + sh * e_e
    cross = -sh * e_n + ch * e_e
    v_lim = gd.position_speed_max
    v_cmd = jnp.where(low, jnp.clip(gd.position_gain * along, -v_lim, v_lim), v_cmd)
    vy_cmd = jnp.where(low, jnp.clip(gd.position_gain * cross, -v_lim, v_lim), 0.0)

    # ---------------- outer loops ----------------
    nac_heli = g.technique.helicopter_technique_nacelle
    w_air = jnp.clip((nac_heli - nac) / nac_heli, 0.0, 1.0)
    e_v = jnp.where(
        ph >= P.HOVER_OVER_THE_START,
        v_cmd - u_h,
        v_cmd - jnp.where(cas > gd.airspeed_feedback_min, cas, u_h),
    )
    e_hd = hdot_cmd - hdot
    # Thrust lever: climb rate (helicopter) blended with speed (airplane).
    lever_rate = (1.0 - w_air) * lv.climb_rate_integral_gain * e_hd + (
        w_air * lv.speed_integral_gain * e_v
    )
    lever_int = jnp.clip(ps.lever_int + dt * lever_rate, 0.0, 1.0)
    lever = lever_int + (1.0 - w_air) * lv.climb_rate_gain * e_hd + w_air * lv.speed_gain * e_v
    # Power stays on in helicopter-mode flight (the governor then holds the rotor speed; at the
    # lower stop a descending rotor overspeeds); idle on the ground.
    floor = jnp.where(ph == P.TAKE_OFF_AND_HOVER, 0.0, lv.helicopter_floor * (1.0 - w_air))
    # On the ground the lever comes down at a steady rate from where it held the descent.
    lever_down = jnp.maximum(ps.lever_int - dt * lv.landed_rate, 0.0)
    lever = jnp.where(ph == P.LANDED, lever_down, jnp.clip(lever, floor, 1.0))
    lever_int = jnp.where(ph == P.LANDED, lever_down, lever_int)
    # Pitch attitude: speed (helicopter, nose down to speed up) blended with climb rate
    # (airplane).
    th_rate = (1.0 - w_air) * (-pt.speed_integral_gain) * e_v + (
        w_air * pt.climb_rate_integral_gain * e_hd
    )
    # Below helicopter mode the nose goes no lower than the converted trim attitudes need.
    th_min = jnp.where(
        nac < pt.converted_below_nacelle, pt.theta_min_converted, pt.theta_min_helicopter
    )
    theta_int = jnp.clip(ps.theta_int + dt * th_rate, th_min, pt.theta_max)
    theta_cmd = (
        theta_int + (1.0 - w_air) * (-pt.speed_gain) * e_v + w_air * pt.climb_rate_gain * e_hd
    )
    theta_cmd = jnp.clip(theta_cmd, th_min, pt.theta_max)
    # The descent is flown near level, the speed loop still holding the position over the pad.
    band = pt.landing_theta_band
    theta_cmd = jnp.where(ph >= P.DESCEND_AND_LAND, jnp.clip(theta_cmd, -band, band), theta_cmd)
    # Bank: coordinated turn at speed, lateral velocity near hover.
    fast = jnp.clip((cas - bk.coordination_start) / bk.coordination_blend, 0.0, 1.0)
    e_psi = _wrap(hdg_cmd - psi)
    turn = jnp.clip(bk.heading_gain * e_psi, -mi.turn_rate, mi.turn_rate)
    phi_turn = jnp.arctan(jnp.maximum(cas, bk.coordination_speed_min) * turn / U.G0)
    phi_hover = jnp.clip(
        bk.lateral_velocity_gain * (vy_cmd - v_h), -bk.hover_bank_max, bk.hover_bank_max
    )
    phi_cmd = fast * phi_turn + (1.0 - fast) * phi_hover
    phi_cmd = jnp.clip(phi_cmd, -bk.bank_max, bk.bank_max)

    # ---------------- inner loops (stick, pedals) ----------------
    e_th, e_ph = theta_cmd - theta, phi_cmd - phi
    sth, sph = k["att_per_stick"][0], k["att_per_stick"][1]
    if m.scas:
        # The SCAS holds attitude: stick in proportion to the attitude error, slow trim-out. At
        # speed the SCAS's roll is a rate command that holds the bank with the stick centred:
        # the stick then flies the bank error in units of its roll rate, without a trim-out
        # (a second integrator on the bank would make the loop oscillate).
        sc = g.scas_pilot
        lon_int = ps.lon_int + dt * (-sc.attitude_integral_gain * e_th / sth)
        lat_int = ps.lat_int + dt * (1.0 - fast) * sc.attitude_integral_gain * e_ph / sph
        lon = lon_int - sc.attitude_gain * e_th / sth
        lat_gain = (1.0 - fast) * sc.attitude_gain / sph + (
            fast * sc.bank_rate_gain / k["roll_rate_per_stick"]
        )
        lat = lat_int + lat_gain * e_ph
        yaw_rate = jnp.clip(sc.heading_gain * e_psi, -sc.yaw_rate_max, sc.yaw_rate_max)
        pedal = (1.0 - fast) * yaw_rate / k["yaw_rate_per_pedal"]
    else:
        # The pilot closes the attitude loops with rate damping.
        sa = g.sas_pilot
        lon_int = ps.lon_int + dt * (-sa.pitch_integral_gain * e_th)
        lat_int = ps.lat_int + dt * (sa.roll_integral_gain * e_ph)
        lon = lon_int - sa.pitch_gain * e_th + sa.pitch_rate_gain * q
        lat = lat_int + sa.roll_gain * e_ph - sa.roll_rate_gain * p
        pedal = (1.0 - fast) * (sa.heading_gain * e_psi - sa.yaw_rate_gain * r) - (
            fast * sa.lateral_accel_gain * ay
        )
    lon_int = jnp.clip(lon_int, -1.0, 1.0)
    lat_int = jnp.clip(lat_int, -1.0, 1.0)
    on_ground = ph == P.LANDED
    gear_up = (ph >= P.CONVERT_TO_AIRPLANE) & (ph <= P.RECONVERT_TO_60_DEG)
    c = Controls(
        long_stick=jnp.clip(lon, -1.0, 1.0).astype(f),
        lat_stick=jnp.clip(lat, -1.0, 1.0).astype(f),
        pedal=jnp.clip(pedal, -1.0, 1.0).astype(f),
        collective=lever.astype(f),
        nacelle=nac,
        flap=jnp.where(nac > cf.flap_down_nacelle, cf.flap_down, 0.0).astype(f),
        gear=jnp.where(gear_up, 0.0, 1.0).astype(f),
        brake=jnp.where(
            on_ground | (ph == P.TAKE_OFF_AND_HOVER) & (h < cf.brake_release_height), 1.0, 0.0
        ).astype(f),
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


DEMO_COLUMNS = [("phase", "mission phase (xv15gym.demo.Phase)"), *PILOT_COLUMNS]


def pilot_initial(x0: State, c0: Controls) -> PilotState:
    """The scripted pilot before take-off: its integrators at the controls ``c0`` and the
    sensed pitch attitude of ``x0``, heading command north."""
    f = x0.vel_body.dtype
    z = jnp.zeros((), f)
    return PilotState(
        phase=jnp.asarray(Phase.TAKE_OFF_AND_HOVER, jnp.int32),
        phase_time=z,
        lever_int=jnp.asarray(c0.collective, f),
        theta_int=jnp.asarray(x0.sensors[SENSORS.index["theta"]], f),
        lon_int=jnp.asarray(c0.long_stick, f),
        lat_int=jnp.asarray(c0.lat_stick, f),
        switch=z,
        press_timer=z,
        heading_cmd=z,
    )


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
    from xv15gym.simulate import hold_row, log_row, pilot_row

    config = SimConfig() if config is None else config
    dt = config.dt
    f = x0.vel_body.dtype
    ps0 = pilot_initial(x0, c0)

    def advance(carry):
        x, ps, k, dead, wow = carry
        k, sub = jax.random.split(k)
        ps, c = pilot(ps, x, wow, consts, mission, dt)
        xn, info = step(params, x, c, env, sub, config)
        dead = dead | info.diverged
        xn = jax.tree_util.tree_map(lambda a, b: jnp.where(dead, a, b), x, xn)
        o = info.outputs
        row = log_row(params, xn, info, c, dead)
        row.update(phase=ps.phase, **pilot_row(xn, info, c))
        return (xn, ps, k, dead, o.weight_on_wheels), row

    def body(carry, _):
        state, last = carry
        state, row = advance(state)
        row = hold_row(state[3], last, row)
        return (state, row), row

    # The row held where the flight diverges is the last good one; a flight that diverges at
    # its first step never had one (its start is bad), and logs zeros there, never NaN.
    carry0 = (x0, ps0, key, jnp.asarray(False), jnp.ones((), f))
    shapes = jax.eval_shape(lambda c: advance(c)[1], carry0)
    zeros = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    ((xf, *_), _), logs = jax.lax.scan(body, (carry0, zeros), None, length=n_steps)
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
    low = logs["height_agl_ft"] > cor["judged_above_agl_ft"]
    first(airborne & (cas < vmin) & low, "below corridor", cas, vmin)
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
        logs["power_shp"] > logs["power_available_shp"] * lim["power_available_factor_max"],
        "engine power",
        logs["power_shp"],
        logs["power_available_shp"],
    )
    first(logs["diverged"] > 0.5, "simulation diverged", logs["diverged"], 0.0)
    td, lim_td = touchdown(logs), env_data["touchdown"]
    if td is not None:
        for what, key in _TOUCHDOWN_LIMITS:
            limit = lim_td[f"{key}_max"]
            if td[key] > limit:
                out.append(
                    {
                        "what": f"touchdown {what}",
                        "time_s": td["time_s"],
                        "value": td[key],
                        "limit": limit,
                    }
                )
    return out


# The touchdown's figures judged against envelope.toml [touchdown] ({key}_max).
_TOUCHDOWN_LIMITS = (
    ("sink rate", "sink_rate_fpm"),
    ("ground speed", "ground_speed_kt"),
    ("yaw rate", "yaw_rate_deg_s"),
    ("bank", "bank_deg"),
    ("distance from the start", "distance_from_start_m"),
)


def touchdown(logs: dict) -> dict | None:
    """The touchdown, the first frame on the wheels at the end of the descent (None if the
    flight never landed): sink rate and ground speed over the last frame in the air, yaw rate
    and bank (magnitudes), distance from the start (the pad)."""
    idx = np.nonzero(np.asarray(logs["phase"]) == Phase.LANDED)[0]
    if not idx.size:
        return None
    i = int(idx[0])
    j = max(i - 1, 0)
    n, e = logs["north_m"], logs["east_m"]
    ground = np.hypot(n[i] - n[j], e[i] - e[j])
    return {
        "time_s": float(logs["time_s"][i]),
        "sink_rate_fpm": float(-logs["vertical_speed_fpm"][j]),
        "ground_speed_kt": float(ground / FRAME_S / U.KT),
        "yaw_rate_deg_s": float(abs(logs["r_deg_s"][i])),
        "bank_deg": float(abs(logs["phi_deg"][i])),
        "distance_from_start_m": float(np.hypot(n[i], e[i])),
    }


def stick_activity(logs: dict, key: str = "long_stick", dt: float = FRAME_S) -> dict:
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
    landed = np.nonzero(ph == Phase.LANDED)[0]
    if landed.size:
        end = min(len(ph), int(landed[0] + mission.pilot.mission.landed_hold / FRAME_S))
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
    landed = bool(np.any(ph == Phase.LANDED))
    dist = float(np.hypot(logs["north_m"][-1], logs["east_m"][-1]))
    return {
        "scas_on": bool(mission.scas),
        "completed": landed and not np.any(logs["diverged"] > 0.5),
        "landed": landed,
        "landing_distance_from_start_m": round(dist, 1),
        "touchdown": _rounded(touchdown(logs)),
        "flight_time_s": round(float(logs["time_s"][-1]), 1),
        "max_altitude_ft": round(float(np.max(logs["altitude_ft"])), 0),
        "max_cas_kt": round(float(np.max(logs["cas_kt"])), 1),
        "max_distance_from_start_m": round(
            float(np.max(np.hypot(logs["north_m"], logs["east_m"]))), 0
        ),
        "nacelle_history": hist,
        "phases_reached": [Phase(i).label for i in sorted(set(int(v) for v in ph))],
        "envelope_exceedances": exceed,
        "long_stick_activity": stick_activity(logs, "long_stick"),
        "schedule_clamped": bool(np.any(logs["schedule_clamped"] > 0.5)),
    }


def _rounded(d: dict | None, digits: int = 2) -> dict | None:
    return None if d is None else {k: round(v, digits) for k, v in d.items()}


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
    _savefig(fig, paths[-1])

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
    _savefig(fig, paths[-1])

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
        _savefig(fig, paths[-1])
    return [str(p) for p in paths]


def _savefig(fig, path: Path) -> None:
    """Save and close a figure; the file is written atomically (whole or absent)."""
    import matplotlib.pyplot as plt

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)


def write_log(path: Path, logs: dict) -> list[str]:
    """CSV with the documented columns (simulate.LOG_COLUMNS + DEMO_COLUMNS), written
    atomically (an interrupted write leaves no truncated log); returns the columns."""
    from xv15gym.simulate import LOG_COLUMNS, write_csv

    cols = [c for c, _ in LOG_COLUMNS] + [c for c, _ in DEMO_COLUMNS]
    with atomic_path(path) as tmp:
        write_csv(tmp, logs, cols)
    return cols


def write_outputs(out: Path, logs: dict, cmp_logs: dict | None) -> dict:
    """Write the demo's files into ``out``: the log and its column list, the comparison log,
    the figures (when matplotlib is installed). Each file is written atomically, so an
    interrupted run leaves whole files or none. Returns the summary's ``log``, ``figures`` and
    ``files`` (every file written, in order)."""
    from xv15gym.simulate import LOG_COLUMNS

    progress().phase("log and figures")
    cols = write_log(out / "flight.csv", logs)
    doc = dict(LOG_COLUMNS + DEMO_COLUMNS)
    write_text(out / "flight_columns.txt", "\n".join(f"{c}: {doc[c]}" for c in cols) + "\n")
    files = [str(out / "flight.csv"), str(out / "flight_columns.txt")]
    if cmp_logs is not None:
        write_log(out / "flight_compare.csv", cmp_logs)
        files.append(str(out / "flight_compare.csv"))
    try:
        figures = _figures(out, logs, cmp_logs)
    except ImportError:
        figures = []
    return {"figures": figures, "log": files[0], "files": files + figures}


def run_flight(mission: Mission, seed: int = 0, prepared=None):
    """Fly the mission (one jitted scan) from the prepared start; return (cropped logs, prepared
    inputs). Compiled ahead of the flight, so that the command's progress tells the compile
    (seconds to a minute, cached across runs) from the flight itself."""
    from xv15gym.model.types import calm_environment

    report = progress()
    label = "SCAS on" if mission.scas else "SAS only"
    if prepared is None:
        report.phase("start: the trim library's hover on the ground, the FCC's gain table")
    pf, x0, c0, k = prepared if prepared is not None else prepare(mission)
    n = int(round(mission.pilot.mission.duration / FRAME_S))
    fn = jax.jit(fly_demo, static_argnames=("mission", "n_steps", "config"))
    consts = {a: (jnp.asarray(v) if isinstance(v, np.ndarray) else v) for a, v in k.items()}
    args = (pf, x0, c0, calm_environment(), jax.random.PRNGKey(seed))
    report.phase(f"flight, {label}: compile")
    flight = fn.lower(*args, mission=mission, consts=consts, n_steps=n).compile()
    report.phase(f"flight, {label}: fly {n * FRAME_S:g} s")
    _, logs = flight(*args, consts=consts)
    return crop(jax.tree_util.tree_map(np.asarray, logs), mission), (pf, x0, c0, k)


def _with_scas(prep, on: bool):
    """The prepared inputs with the SCAS switch set (FCC states re-synchronised)."""
    pf, x0, c0, k = prep
    c = replace(c0, scas=jnp.full((), 1.0 if on else 0.0, jnp.float32))
    return pf, replace(x0, fcc=fcc_initial(pf.fcc, x0, c)), c, k


def run_demo(out: Path, compare: bool = True, scas: bool = True, view: bool = False) -> dict:
    """``xv15 demo``: fly, check the envelope, write the log and figures, return the summary.

    Raises:
        OutputError: when ``out`` cannot be written (checked before the flight).
    """
    import time

    from xv15gym.model.fcc import warn_clamped_once

    out = writable_dir(out)
    t0 = time.perf_counter()
    mission = Mission(scas=scas)
    logs, prep = run_flight(mission)
    env_data = load_envelope()
    exceed = check_envelope(logs, env_data)
    summ = summarise(logs, mission, exceed)
    warn_clamped_once(summ["schedule_clamped"])
    cmp_logs = None
    if compare:
        m2 = replace(mission, scas=not scas)
        cmp_logs, _ = run_flight(m2, prepared=_with_scas(prep, not scas))
        s2 = summarise(cmp_logs, m2, check_envelope(cmp_logs, env_data))
        summ["comparison"] = {
            "scas_on": s2["scas_on"],
            "completed": s2["completed"],
            "landing_distance_from_start_m": s2["landing_distance_from_start_m"],
            "long_stick_activity": s2["long_stick_activity"],
            "envelope_exceedances": s2["envelope_exceedances"],
        }
    summ.update(write_outputs(out, logs, cmp_logs))
    summ["wall_s"] = round(time.perf_counter() - t0, 1)
    if view:
        _view(logs)
    return summ


def _view(logs: dict) -> None:
    """A simple live replay window (matplotlib) where a display exists; without one a notice on
    stderr (stdout carries only the command's JSON result)."""
    import os

    if not os.environ.get("DISPLAY") and os.name != "nt":
        print("xv15 demo --view: no display; figures are in the output folder", file=sys.stderr)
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
