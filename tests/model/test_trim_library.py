"""The shipped trim library: fresh, refused when stale or edited, its states trimmed, and the
initial-condition builders (from a trim, on the ground, perturbed) and the crash geometry."""

from __future__ import annotations

import json
import math
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from xv15gym.model import units as U
from xv15gym.model.aircraft import derivatives
from xv15gym.model.contact import CRASH_REASONS, clearance
from xv15gym.model.frames import euler_from_quat, quat_from_euler
from xv15gym.model.initial import (
    TRIM_CONDITION,
    TRIM_UNKNOWNS,
    Perturbation,
    from_trim,
    on_ground,
    perturb,
)
from xv15gym.model.params import DATA_DIR, DataError
from xv15gym.model.pytree import replace
from xv15gym.model.signals import SENSORS
from xv15gym.model.trim_library import (
    LIBRARY_FILE,
    PROVENANCE_FILE,
    check_provenance,
    load_trim_library,
    start,
)
from xv15gym.model.types import calm_environment, pilot_controls
from xv15gym.simulate import fly

F32 = jnp.float32
HOVER = "hover_n90_0kt_0ft_13000lb"


@pytest.fixture(scope="module")
def lib():
    return load_trim_library()


def test_the_shipped_library_is_fresh_and_holds_every_group(lib):
    """On failure: run `xv15 trim --library` and commit trim_library.json and its record."""
    rec = check_provenance()
    assert rec["points"] == len(lib) >= 60
    assert set(lib.groups) == {"hover", "corridor", "airplane"}
    assert all(e.residual < 1e-6 for e in lib.entries)
    assert lib.provenance["library_sha256"] == rec["library_sha256"]


def test_selection_by_group_and_condition(lib):
    hover = lib.select("hover", weight_lb=13000.0)
    assert {e.condition["altitude_ft"] for e in hover} == {0.0, 2000.0, 4000.0, 6000.0}
    conv = lib.select("corridor", nacelle_deg=90.0, airspeed_kt=(60.0, 90.0))
    assert [e.condition["airspeed_kt"] for e in conv] == [60.0, 70.0, 80.0, 90.0]
    with pytest.raises(ValueError, match="no trim library entry"):
        lib.select("hover", nacelle_deg=0.0)
    with pytest.raises(ValueError, match="unknown trim condition"):
        lib.select("hover", speed=3)
    with pytest.raises(KeyError, match="no trim library entry 'nowhere'"):
        lib.get("nowhere")


def test_a_stale_library_is_refused_naming_the_file(tmp_path):
    data = tmp_path / "data"
    shutil.copytree(DATA_DIR, data)
    toml = data / "xv15.toml"
    toml.write_text(toml.read_text(encoding="utf-8") + "\n# an edit\n", encoding="utf-8")
    with pytest.raises(DataError, match="stale") as e:
        check_provenance(LIBRARY_FILE, PROVENANCE_FILE, data_dir=data)
    assert "trim_library.json" in str(e.value)


def test_a_hand_edited_library_is_refused(tmp_path):
    lib_path = tmp_path / "trim_library.json"
    doc = json.loads(LIBRARY_FILE.read_text(encoding="utf-8"))
    doc["entries"][0]["z"][0] += 0.01
    lib_path.write_text(json.dumps(doc), encoding="utf-8")
    shutil.copy(PROVENANCE_FILE, tmp_path / "trim_library.provenance.json")
    with pytest.raises(DataError, match="does not match its provenance"):
        load_trim_library(lib_path)
    with pytest.warns(UserWarning, match="does not match"):
        load_trim_library(lib_path, allow_stale=True)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d.pop("entries"), "no entries"),
        (lambda d: d.update(format="other"), "format"),
        (lambda d: d["unknowns"].reverse(), "layout"),
        (lambda d: d["entries"][1].update(name=d["entries"][0]["name"]), "duplicate"),
        (lambda d: d["entries"][0]["z"].pop(), "list of 21"),
        (lambda d: d["entries"][0]["pv"].__setitem__(0, "x"), "non-number"),
        (lambda d: d["entries"][0]["condition"].pop("gear"), "condition must have"),
    ],
)
def test_a_malformed_library_names_the_file_and_entry(tmp_path, edit, match):
    doc = json.loads(LIBRARY_FILE.read_text(encoding="utf-8"))
    edit(doc)
    p = tmp_path / "lib.json"
    p.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(DataError, match=match) as e:
        load_trim_library(p)
    assert str(p) in str(e.value)


