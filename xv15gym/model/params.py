"""Aircraft parameters: load ``xv15.toml`` and the GTRS/rotor CSV tables, convert to SI once.

The loader is strict: an unknown key, a missing key or a non-finite number is an error that names
the file, section and key (:class:`DataError`). Everything derived (mass from weight, disc area,
solidity, Lock number, stations relative to the reference CG, section polar fits, uniform-grid
tables) is computed here and never stored in a data file. Nothing is read at import time.

Axes of GTRS tables are converted to SI as well (angles in rad, speeds in m/s), so the model looks
tables up with SI arguments. :func:`data_files` lists every file the loader reads (what the
generated gain table and trim library fingerprint).
"""

from __future__ import annotations

import csv
import hashlib
import math
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from xv15gym.model import units as U
from xv15gym.model.pytree import pytree_dataclass, static_field
from xv15gym.model.tables import Table, make_merged_table, make_table

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
DEFAULT_AIRCRAFT = DATA_DIR / "xv15.toml"
# The tables the loader reads, relative to the aircraft file's folder: the GTRS tables by role,
# the blade mass distribution, and the blade twist, chord and polar files that the aircraft file
# names under these [rotor] keys. :func:`data_files` lists them all; the other CSVs in gtrs/ and
# rotor/ are reference data that nothing reads.
GTRS_FILES = {
    "wing_pylon": "gtrs/wing_pylon.csv",
    "horizontal_tail": "gtrs/horizontal_tail.csv",
    "rotor_wake_at_tail": "gtrs/rotor_wake_at_tail.csv",
    "vertical_tail": "gtrs/vertical_tail.csv",
    "fuselage": "gtrs/fuselage.csv",
    "controls": "gtrs/controls.csv",
}
BLADE_STRUCTURE_FILE = "rotor/xv15_metal_blade_structure.csv"
ROTOR_FILE_KEYS = ("twist_file", "chord_file", "polar_file")

Array = jnp.ndarray


class DataError(ValueError):
    """A data file is missing, malformed, incomplete or holds an invalid value."""


# ----------------------------------------------------------------------------------------------
# Schema: section -> key -> SI factor (float), or a type for non-numeric keys.
# ----------------------------------------------------------------------------------------------
_META_KEYS = {"source", "estimate_basis", "notes"}

SCHEMA: dict[str, dict[str, Any]] = {
    "mass": {
        "gross_weight_lb": U.LBF,
        "cg_fs_in": U.IN,
        "cg_wl_in": U.IN,
        "cg_bl_in": U.IN,
        "ixx_slugft2": U.SLUGFT2,
        "iyy_slugft2": U.SLUGFT2,
        "izz_slugft2": U.SLUGFT2,
        "ixz_slugft2": U.SLUGFT2,
        "inertia_reference_nacelle_deg": U.DEG,
        "pylon_weight_lb": U.LBF,
        "pylon_cg_fs_in": U.IN,
        "pylon_cg_wl_in": U.IN,
        "pylon_radius_of_gyration_ft": U.FT,
    },
    "rotor": {
        "radius_ft": U.FT,
        "blade_count": int,
        "root_cutout_r_R": 1.0,
        "precone_deg": U.DEG,
        "delta3_deg": U.DEG,
        "hub_spring_inlb_per_deg": U.INLBF / U.DEG,
        "blade_flap_inertia_slugft2": U.SLUGFT2,
        "coning_frequency_per_rev": 1.0,
        "polar_inertia_slugft2": U.SLUGFT2,
        "tip_loss_r_R": 1.0,
        "compressibility_mach_cap": 1.0,
        "right_rotor_ccw_from_above": int,
        "twist_file": str,
        "chord_file": str,
        "chord_source_id": str,
        "polar_file": str,
    },
    "hub": {
        "pivot_fs_in": U.IN,
        "pivot_bl_in": U.IN,
        "pivot_wl_in": U.IN,
        "mast_length_ft": U.FT,
    },
    "wing": {
        "area_ft2": U.FT2,
        "chord_ft": U.FT,
        "span_ft": U.FT,
        "ac_fs_in": U.IN,
        "ac_wl_in": U.IN,
        "panel_span_fraction": 1.0,
        "nacelle_half_width_ft": U.FT,
        "spinner_drag_area_ft2": U.FT2,
        "spinner_drag_area_airplane_ft2": U.FT2,
        "immersed_load_factor": 1.0,
        "immersed_load_factor_per_flap_deg": 1.0 / U.DEG,
    },
    "htail": {
        "ac_fs_in": U.IN,
        "ac_wl_in": U.IN,
        "area_ft2": U.FT2,
        "chord_ft": U.FT,
        "incidence_deg": U.DEG,
    },
    "vtail": {
        "ac_fs_in": U.IN,
        "ac_bl_in": U.IN,
        "ac_wl_in": U.IN,
        "area_each_ft2": U.FT2,
    },
    "fuselage": {"ref_fs_in": U.IN, "ref_wl_in": U.IN},
    "controls": {
        "long_stick_travel_in": U.IN,
        "long_stick_neutral_in": U.IN,
        "lat_stick_travel_in": U.IN,
        "pedal_travel_in": U.IN,
        "collective_stick_travel_in": U.IN,
        "elevator_gearing_deg_per_in": U.DEG / U.IN,
        "elevator_limit_deg": U.DEG,
        "long_cyclic_limit_deg": U.DEG,
        "aileron_gearing_deg_per_in": U.DEG / U.IN,
        "aileron_limit_deg": U.DEG,
        "rudder_gearing_deg_per_in": U.DEG / U.IN,
        "rudder_limit_deg": U.DEG,
        "flap_settings_deg": (list, U.DEG),
        "flaperon_per_flap": 1.0,
        "rigging": str,
    },
    "engine": {
        "count": int,
        "contingency_power_shp": U.SHP,
        "max_continuous_power_shp": U.SHP,
        "time_constant_s": 1.0,
        "pla_idle_deg": U.DEG,
        "pla_max_deg": U.DEG,
        "idle_power_fraction": 1.0,
        "power_lapse_density_exponent": 1.0,
        "exhaust_thrust_lb_per_shp": U.LBF / U.SHP,
    },
    "drivetrain": {
        "rpm_helicopter": U.RPM,
        "rpm_airplane": U.RPM,
        "airplane_rpm_below_nacelle_deg": U.DEG,
        "drive_inertia_slugft2": U.SLUGFT2,
        "governor_kp_deg_per_rpm": U.DEG / U.RPM,
        "governor_ki_deg_per_rpm_s": U.DEG / U.RPM,
        "governor_authority_deg": U.DEG,
    },
    "actuators": {
        "swashplate_time_constant_s": 1.0,
        "surface_time_constant_s": 1.0,
        "flap_rate_deg_s": U.DEG,
        "gear_transit_s": 1.0,
        "nacelle_max_deg": U.DEG,
        "command_follow_rate_per_s": 1.0,
    },
    "sensors": {
        "attitude_time_constant_s": 1.0,
        "rate_time_constant_s": 1.0,
        "accel_time_constant_s": 1.0,
        "airspeed_time_constant_s": 1.0,
        "altitude_time_constant_s": 1.0,
    },
    "gear": {
        "nose_fs_in": U.IN,
        "nose_wl_in": U.IN,
        "main_fs_in": U.IN,
        "main_bl_in": U.IN,
        "main_wl_in": U.IN,
        "stroke_ft": U.FT,
        "static_deflection_ft": U.FT,
        "damping_ratio": 1.0,
        "rolling_friction": 1.0,
        "braking_friction": 1.0,
        "side_friction": 1.0,
        "friction_speed_ft_s": U.FT,
        "drag_area_ft2": U.FT2,
    },
    "environment": {
        "origin_latitude_deg": U.DEG,
        "origin_longitude_deg": U.DEG,
        "origin_altitude_ft": U.FT,
    },
}