def test_a_missing_or_unreadable_library_names_the_file(tmp_path):
    with pytest.raises(DataError, match="not found") as e:
        load_trim_library(tmp_path / "none.json")
    assert "none.json" in str(e.value)
    bad = tmp_path / "bad.json"
    bad.write_text("{", encoding="utf-8")
    with pytest.raises(DataError, match="malformed"):
        load_trim_library(bad)


@pytest.mark.parametrize(
    "name",
    [HOVER, "corridor_n60_120kt_1500ft_13000lb", "airplane_n0_200kt_5000ft_13000lb"],
)
def test_library_entries_retrim_to_their_stored_unknowns(lib, trimmer, name):
    """The current model and trim code still give the library's trims (a model change that
    moves a trim makes this fail: regenerate the library)."""
    from control_design.trim import TrimCondition

    e = lib.get(name)
    c = e.condition
    r = trimmer.trim(
        TrimCondition(
            airspeed=c["airspeed_kt"] * U.KT,
            nacelle=math.radians(c["nacelle_deg"]),
            flap=math.radians(c["flap_deg"]),
            altitude=c["altitude_ft"] * U.FT,
            weight=c["weight_lb"] * U.LBF,
            gear=c["gear"],
        )
    )
    assert r.converged
    got, want = TRIM_UNKNOWNS.unpack(np.asarray(r.z)), TRIM_UNKNOWNS.unpack(e.z)
    for k in ("long_stick", "lat_stick", "pedal", "collective", "theta", "phi"):
        assert getattr(got, k) == pytest.approx(getattr(want, k), abs=1e-6), k
    assert got.power_r == pytest.approx(want.power_r, rel=1e-6)


def test_the_trim_scopes_its_float64_to_itself(trimmer):
    """Creating or using the trimmer leaves JAX's process-wide precision alone."""
    from control_design.trim import TrimCondition

    before = bool(jax.config.jax_enable_x64)
    r = trimmer.trim(TrimCondition(airspeed=0.0, nacelle=math.pi / 2, flap=math.radians(40)))
    assert r.converged and np.asarray(r.z).dtype == np.float64
    assert bool(jax.config.jax_enable_x64) is before


@pytest.mark.parametrize("name", [HOVER, "corridor_n75_100kt_1500ft_13000lb"])
def test_a_state_from_the_library_is_an_equilibrium(lib, params32, name):
    s = start(name, params32, library=lib)
    env = replace(calm_environment(), ground_altitude=F32(-1e4))
    dx, out = derivatives(s.params, s.state, s.controls, env, jnp.zeros(3, F32), n_average=12)
    assert np.max(np.abs(np.asarray(dx.vel_body))) < 0.02  # m/s^2
    assert np.max(np.abs(np.asarray(dx.omega_body))) < 0.005  # rad/s^2
    # Sensors read what they measure; the FCC starts synchronised.
    sv = SENSORS.unpack(s.state.sensors)
    np.testing.assert_allclose(
        [sv.phi, sv.theta], np.asarray(euler_from_quat(s.state.quat))[:2], atol=1e-7
    )
    assert float(sv.cas) == pytest.approx(float(out.cas), abs=1e-3)
    assert float(s.state.fcc.nacelle_target) == pytest.approx(float(s.state.nacelle))


def test_from_trim_vmaps_over_stacked_entries(lib, params32):
    entries = lib.select("airplane")[:3]
    z, pv, acc = (jnp.asarray(a, F32) for a in lib.arrays(entries))
    xs, cs = jax.vmap(lambda a, b, c: from_trim(params32, a, b, c))(z, pv, acc)
    x1, c1 = from_trim(params32, z[1], pv[1], acc[1])
    np.testing.assert_allclose(np.asarray(xs.vel_body[1]), np.asarray(x1.vel_body), rtol=1e-6)
    assert float(cs.collective[1]) == pytest.approx(float(c1.collective))
    assert xs.pos_ned.shape == (3, 3)
    assert TRIM_CONDITION.size == pv.shape[1]