def _check_toml(
    path: Path, raw: dict[str, Any], schema: dict[str, dict[str, Any]] | None = None
) -> dict[str, dict[str, Any]]:
    """Validate sections and keys against ``schema`` (default: the aircraft file's); return SI
    values per section."""
    schema = SCHEMA if schema is None else schema
    unknown_sections = sorted(set(raw) - set(schema))
    if unknown_sections:
        raise DataError(f"{path}: unknown section(s) {unknown_sections}")
    out: dict[str, dict[str, Any]] = {}
    for section, spec in schema.items():
        if section not in raw:
            raise DataError(f"{path}: missing section [{section}]")
        sec = raw[section]
        if not isinstance(sec.get("source", None), str) or not sec["source"].strip():
            raise DataError(f"{path}: [{section}] must name its source in 'source'")
        keys = set(sec) - _META_KEYS
        unknown = sorted(keys - set(spec))
        if unknown:
            raise DataError(f"{path}: [{section}] unknown key(s) {unknown}")
        missing = sorted(set(spec) - keys)
        if missing:
            raise DataError(f"{path}: [{section}] missing key(s) {missing}")
        basis = sec.get("estimate_basis", {})
        stray = sorted(set(basis) - set(spec))
        if stray:
            raise DataError(f"{path}: [{section}.estimate_basis] names unknown key(s) {stray}")
        vals: dict[str, Any] = {}
        for key, kind in spec.items():
            v = sec[key]
            where = f"{path}: [{section}] {key}"
            if kind is str:
                if not isinstance(v, str):
                    raise DataError(f"{where} must be a string, got {v!r}")
                vals[key] = v
            elif kind is int:
                if isinstance(v, bool) or not isinstance(v, int):
                    raise DataError(f"{where} must be an integer, got {v!r}")
                vals[key] = v
            elif isinstance(kind, tuple):
                if not isinstance(v, list) or not v:
                    raise DataError(f"{where} must be a non-empty list, got {v!r}")
                arr = np.asarray([_finite(where, x) for x in v], dtype=np.float64)
                vals[key] = arr * kind[1]
            else:
                vals[key] = _finite(where, v) * kind
        out[section] = vals
    return out


def data_files(path: str | Path | None = None) -> tuple[str, ...]:
    """The files :func:`load_params` reads for the aircraft file ``path`` (default: the bundled
    one), relative to its folder: the aircraft file itself, the GTRS tables, the blade files its
    [rotor] section names and the blade mass distribution.

    Raises:
        DataError: when the aircraft file is missing or malformed, or a [rotor] file key is not
            a string.
    """
    path = Path(path) if path is not None else DEFAULT_AIRCRAFT
    rotor = read_toml(path, "aircraft data file").get("rotor", {})
    blade = []
    for key in ROTOR_FILE_KEYS:
        name = rotor.get(key) if isinstance(rotor, dict) else None
        if not isinstance(name, str):
            raise DataError(f"{path}: [rotor] {key} must be a string, got {name!r}")
        blade.append(name)
    return (path.name, *GTRS_FILES.values(), *blade, BLADE_STRUCTURE_FILE)


def files_fingerprint(data_dir: Path, names: Sequence[str]) -> str:
    """SHA-256 over the files ``names`` under ``data_dir`` (relative names and contents, in the
    given order; a name may be a glob pattern, its matches taken in sorted order): what a
    generated artefact (the gain table, the trim library) records of the data it was made from.

    Raises:
        DataError: when a name matches no file.
    """
    h = hashlib.sha256()
    for pattern in names:
        files = sorted(Path(data_dir).glob(pattern))
        if not files:
            raise DataError(f"{Path(data_dir) / pattern}: data file not found")
        for f in files:
            h.update(f.relative_to(data_dir).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def check_provenance_record(
    artefact: Path,
    record_path: Path,
    artefact_key: str,
    data_sha256: Callable[[], str],
    what: str,
    data_changed: str,
    regenerate: str,
) -> dict:
    """The provenance record of a generated artefact (the gain table, the trim library), checked
    against the artefact's bytes (``record[artefact_key]``) and the data fingerprint it was made
    from (``record["data_sha256"]`` against ``data_sha256()``, computed last).

    Args:
        what: the artefact's name in the messages ("FCC gain table").
        data_changed: what a stale record means ("the aircraft data files changed since ...").
        regenerate: the advice that ends each message ("run `xv15 design`").

    Raises:
        DataError: naming the file when the record or the artefact is missing, the record is
            malformed, it does not describe this artefact (edited by hand?), or the data have
            changed since (stale).
    """
    import json

    artefact, record_path = Path(artefact), Path(record_path)
    if not record_path.is_file():
        raise DataError(f"{record_path}: provenance record of the {what} not found ({regenerate})")
    try:
        rec = json.loads(record_path.read_text(encoding="utf-8"))
        want_artefact, want_data = rec[artefact_key], rec["data_sha256"]
    except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise DataError(f"{record_path}: malformed provenance record ({exc})") from exc
    if not artefact.is_file():
        raise DataError(f"{artefact}: {what} not found ({regenerate})")
    if hashlib.sha256(artefact.read_bytes()).hexdigest() != want_artefact:
        raise DataError(
            f"{artefact}: the {what} does not match its provenance record {record_path} "
            f"(edited by hand?); {regenerate}"
        )
    if data_sha256() != want_data:
        raise DataError(f"{artefact}: the {what} is stale: {data_changed}; {regenerate}")
    return rec


def read_toml(path: Path, what: str = "data file") -> dict[str, Any]:
    """The raw content of a TOML data file; DataError naming it when missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: {what} not found")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: malformed TOML ({exc})") from exc


def load_toml(
    path: Path, schema: dict[str, dict[str, Any]], what: str = "data file"
) -> dict[str, dict[str, Any]]:
    """A TOML data file validated against ``schema`` (sections, keys, units; see SCHEMA)."""
    return _check_toml(Path(path), read_toml(path, what), schema)


def _finite(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise DataError(f"{where} must be a number, got {v!r}")
    if not math.isfinite(v):
        raise DataError(f"{where} is not finite ({v!r})")
    return float(v)


# ----------------------------------------------------------------------------------------------
# CSV tables
# ----------------------------------------------------------------------------------------------
def _read_csv(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        raise DataError(f"{path}: data file not found")
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DataError(f"{path}: cannot read CSV ({exc})") from exc
    if not rows:
        raise DataError(f"{path}: no rows")
    return rows


def _num(path: Path, what: str, s: str) -> float:
    try:
        v = float(s)
    except ValueError as exc:
        raise DataError(f"{path}: {what}: not a number: {s!r}") from exc
    if not math.isfinite(v):
        raise DataError(f"{path}: {what}: not finite: {s!r}")
    return v


_FLAP_CODES = {"0/0": 0.0, "20/12.5": 20.0, "40/25": 40.0, "75/47": 75.0}


def _bp_number(s: str) -> float:
    """Parse a printed breakpoint: '0-60' -> 60 (upper end), '> 140' -> 140, '+/-5' -> 5."""
    t = s.replace(" ", "").replace("+/-", "").replace(">=", "").replace("<=", "")
    t = t.replace(">", "").replace("<", "")
    if t in _FLAP_CODES:
        return _FLAP_CODES[t]
    if "-" in t[1:]:
        t = t[1:].split("-", 1)[1] if t.startswith("-") else t.split("-", 1)[1]
    return float(t)


def _grid(
    path: Path,
    rows: list[dict[str, str]],
    table: str,
    axes: Sequence[tuple[str, Callable[[str], list[float]]]],
    *,
    select: Callable[[dict[str, str]], bool] = lambda r: True,
    skip_empty: bool = False,
) -> tuple[list[np.ndarray], np.ndarray]:
    """Collect one printed table into (breakpoints per axis, values array).

    ``axes`` gives, per axis, the CSV column and a parser from the printed string to one or more
    breakpoints (a printed band such as '0 & 4' maps to both ends). Cells with an empty status
    ('not defined', 'source dash', ...) are dropped when ``skip_empty`` (1-D tables only) and are
    an error otherwise.
    """
    cells: dict[tuple[float, ...], float] = {}
    for r in rows:
        if r["table"] != table or not select(r):
            continue
        if r["value"].strip() == "":
            if skip_empty:
                continue
            raise DataError(f"{path}: table {table}: empty cell ({r['status']}) at {r}")
        v = _num(path, f"table {table}", r["value"])
        keys = [parse(r[col]) for col, parse in axes]
        for combo in np.array(np.meshgrid(*keys, indexing="ij")).reshape(len(axes), -1).T:
            cells[tuple(float(x) for x in combo)] = v
    if not cells:
        raise DataError(f"{path}: table {table} not found")
    bps = [np.array(sorted({k[i] for k in cells})) for i in range(len(axes))]
    vals = np.full([len(b) for b in bps], np.nan)
    for k, v in cells.items():
        vals[tuple(int(np.searchsorted(b, x)) for b, x in zip(bps, k, strict=True))] = v
    if np.isnan(vals).any():
        raise DataError(f"{path}: table {table}: grid is incomplete ({np.isnan(vals).sum()} holes)")
    return bps, vals


def _one(s: str) -> list[float]:
    return [_bp_number(s)]


def _band(s: str) -> list[float]:
    """Printed bands: '0 & 4' -> [0, 4]; '20 - 50' -> [20, 50]; '>50' -> [51]."""
    t = s.replace(" ", "")
    if "&" in t:
        return [float(x) for x in t.split("&")]
    if t.startswith(">="):
        return [float(t[2:])]
    if t.startswith("<="):
        return [float(t[2:])]
    if t.startswith(">"):
        return [float(t[1:]) + 1.0]
    if "-" in t[1:]:
        a, b = (
            t.split("-")
            if not t.startswith("-")
            else ("-" + t[1:].split("-")[0], t[1:].split("-")[1])
        )
        return [float(a), float(b)]
    return [float(t)]


def _flaps_shared(s: str) -> list[float]:
    """'20/12.5, 40/25, 75/47' (one printed column for the flapped settings) -> [20, 40, 75]."""
    return [_FLAP_CODES[x.strip()] for x in s.split(",")]


def _mast_list(s: str) -> list[float]:
    return [float(x) for x in s.replace(" ", "").split(",")]


def _table(bps: list[np.ndarray], vals: np.ndarray, factors: Sequence[float], dtype) -> Table:
    """Table from printed breakpoints, with axes scaled to SI by ``factors``."""
    return make_table(bps, vals, dtype=dtype, scale=factors)


def _angle_full_range(
    bps: np.ndarray, vals: np.ndarray, axis: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Make a table over alpha cover exactly -180..180 deg (hold the end values)."""
    b = bps
    v = np.moveaxis(vals, axis, 0)
    if b[0] > -180.0:
        b = np.concatenate([[-180.0], b])
        v = np.concatenate([v[:1], v], axis=0)
    if b[-1] < 180.0:
        b = np.concatenate([b, [180.0]])
        v = np.concatenate([v, v[-1:]], axis=0)
    return b, np.moveaxis(v, 0, axis)


# ----------------------------------------------------------------------------------------------
# Parameter pytrees (SI)
# ----------------------------------------------------------------------------------------------
@pytree_dataclass
class RotorParams:
    """One proprotor (the right one; the left is its mirror image). SI units."""

    radius: Array
    n_blades: int = static_field()
    r: Array = None  # (N,) r/R of the radial stations
    dr: Array = None  # (N,) annulus widths, r/R
    lift_weight: Array = None  # (N,) tip-loss weight on lift
    chord: Array = None  # (N,) m
    twist: Array = None  # (N,) rad, zero at 0.75R
    cl_alpha: Array = None  # (N,) 1/rad at M=0
    alpha0: Array = None  # (N,) rad
    alpha_stall: Array = None  # (N,) rad, |alpha - alpha0| where the linear range ends
    cd0: Array = None  # (N,)
    cd1: Array = None  # (N,) 1/rad
    cd2: Array = None  # (N,) 1/rad^2
    precone: Array = None
    tan_delta3: Array = None
    hub_spring: Array = None  # N m / rad
    blade_inertia: Array = None  # kg m^2 (flap)
    blade_first_moment: Array = None  # kg m
    coning_nu2: Array = None  # (coning frequency / Omega)^2
    polar_inertia: Array = None  # kg m^2 per rotor
    mach_cap: Array = None
    ccw_sign: Array = None  # +1: right rotor counter-clockwise seen from above


@pytree_dataclass
class Params:
    """All aircraft parameters in SI; a pytree so ``vmap`` over params randomises the aircraft."""

    # mass and geometry (structure-frame vectors: x fwd, y right, z down, origin at FS/BL/WL 0)
    mass: Array
    inertia_ref: Array  # (3, 3) about the reference CG, at the reference nacelle angle
    cg_ref: Array  # (3,)
    inertia_ref_nacelle: Array
    pylon_mass: Array  # both pylons
    pylon_cg_ref: Array  # (3,) right pylon, at the reference nacelle angle
    pylon_gyration: Array  # radius of gyration of each pylon about its CG, normal to the mast
    pivot: Array  # (3,) right conversion pivot
    mast_length: Array
    rotor: RotorParams
    # wing
    wing_area: Array
    wing_chord: Array
    wing_span: Array
    wing_ac: Array  # (3,) reference point on the centreline
    wing_panel_eta: Array
    nacelle_half_width: Array
    spinner_area: Array
    spinner_area_airplane: Array
    k_fw0: Array  # wake-immersed load factor at zero flap
    k_fw_flap: Array  # its change per rad of flap
    # tails and fuselage
    htail_ac: Array
    htail_area: Array
    htail_chord: Array
    htail_incidence: Array
    vtail_ac: Array  # (3,) right fin
    vtail_area: Array  # each
    fuselage_ref: Array
    # controls
    long_stick_travel: Array
    long_stick_neutral: Array
    lat_stick_travel: Array
    pedal_travel: Array
    collective_travel: Array
    elevator_gearing: Array
    elevator_limit: Array
    long_cyclic_limit: Array
    aileron_gearing: Array
    aileron_limit: Array
    rudder_gearing: Array
    rudder_limit: Array
    flap_settings: Array
    flaperon_per_flap: Array
    # engines and drive
    n_engines: int = static_field()
    power_max: Array = None  # W each (contingency, sea level)
    power_mcp: Array = None
    engine_tau: Array = None
    pla_idle: Array = None
    pla_max: Array = None
    idle_fraction: Array = None
    power_lapse: Array = None
    exhaust_thrust: Array = None  # N per W of engine power
    omega_helicopter: Array = None
    omega_airplane: Array = None
    airplane_rpm_nacelle: Array = None
    drive_inertia: Array = None
    gov_kp: Array = None
    gov_ki: Array = None
    gov_authority: Array = None
    # actuators and sensors
    tau_swash: Array = None
    tau_surface: Array = None
    flap_rate: Array = None
    gear_transit: Array = None
    nacelle_max: Array = None  # rad, end of the nacelle travel (helicopter side)
    command_follow_rate: Array = None  # 1/s, flap, nacelle and gear follow-up to their commands
    tau_sens_att: Array = None
    tau_sens_rate: Array = None
    tau_sens_acc: Array = None
    tau_sens_air: Array = None
    tau_sens_alt: Array = None
    # landing gear
    gear_pos: Array = None  # (3, 3) nose, left main, right main attach points (structure frame)
    gear_stroke: Array = None
    gear_k: Array = None  # (3,) N/m
    gear_c: Array = None  # (3,) N s/m, at the static deflection
    gear_static_deflection: Array = None  # m
    mu_roll: Array = None
    mu_brake: Array = None
    mu_side: Array = None
    friction_speed: Array = None
    gear_drag_area: Array = None
    # environment
    origin_lat: Array = None
    origin_lon: Array = None
    origin_alt: Array = None
    # tables (SI axes)
    t_wing: Table = None  # (alpha, mast, flap) -> (CL, CD)
    # Tables read at the same coordinates are merged into one (``tables.make_merged_table``:
    # one lookup instead of several); their channels, in order:
    # (mast, flap) -> Cm (Table 4-VIII); Clbeta at CL = 0 and dClbeta/dCL, 1/rad (4-VI, 4-VII);
    # pylon interference drag area, m^2 (4-XV, mast only); dCL/d(delta_a), 1/rad (4-XII, flap only)
    t_wing_mast_flap: Table = None
    t_wing_eps: Table = None  # (alpha, mast, flap) -> downwash at the tail (rad)
    t_pylon_kplat: Table = None  # (pylon angle of attack,) -> K_PLAT (Table 4-XVI)
    # (alpha_H, elevator) -> CL_H (5-I), CD_H (5-III, alpha_H only)
    t_ht: Table = None
    # (mast, alpha_F, V) -> W_i(R/H)/W_i (2-I); q_H/q in helicopter mode (5-V(a), alpha_F and V);
    # q_H/q for mast >= 30 deg (5-V(c), alpha_F and mast)
    t_tail_flow: Table = None
    ht_q_conv_mast0: Array = None  # first mast angle of Table 5-V(c), rad
    # (beta_V, rudder) -> C_YV (6-I), C_DV (6-III, beta_V only)
    t_vt: Table = None
    t_vt_sidewash: Table = None  # (flap, mast, alpha_F, |beta_F|) -> 1 - dsigma/dbeta
    t_fus_alpha: Table = None  # (alpha_F,) -> (L/q, D/q, M/q) in m^2, m^2, m^3
    t_fus_beta: Table = None  # (|beta_F|,) -> (L/q, D/q, M/q, Y/q, l/q, N/q)
    # (mast, V_cal) -> dB1/dXLN, dth0/dXLT, dth0/dXCOL, th0_LL (8a-I, 8a-III, 8a-IV, mast only);
    # dB1/dXPD (8a-II); conversion rate, rad/s (8a-V, mast only)
    t_mast_schedule: Table = None
    t_pla: Table = None  # (collective stick m,) -> PLA rad
    # flight control computer (xv15gym.model.fcc.FCCParams); None flies the bare airframe
    fcc: Any = None


def _station(fs, bl, wl) -> np.ndarray:
    """Structure-frame vector (x fwd, y right, z down) from stations already in metres."""
    return np.array([-fs, bl, -wl], dtype=np.float64)


def _rotor_params(path: Path, r: dict[str, Any], n_stations: int, dtype) -> RotorParams:
    base = path.parent
    R = r["radius_ft"]
    # Twist (TWISTA, zero at 0.75R), chord breakpoints and section polars.
    tw = _read_csv(base / r["twist_file"])
    tw_r = np.array([_num(base / r["twist_file"], "r_R", x["r_R"]) for x in tw])
    tw_v = np.array([_num(base / r["twist_file"], "twist_deg", x["twist_deg"]) for x in tw])
    ch = [x for x in _read_csv(base / r["chord_file"]) if x["source_id"] == r["chord_source_id"]]
    if len(ch) < 2:
        raise DataError(f"{base / r['chord_file']}: source_id {r['chord_source_id']!r} not found")
    ch_r = np.array([_num(base / r["chord_file"], "r_R", x["r_R"]) for x in ch])
    ch_v = np.array([_num(base / r["chord_file"], "chord_ft", x["chord_ft"]) for x in ch]) * U.FT
    pol = _read_csv(base / r["polar_file"])
    sections: dict[float, list[tuple[float, float, float]]] = {}
    for x in pol:
        rr = _num(base / r["polar_file"], "r_R", x["r_R"])
        sections.setdefault(rr, []).append(
            (
                _num(base / r["polar_file"], "alpha_deg", x["alpha_deg"]) * U.DEG,
                _num(base / r["polar_file"], "cl", x["cl"]),
                _num(base / r["polar_file"], "cd", x["cd"]),
            )
        )
    sec_r, fits = [], []
    for rr in sorted(sections):
        a, cl, cd = (np.array(v) for v in zip(*sorted(sections[rr]), strict=True))
        lin = np.abs(a) <= 6.01 * U.DEG
        slope, icpt = np.polyfit(a[lin], cl[lin], 1)
        a0 = -icpt / slope
        # Linear range: where the polar stays within 8 % of the linear fit (stall onset).
        # Positive side only (the polars reach +16 deg): first angle above 6 deg where lift falls
        # 8 % below the line; the tabulated end if it never does.
        pos = a > 6.01 * U.DEG
        dev = pos & (cl < 0.92 * slope * (a - a0))
        ae = a - a0
        stall = ae[dev].min() if dev.any() else ae[pos].max()
        # Drag polar; the README flags cd at 150 in, -6 deg as an outlier: a robust fit ignores
        # points more than 3x the median residual.
        m = np.abs(a) <= 10.01 * U.DEG
        c2 = np.polyfit(a[m], cd[m], 2)
        res = np.abs(np.polyval(c2, a[m]) - cd[m])
        keep = res <= 3.0 * np.median(res) + 1e-4
        c2 = np.polyfit(a[m][keep], cd[m][keep], 2)
        sec_r.append(rr)
        fits.append((slope, a0, stall, c2[2], c2[1], c2[0]))
    sec_r = np.array(sec_r)
    fits = np.array(fits)
    # Radial stations: equal annuli from the root cut-out to the tip (midpoints).
    edges = np.linspace(r["root_cutout_r_R"], 1.0, n_stations + 1)
    rs = 0.5 * (edges[1:] + edges[:-1])
    drs = np.diff(edges)
    b = r["tip_loss_r_R"]
    lift_w = np.clip((b - edges[:-1]) / drs, 0.0, 1.0)
    twist = np.interp(rs, tw_r, tw_v) * U.DEG
    chord = np.interp(rs, ch_r, ch_v)
    f = [np.interp(rs, sec_r, fits[:, k]) for k in range(6)]
    # Blade mass moments from the TP-2004-212262 mass distribution (blade_structure CSV).
    ms = _read_csv(base / BLADE_STRUCTURE_FILE)
    mr = np.array([_num(base, "r_ft", x["r_ft"]) for x in ms]) * U.FT
    mm = np.array([_num(base, "mass", x["mass_slug_per_ft"]) for x in ms]) * U.SLUG / U.FT
    s_b = float(np.trapezoid(mm * mr, mr))
    ib = r["blade_flap_inertia_slugft2"]
    sgn = 1.0 if r["right_rotor_ccw_from_above"] == 1 else -1.0
    if r["right_rotor_ccw_from_above"] not in (0, 1):
        raise DataError(f"{path}: [rotor] right_rotor_ccw_from_above must be 0 or 1")
    c = lambda x: jnp.asarray(np.asarray(x, dtype=np.float64), dtype=dtype)  # noqa: E731
    return RotorParams(
        radius=c(R),
        n_blades=int(r["blade_count"]),
        r=c(rs),
        dr=c(drs),
        lift_weight=c(lift_w),
        chord=c(chord),
        twist=c(twist),
        cl_alpha=c(f[0]),
        alpha0=c(f[1]),
        alpha_stall=c(f[2]),
        cd0=c(f[3]),
        cd1=c(f[4]),
        cd2=c(f[5]),
        precone=c(r["precone_deg"]),
        tan_delta3=c(math.tan(r["delta3_deg"])),
        hub_spring=c(r["hub_spring_inlb_per_deg"]),
        blade_inertia=c(ib),
        blade_first_moment=c(s_b),
        coning_nu2=c(r["coning_frequency_per_rev"] ** 2),
        polar_inertia=c(r["polar_inertia_slugft2"]),
        mach_cap=c(r["compressibility_mach_cap"]),
        ccw_sign=c(sgn),
    )


def _gtrs_tables(base: Path, rigging: str, dtype) -> dict[str, Any]:
    """The GTRS tables (:data:`GTRS_FILES`, relative to ``base``, the aircraft file's folder)."""
    D, KT = U.DEG, U.KT
    t: dict[str, Table] = {}
    p = base / GTRS_FILES["wing_pylon"]
    wp = _read_csv(p)

    # Wing-pylon CL and CD over alpha x mast x flap (M < 0.2 columns). Main tables 4-I/4-II (CL)
    # and 4-III/4-IV (CD) between -40 and 40 deg; the helicopter-mode extension (B-38/39, B-43/44)
    # beyond. Airplane-mode (mast 90) values beyond +/-40 deg are not printed: we hold the
    # helicopter-mode extension there (own fill; the pylon orientation matters little at such
    # angles, where the wing is stalled).
    def wing_coef(main0: str, mainf: str, name: str) -> tuple[np.ndarray, np.ndarray]:
        low = {"0-0.2", "0-0.4"}
        cells: dict[tuple[float, float, float], float] = {}
        for r in wp:
            if r["table"] not in (main0, mainf) or r["value"].strip() == "":
                continue
            if r["mach_range"] not in low:
                continue
            a = float(r["alpha_deg"])
            m = float(r["mast_angle_deg"])
            fl = _FLAP_CODES[r["flap_setting"]]
            ext = r["status"] == "extension"
            if ext or -40.0 <= a <= 40.0:
                cells[(a, m, fl)] = _num(p, name, r["value"])
        alphas = sorted({k[0] for k in cells})
        masts = [0.0, 90.0]
        flaps = [0.0, 20.0, 40.0, 75.0]
        vals = np.full((len(alphas), 2, 4), np.nan)
        for (a, m, fl), v in cells.items():
            vals[alphas.index(a), masts.index(m), flaps.index(fl)] = v
        # Fill: mast 90 beyond +/-40 from mast 0 (see above); any other hole by interpolation in
        # alpha along printed neighbours (e.g. 4-II at -100 deg, flaps 40/25 and 75/47).
        for j in range(2):
            for k in range(4):
                col = vals[:, j, k]
                holes = np.isnan(col)
                if not holes.any():
                    continue
                if j == 1:
                    out = np.array([abs(a) > 40.0 for a in alphas]) & holes
                    col[out] = vals[out, 0, k]
                    holes = np.isnan(col)
                if holes.any():
                    a_arr = np.array(alphas)
                    col[holes] = np.interp(a_arr[holes], a_arr[~holes], col[~holes])
        return np.array(alphas), vals

    a_cl, v_cl = wing_coef("4-I", "4-II", "CL_WP")
    a_cd, v_cd = wing_coef("4-III", "4-IV", "CD_WP")
    alphas = np.union1d(a_cl, a_cd)
    cl = np.apply_along_axis(lambda v: np.interp(alphas, a_cl, v), 0, v_cl)
    cd = np.apply_along_axis(lambda v: np.interp(alphas, a_cd, v), 0, v_cd)
    alphas, both = _angle_full_range(alphas, np.stack([cl, cd], axis=-1))
    t["t_wing"] = _table(
        [alphas, np.array([0.0, 90.0]), np.array([0.0, 20, 40, 75])], both, [D, D, D], dtype
    )

    bps, v = _grid(p, wp, "4-VIII", [("mast_angle_deg", _one), ("flap_setting", _one)])
    wing_cm = (bps, v, [D, D], (0, 1))

    # Wing downwash at the tail, 4-V(a..e) = mast 90, 60, 30, 15, 0.
    eps_cells = []
    for tab in ("4-V(a)", "4-V(b)", "4-V(c)", "4-V(d)", "4-V(e)"):
        bps, v = _grid(
            p, wp, tab, [("alpha_deg", _one), ("mast_angle_deg", _one), ("flap_setting", _one)]
        )
        eps_cells.append((bps, v))
    a_eps = eps_cells[0][0][0]
    masts = np.array([b[1][0] for b, _ in eps_cells])
    order = np.argsort(masts)
    ev = np.stack([eps_cells[i][1][:, 0, :] for i in order], axis=1) * D  # (alpha, mast, flap)
    t["t_wing_eps"] = _table([a_eps, masts[order], eps_cells[0][0][2]], ev, [D, D, D], dtype)

    b6, v6 = _grid(p, wp, "4-VI", [("mast_angle_deg", _one), ("flap_setting", _flaps_or_one)])
    b7, v7 = _grid(p, wp, "4-VII", [("mast_angle_deg", _one), ("flap_setting", _flaps_or_one)])
    wing_clbeta = (b6, np.stack([v6, v7], axis=-1), [D, D], (0, 1))
    b12, v12 = _grid(p, wp, "4-XII", [("flap_setting", _one)])
    wing_cl_da = (b12, v12 / D, [D], (1,))
    bps, v = _grid(p, wp, "4-XV", [("mast_angle_deg", _one)])
    pylon_drag = (bps, v * U.FT2, [D], (0,))
    t["t_wing_mast_flap"], _ = make_merged_table(
        [wing_cm, wing_clbeta, pylon_drag, wing_cl_da], dtype=dtype
    )
    bps, v = _grid(p, wp, "4-XVI", [("alpha_pylon_deg", _one)])
    t["t_pylon_kplat"] = _table(bps, v, [D], dtype)

    # Horizontal tail.
    p = base / GTRS_FILES["horizontal_tail"]
    ht = _read_csv(p)
    bps, v = _grid(p, ht, "5-I", [("alpha_deg", _one), ("elevator_deg", _one)])
    t["t_ht"], _ = make_merged_table(
        [(bps, v, [D, D], (0, 1)), _low_mach_drag(p, ht, "5-III", "alpha_deg") + ((0,),)],
        dtype=dtype,
    )
    bps, v = _grid(p, ht, "5-V(a)", [("alpha_deg", _one), ("speed_kt", _one)])
    b0, v0 = _angle_full_range(bps[0], v)
    ht_q = ([b0, bps[1]], v0, [D, KT], (1, 2))
    bps, v = _grid(p, ht, "5-V(c)", [("alpha_deg", _one), ("mast_angle_deg", _one)])
    b0, v0 = _angle_full_range(bps[0], v)
    ht_q_conv = ([b0, bps[1]], v0, [D, D], (1, 0))
    t["ht_q_conv_mast0"] = jnp.asarray(float(bps[1][0]) * D, dtype=dtype)

    # Rotor wake at the tail, 2-I(a..c) at mast 0/15/30 and 2-I(d) = 0 at mast 60/90.
    p = base / GTRS_FILES["rotor_wake_at_tail"]
    rw = _read_csv(p)
    layers = []
    for tab in ("2-I(a)", "2-I(b)", "2-I(c)"):
        bps, v = _grid(p, rw, tab, [("alpha_deg", _one), ("speed_kt", _one)])
        layers.append(v)
    d_rows = [r for r in rw if r["table"] == "2-I(d)"]
    zero = _num(p, "2-I(d)", d_rows[0]["value"]) if d_rows else 0.0
    stack = np.stack(layers + [np.full_like(layers[0], zero)] * 2, axis=0)
    wake = ([np.array([0.0, 15, 30, 60, 90]), bps[0], bps[1]], stack, [D, D, KT], (0, 1, 2))
    t["t_tail_flow"], _ = make_merged_table([wake, ht_q, ht_q_conv], dtype=dtype)

    # Vertical tail.
    p = base / GTRS_FILES["vertical_tail"]
    vt = _read_csv(p)
    bps, v = _grid(p, vt, "6-I", [("beta_deg", _one), ("rudder_deg", _one)])
    t["t_vt"], _ = make_merged_table(
        [(bps, v, [D, D], (0, 1)), _low_mach_drag(p, vt, "6-III", "beta_deg") + ((0,),)],
        dtype=dtype,
    )
    sw = []
    for tab in ("6-IV", "6-V", "6-VI", "6-VII"):
        bps, v = _grid(
            p, vt, tab, [("mast_angle_deg", _one), ("alpha_deg", _band), ("beta_abs_deg", _band)]
        )
        sw.append(v)
    t["t_vt_sidewash"] = _table(
        [np.array([0.0, 20, 40, 75])] + bps, np.stack(sw), [D, D, D, D], dtype
    )

    # Fuselage: alpha tables over +/-180 using the paired-alpha column (lift changes sign beyond
    # |alpha| = 90, CR-166536 Table 3-I footnote), beta tables by |beta| with sign applied by the
    # model.
    p = base / GTRS_FILES["fuselage"]
    fu = _read_csv(p)
    a_tabs = []
    for tab, lift in (("3-I", True), ("3-III", False), ("3-V", False)):
        cells: dict[float, float] = {}
        for r in (x for x in fu if x["table"] == tab):
            v = _num(p, tab, r["value"])
            cells[float(r["alpha_deg"])] = v
            paired = r["alpha_paired_deg"].strip()
            if paired:
                # '±180' pairs alpha 0 with both -180 and +180.
                for a in [-180.0, 180.0] if paired.startswith("±") else [float(paired)]:
                    cells[a] = -v if lift else v
        a_tabs.append(cells)
    a_all = np.array(sorted(set().union(*[set(c) for c in a_tabs])))
    fa = np.stack([np.interp(a_all, sorted(c), [c[k] for k in sorted(c)]) for c in a_tabs], axis=-1)
    a_all, fa = _angle_full_range(a_all, fa)
    fa = fa * np.array([U.FT2, U.FT2, U.FT3])
    t["t_fus_alpha"] = _table([a_all], fa, [D], dtype)
    b_tabs = []
    for tab, unit in (
        ("3-II", U.FT2),
        ("3-IV", U.FT2),
        ("3-VI", U.FT3),
        ("3-VII", U.FT2),
        ("3-VIII", U.FT3),
        ("3-IX", U.FT3),
    ):
        bps, v = _grid(p, fu, tab, [("beta_abs_deg", _one)], skip_empty=True)
        b_tabs.append((bps[0], v * unit))
    b_all = np.array(sorted(set().union(*[set(b.tolist()) for b, _ in b_tabs])))
    fb = np.stack([np.interp(b_all, b, v) for b, v in b_tabs], axis=-1)
    t["t_fus_beta"] = _table([b_all], fb, [D], dtype)

    # Controls.
    p = base / GTRS_FILES["controls"]
    co = _read_csv(p)
    gear_cols = []
    for tab, q, unit in (
        ("8a-I", "dB1_dXLN", D / U.IN),
        ("8a-III", "dtheta0_dXLT", D / U.IN),
        ("8a-IV", "dtheta0_dXCOL", D / U.IN),
        ("8a-IV", "theta0_LL_075R", D),
    ):
        bps, v = _grid(
            p, co, tab, [("mast_angle_deg", _one)], select=lambda r, q=q: r["quantity"] == q
        )
        gear_cols.append(v * unit)
    gearing = (bps, np.stack(gear_cols, axis=-1), [D], (0,))
    bps, v = _grid(p, co, "8a-II", [("mast_angle_deg", _one), ("speed_kcas", _one)])
    pedal = (bps, v * D / U.IN, [D, KT], (0, 1))
    rig = [r for r in co if r["table"] == "8a-V" and r["rigging"] == rigging]
    if not rig:
        raise DataError(f"{p}: table 8a-V has no rigging {rigging!r}")
    bps, v = _grid(p, rig, "8a-V", [("mast_angle_deg", _one)])
    rate = (bps, v * D, [D], (0,))
    t["t_mast_schedule"], _ = make_merged_table([gearing, pedal, rate], dtype=dtype)
    bps, v = _grid(p, co, "8a-VI", [("collective_stick_in", _one)])
    t["t_pla"] = _table(bps, v * D, [U.IN], dtype)
    return t


def _low_mach_drag(path: Path, rows: list[dict[str, str]], table: str, angle: str) -> tuple:
    """A tail drag table's M < 0.2 column over the full angle range (Tables 5-III, 6-III), as
    ``(breakpoints, values, scale)`` for :func:`make_merged_table`."""
    bps, v = _grid(
        path,
        rows,
        table,
        [(angle, _one)],
        select=lambda r: r["mach_range"] == "0-0.2",
        skip_empty=True,
    )
    b0, v0 = _angle_full_range(bps[0], v)
    return ([b0], v0, [U.DEG])


def _flaps_or_one(s: str) -> list[float]:
    return _flaps_shared(s) if "," in s else _one(s)


def load_params(
    path: str | Path | None = None,
    *,
    dtype: Any = jnp.float32,
    n_radial: int = 10,
    overrides: dict[str, dict[str, Any]] | None = None,
) -> Params:
    """Load the aircraft data file and its tables into a :class:`Params` pytree (SI).

    Args:
        path: the aircraft TOML (default: the bundled ``xv15.toml``). Table paths inside it are
            relative to its folder.
        dtype: floating dtype of every array (float32 for RL, float64 for trim/linearisation).
        n_radial: blade-element radial stations per blade.
        overrides: ``{section: {key: value}}`` in the file's units, applied before validation
            (used by tests and for parameter studies).

    Raises:
        DataError: naming the file, section and key of any missing, unknown or invalid entry.
    """
    path = Path(path) if path is not None else DEFAULT_AIRCRAFT
    raw = read_toml(path, "aircraft data file")
    for sec, kv in (overrides or {}).items():
        raw.setdefault(sec, {}).update(kv)
    d = _check_toml(path, raw)
    m, rt, hb, w, ht, vt = d["mass"], d["rotor"], d["hub"], d["wing"], d["htail"], d["vtail"]
    c, en, dr, ac, se, ge, ev = (
        d["controls"],
        d["engine"],
        d["drivetrain"],
        d["actuators"],
        d["sensors"],
        d["gear"],
        d["environment"],
    )
    f = lambda x: jnp.asarray(np.asarray(x, dtype=np.float64), dtype=dtype)  # noqa: E731
    mass = m["gross_weight_lb"] / U.G0
    inertia = np.array(
        [
            [m["ixx_slugft2"], 0.0, -m["ixz_slugft2"]],
            [0.0, m["iyy_slugft2"], 0.0],
            [-m["ixz_slugft2"], 0.0, m["izz_slugft2"]],
        ]
    )
    if np.any(np.linalg.eigvalsh(inertia) <= 0):
        raise DataError(f"{path}: [mass] inertia tensor is not positive definite")
    cg = _station(m["cg_fs_in"], m["cg_bl_in"], m["cg_wl_in"])
    pivot = _station(hb["pivot_fs_in"], hb["pivot_bl_in"], hb["pivot_wl_in"])
    pylon_cg = _station(m["pylon_cg_fs_in"], hb["pivot_bl_in"], m["pylon_cg_wl_in"])
    # Landing gear: spring sized for the static deflection at gross weight (load shared by the
    # static moment balance about the CG), damper from the damping ratio.
    nose = _station(ge["nose_fs_in"], 0.0, ge["nose_wl_in"])
    main_l = _station(ge["main_fs_in"], -ge["main_bl_in"], ge["main_wl_in"])
    main_r = _station(ge["main_fs_in"], ge["main_bl_in"], ge["main_wl_in"])
    a_n = cg[0] - nose[0]  # nose gear ahead of the CG: negative x distance
    a_m = main_r[0] - cg[0]
    if not (nose[0] > cg[0] > main_r[0]):
        raise DataError(f"{path}: [gear] the CG must lie between the nose and main gear")
    w_total = m["gross_weight_lb"]
    load_n = w_total * (cg[0] - main_r[0]) / (nose[0] - main_r[0])
    load_m = 0.5 * (w_total - load_n)
    loads = np.array([load_n, load_m, load_m])
    k = loads / ge["static_deflection_ft"]
    cdamp = 2.0 * ge["damping_ratio"] * np.sqrt(k * loads / U.G0)
    del a_n, a_m
    if en["pla_max_deg"] <= en["pla_idle_deg"]:
        raise DataError(f"{path}: [engine] pla_max_deg must exceed pla_idle_deg")
    if en["count"] != 2:
        # Engine n drives rotor n's side through the interconnect (model.engine).
        raise DataError(f"{path}: [engine] count: the model has two engines, got {en['count']}")
    if not 90.0 * U.DEG <= ac["nacelle_max_deg"] <= 100.0 * U.DEG:
        raise DataError(f"{path}: [actuators] nacelle_max_deg must lie in 90..100 deg")
    tables = _gtrs_tables(path.parent, c["rigging"], dtype)
    rotor = _rotor_params(path, rt, n_radial, dtype)
    return Params(
        mass=f(mass),
        inertia_ref=f(inertia),
        cg_ref=f(cg),
        inertia_ref_nacelle=f(m["inertia_reference_nacelle_deg"]),
        pylon_mass=f(m["pylon_weight_lb"] / U.G0),
        pylon_cg_ref=f(pylon_cg),
        pylon_gyration=f(m["pylon_radius_of_gyration_ft"]),
        pivot=f(pivot),
        mast_length=f(hb["mast_length_ft"]),
        rotor=rotor,
        wing_area=f(w["area_ft2"]),
        wing_chord=f(w["chord_ft"]),
        wing_span=f(w["span_ft"]),
        wing_ac=f(_station(w["ac_fs_in"], 0.0, w["ac_wl_in"])),
        wing_panel_eta=f(w["panel_span_fraction"]),
        nacelle_half_width=f(w["nacelle_half_width_ft"]),
        spinner_area=f(w["spinner_drag_area_ft2"]),
        spinner_area_airplane=f(w["spinner_drag_area_airplane_ft2"]),
        k_fw0=f(w["immersed_load_factor"]),
        k_fw_flap=f(w["immersed_load_factor_per_flap_deg"]),
        htail_ac=f(_station(ht["ac_fs_in"], 0.0, ht["ac_wl_in"])),
        htail_area=f(ht["area_ft2"]),
        htail_chord=f(ht["chord_ft"]),
        htail_incidence=f(ht["incidence_deg"]),
        vtail_ac=f(_station(vt["ac_fs_in"], vt["ac_bl_in"], vt["ac_wl_in"])),
        vtail_area=f(vt["area_each_ft2"]),
        fuselage_ref=f(_station(d["fuselage"]["ref_fs_in"], 0.0, d["fuselage"]["ref_wl_in"])),
        long_stick_travel=f(c["long_stick_travel_in"]),
        long_stick_neutral=f(c["long_stick_neutral_in"]),
        lat_stick_travel=f(c["lat_stick_travel_in"]),
        pedal_travel=f(c["pedal_travel_in"]),
        collective_travel=f(c["collective_stick_travel_in"]),
        elevator_gearing=f(c["elevator_gearing_deg_per_in"]),
        elevator_limit=f(c["elevator_limit_deg"]),
        long_cyclic_limit=f(c["long_cyclic_limit_deg"]),
        aileron_gearing=f(c["aileron_gearing_deg_per_in"]),
        aileron_limit=f(c["aileron_limit_deg"]),
        rudder_gearing=f(c["rudder_gearing_deg_per_in"]),
        rudder_limit=f(c["rudder_limit_deg"]),
        flap_settings=f(c["flap_settings_deg"]),
        flaperon_per_flap=f(c["flaperon_per_flap"]),
        n_engines=int(en["count"]),
        power_max=f(en["contingency_power_shp"]),
        power_mcp=f(en["max_continuous_power_shp"]),
        engine_tau=f(en["time_constant_s"]),
        pla_idle=f(en["pla_idle_deg"]),
        pla_max=f(en["pla_max_deg"]),
        idle_fraction=f(en["idle_power_fraction"]),
        power_lapse=f(en["power_lapse_density_exponent"]),
        exhaust_thrust=f(en["exhaust_thrust_lb_per_shp"]),
        omega_helicopter=f(dr["rpm_helicopter"]),
        omega_airplane=f(dr["rpm_airplane"]),
        airplane_rpm_nacelle=f(dr["airplane_rpm_below_nacelle_deg"]),
        drive_inertia=f(dr["drive_inertia_slugft2"]),
        gov_kp=f(dr["governor_kp_deg_per_rpm"]),
        gov_ki=f(dr["governor_ki_deg_per_rpm_s"]),
        gov_authority=f(dr["governor_authority_deg"]),
        tau_swash=f(ac["swashplate_time_constant_s"]),
        tau_surface=f(ac["surface_time_constant_s"]),
        flap_rate=f(ac["flap_rate_deg_s"]),
        gear_transit=f(ac["gear_transit_s"]),
        nacelle_max=f(ac["nacelle_max_deg"]),
        command_follow_rate=f(ac["command_follow_rate_per_s"]),
        tau_sens_att=f(se["attitude_time_constant_s"]),
        tau_sens_rate=f(se["rate_time_constant_s"]),
        tau_sens_acc=f(se["accel_time_constant_s"]),
        tau_sens_air=f(se["airspeed_time_constant_s"]),
        tau_sens_alt=f(se["altitude_time_constant_s"]),
        gear_pos=f(np.stack([nose, main_l, main_r])),
        gear_stroke=f(ge["stroke_ft"]),
        gear_k=f(k),
        gear_c=f(cdamp),
        gear_static_deflection=f(ge["static_deflection_ft"]),
        mu_roll=f(ge["rolling_friction"]),
        mu_brake=f(ge["braking_friction"]),
        mu_side=f(ge["side_friction"]),
        friction_speed=f(ge["friction_speed_ft_s"]),
        gear_drag_area=f(ge["drag_area_ft2"]),
        origin_lat=f(ev["origin_latitude_deg"]),
        origin_lon=f(ev["origin_longitude_deg"]),
        origin_alt=f(ev["origin_altitude_ft"]),
        **tables,
    )