def test_on_ground_the_aircraft_rests_on_its_gear(lib, params32):
    s = start(HOVER, params32, library=lib)
    c = replace(s.controls, collective=F32(0.0), brake=F32(1.0), gear=F32(1.0))
    x0 = on_ground(s.params, s.state, c)
    env = calm_environment()
    cl0 = clearance(s.params, x0, env)
    assert int(cl0.crash_reason) == 0 and bool(cl0.wheel_contact)
    sched = jax.tree_util.tree_map(lambda a: jnp.full((300,), a, F32), c)
    xf, logs = jax.jit(fly)(s.params, x0, sched, env, jax.random.PRNGKey(0))
    h = np.asarray(logs["altitude_ft"]) * U.FT
    assert not np.asarray(logs["diverged"]).any()
    # Lifted a few centimetres while the rotors' hover thrust dies away with the lever down,
    # then at rest on the struts (no bounce).
    assert np.ptp(h) < 0.15 and np.ptp(h[-50:]) < 0.005
    assert np.max(np.abs(np.asarray(logs["phi_deg"]))) < 0.2
    assert int(clearance(s.params, xf, env).crash_reason) == 0


def test_perturbation_is_seeded_and_the_sensors_follow(lib, params32):
    s = start(HOVER, params32, library=lib)
    env = calm_environment()
    scale = Perturbation(
        position=jnp.ones(3, F32),
        velocity=jnp.full(3, 0.5, F32),
        attitude=jnp.full(3, 0.05, F32),
        rates=jnp.full(3, 0.02, F32),
    )
    a = perturb(jax.random.PRNGKey(1), s.params, s.state, s.controls, env, scale)
    b = perturb(jax.random.PRNGKey(1), s.params, s.state, s.controls, env, scale)
    c = perturb(jax.random.PRNGKey(2), s.params, s.state, s.controls, env, scale)
    np.testing.assert_array_equal(np.asarray(a.quat), np.asarray(b.quat))
    assert not np.allclose(np.asarray(a.pos_ned), np.asarray(c.pos_ned))
    sv = SENSORS.unpack(a.sensors)
    eul = np.asarray(euler_from_quat(a.quat))
    np.testing.assert_allclose([sv.phi, sv.theta, sv.psi], eul, atol=1e-6)
    np.testing.assert_allclose([sv.p, sv.q, sv.r], np.asarray(a.omega_body), atol=1e-7)
    assert float(a.fcc.att_ref[0]) == pytest.approx(float(eul[1]), abs=1e-6)


def _on_the_ground(params32, lib, phi=0.0, drop=0.0, gear=1.0):
    s = start(HOVER, params32, library=lib)
    x = on_ground(s.params, s.state, s.controls)
    x = replace(
        x,
        quat=quat_from_euler(F32(phi), F32(0.0), F32(0.0)),
        pos_ned=x.pos_ned + jnp.asarray([0.0, 0.0, drop], F32),
        gear=F32(gear),
    )
    return clearance(s.params, x, calm_environment())


def test_the_crash_geometry(params32, lib):
    level = _on_the_ground(params32, lib)
    assert int(level.crash_reason) == 0
    assert float(level.cg) > 1.0 and float(np.min(level.rotor_tips)) > 1.0
    # A 60 deg bank on the ground puts a rotor into it.
    rolled = _on_the_ground(params32, lib, phi=math.radians(60.0))
    assert CRASH_REASONS[int(rolled.crash_reason)] == "rotor strike"
    # Struts bottomed: the airframe hits the ground; gear up, the belly does.
    low = _on_the_ground(params32, lib, drop=float(params32.gear_stroke) + 0.1)
    assert CRASH_REASONS[int(low.crash_reason)] == "airframe strike"
    belly = _on_the_ground(params32, lib, drop=float(params32.gear_stroke) + 0.1, gear=0.0)
    assert not bool(belly.wheel_contact) and int(belly.crash_reason) == 2
    under = _on_the_ground(params32, lib, drop=5.0)
    assert int(under.crash_reason) > 0


def test_pilot_controls_fill_every_member():
    c = pilot_controls(collective=0.4)
    leaves = jax.tree_util.tree_leaves(c)
    assert len(leaves) == 11 and all(v.dtype == F32 for v in leaves)
    assert float(c.sas) == 1.0 and float(c.scas) == 0.0
