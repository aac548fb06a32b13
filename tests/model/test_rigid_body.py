"""Rigid-body checks: free fall and torque-free rotation, and the mass properties.

The model has no separate rigid-body module: the equations of motion sit at the end of
``aircraft.derivatives`` (Stevens, Lewis & Johnson eqs. 1.7-18..21). To see them alone, the
aircraft flies in a near vacuum: a +1e8 K ISA temperature offset at the 20 km ceiling of the
ISA model gives an air density of about 2e-7 kg/m^3, so every aerodynamic load is some 1e-7 of its
sea-level value, while the rotors still spin (their gyroscopic moments cancel, the rotors being
counter-rotating). Then the state derivative must be gravity plus the rigid-body terms exactly:
v' = C^T g - w x v, w' = I^-1 (-w x I w), x' = C v, q' = q (0, w) / 2.

A separate check integrates Euler's equations with the model's RK4 and quaternion kinematics and
the model's inertia for 10 s: angular momentum in inertial axes and rotational energy conserved.
"""

from __future__ import annotations

import math
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from xv15gym.model import units as U
from xv15gym.model.aircraft import derivatives, mass_properties
from xv15gym.model.frames import dcm_ned_from_body, quat_derivative, quat_from_euler
from xv15gym.model.integrate import rk4
from xv15gym.model.params import DEFAULT_AIRCRAFT
from xv15gym.model.pytree import replace
from xv15gym.model.types import calm_environment

G0, IN = U.G0, U.IN
VACUUM_DT_K = 1e8  # ISA temperature offset that makes the air ~1e-7 as dense as at sea level
CEILING_M = 20000.0


@pytest.fixture(scope="module")
def deriv():
    return jax.jit(derivatives, static_argnames="n_average")


@pytest.fixture(scope="module")
def vacuum_env():
    return replace(calm_environment(jnp.float32), temperature_offset=jnp.float32(VACUUM_DT_K))


def vacuum_state(p, state_factory, **kw):
    alt = CEILING_M - float(p.origin_alt)
    return state_factory(p, altitude=alt, engine_power=0.0, coning=0.0, lam0=0.0, **kw)


@pytest.fixture(scope="module")
def tumbling(params32, state_factory, deriv, vacuum_env, controls_factory):
    """Derivative of a tumbling aircraft (nacelle 60 deg) in the near vacuum."""
    x = vacuum_state(
        params32,
        state_factory,
        vel_body=(40.0, -6.0, 12.0),
        euler=(0.3, -0.2, 1.1),
        omega_body=(0.4, -0.3, 0.5),
        nacelle=math.radians(60.0),
    )
    dx, out = deriv(
        params32, x, controls_factory(nacelle=math.radians(60.0)), vacuum_env, jnp.zeros(3)
    )
    return x, dx, out


def test_the_air_is_a_near_vacuum(tumbling):
    _, _, out = tumbling
    assert float(out.rho) < 1e-6
    f = np.asarray(out.force_components, np.float64)
    assert np.abs(f).max() < 0.05  # N: under 1e-6 of the 57.8 kN weight


def test_free_fall_translational_equation(params32, tumbling):
    x, dx, _ = tumbling
    c = np.asarray(dcm_ned_from_body(x.quat), np.float64)
    v = np.asarray(x.vel_body, np.float64)
    w = np.asarray(x.omega_body, np.float64)
    expected = c.T @ [0.0, 0.0, G0] - np.cross(w, v)
    np.testing.assert_allclose(np.asarray(dx.vel_body), expected, rtol=0, atol=1e-4 * G0)
    # In NED the acceleration over the earth is g straight down: a_ned = C (v' + w x v).
    a_ned = c @ (np.asarray(dx.vel_body, np.float64) + np.cross(w, v))
    np.testing.assert_allclose(a_ned, [0.0, 0.0, G0], atol=1e-4 * G0)
    np.testing.assert_allclose(np.asarray(dx.pos_ned), c @ v, rtol=1e-6, atol=1e-5)


def test_torque_free_rotational_equation(params32, tumbling):
    x, dx, out = tumbling
    _, inertia = mass_properties(params32, x.nacelle)
    i = np.asarray(inertia, np.float64)
    w = np.asarray(x.omega_body, np.float64)
    expected = np.linalg.solve(i, -np.cross(w, i @ w))
    scale = np.linalg.norm(expected)
    assert scale > 0.05  # rad/s^2: the gyroscopic coupling is not trivially small
    np.testing.assert_allclose(np.asarray(dx.omega_body), expected, rtol=0, atol=1e-4 * scale)
    # Each rotor's gyroscopic moment is large; the counter-rotating pair cancels.
    m_rot = np.asarray(out.moment_components, np.float64)[4:6]
    assert np.linalg.norm(m_rot[0]) > 1e3  # N m
    np.testing.assert_allclose(m_rot.sum(axis=0), 0.0, atol=1e-5 * np.linalg.norm(m_rot[0]))


def test_quaternion_rate_matches_kinematics(tumbling):
    x, dx, _ = tumbling
    q = np.asarray(x.quat, np.float64)
    p, qq, r = np.asarray(x.omega_body, np.float64)
    omat = 0.5 * np.array([[0, -p, -qq, -r], [p, 0, r, -qq], [qq, -r, 0, p], [r, qq, -p, 0]])
    np.testing.assert_allclose(np.asarray(dx.quat), omat @ q, atol=1e-6)


def test_torque_free_motion_conserves_angular_momentum_and_energy(params32):
    """10 s of torque-free tumbling (RK4, h = 5 ms) with the model's inertia, in float64."""
    _, inertia = mass_properties(params32, jnp.float32(math.radians(60.0)))
    i = np.asarray(inertia, np.float64)
    h, n = 0.005, 2000

    def f(s):
        q, w = s
        iw = jnp.asarray(i) @ w
        return quat_derivative(q, w), jnp.linalg.solve(jnp.asarray(i), -jnp.cross(w, iw))

    def invariants(s):
        q, w = s
        h_ned = dcm_ned_from_body(q) @ (jnp.asarray(i) @ w)
        return h_ned, 0.5 * w @ (jnp.asarray(i) @ w)

    def run(s0):
        def body(s, _):
            s = rk4(f, s, h)
            return s, (*invariants(s), s[1], jnp.dot(s[0], s[0]))

        return jax.lax.scan(body, s0, None, length=n)[1]

    with jax.enable_x64(True):
        s0 = (quat_from_euler(0.2, 0.3, -0.5).astype(jnp.float64), jnp.asarray([0.6, 0.8, -0.5]))
        h0, e0 = (np.asarray(v) for v in invariants(s0))
        h_t, e_t, w_t, qq_t = (np.asarray(v) for v in jax.jit(run)(s0))
    # The motion is not trivial: the body rates wander by far more than the tolerance.
    assert np.abs(w_t - np.asarray([0.6, 0.8, -0.5])).max() > 0.3
    np.testing.assert_allclose(
        h_t, np.broadcast_to(h0, h_t.shape), rtol=0, atol=1e-6 * np.linalg.norm(h0)
    )
    np.testing.assert_allclose(e_t, e0, rtol=1e-6)
    np.testing.assert_allclose(qq_t, 1.0, atol=1e-9)


# ----------------------------------------------------------------------------------------------
# Mass properties
# ----------------------------------------------------------------------------------------------
def test_reference_nacelle_gives_the_reference_mass_properties(params32):
    cg, inertia = mass_properties(params32, params32.inertia_ref_nacelle)
    np.testing.assert_allclose(np.asarray(cg), np.asarray(params32.cg_ref), rtol=0, atol=1e-6)
    np.testing.assert_allclose(
        np.asarray(inertia), np.asarray(params32.inertia_ref), rtol=1e-5, atol=1e-3
    )


def test_cg_moves_forward_and_down_on_conversion(params32):
    """Pylons (4200 of 13,000 lb) rotate about the pivot: about 3.1 in forward, 8.5 in down."""
    cg90, _ = mass_properties(params32, jnp.float32(math.pi / 2))
    cg0, _ = mass_properties(params32, jnp.float32(0.0))
    d = (np.asarray(cg0, np.float64) - np.asarray(cg90, np.float64)) / IN
    # Structure frame: x forward (FS decreases), z down (WL decreases).
    assert d[0] == pytest.approx(3.13, abs=0.1)
    assert d[2] == pytest.approx(8.50, abs=0.1)
    assert abs(d[1]) < 1e-6
    # In between, the CG moves on a circle: the pylon CG rotates rigidly about the pivot, at the
    # distance the data file gives (19.8 in), and carries the pylons' share of the mass.
    p = params32
    raw = tomllib.loads(DEFAULT_AIRCRAFT.read_text(encoding="utf-8"))
    hub, m = raw["hub"], raw["mass"]
    ratio = float(p.pylon_mass) / float(p.mass)
    assert ratio == pytest.approx(m["pylon_weight_lb"] / m["gross_weight_lb"], rel=1e-6)
    arm = np.asarray(p.pylon_cg_ref, np.float64) - np.asarray(p.pivot, np.float64)
    arm[1] = 0.0
    assert np.linalg.norm(arm) / IN == pytest.approx(
        math.hypot(
            hub["pivot_fs_in"] - m["pylon_cg_fs_in"], m["pylon_cg_wl_in"] - hub["pivot_wl_in"]
        ),
        rel=1e-5,
    )
    centre = np.asarray(p.cg_ref, np.float64) - ratio * arm
    for a in np.linspace(0.0, 95.0, 7):
        cg, _ = mass_properties(p, jnp.float32(math.radians(a)))
        radius = np.linalg.norm(np.asarray(cg, np.float64) - centre)
        assert radius / IN == pytest.approx(ratio * np.linalg.norm(arm) / IN, rel=1e-4)


@pytest.mark.parametrize("nacelle_deg", [0.0, 30.0, 60.0, 90.0, 95.0])
def test_inertia_is_a_physical_inertia_tensor(params32, nacelle_deg):
    _, inertia = mass_properties(params32, jnp.float32(math.radians(nacelle_deg)))
    i = np.asarray(inertia, np.float64)
    np.testing.assert_allclose(i, i.T, rtol=0, atol=1e-6 * np.abs(i).max())
    ev = np.linalg.eigvalsh(i)
    assert ev.min() > 1e4  # kg m^2
    # Principal moments obey the triangle inequality of a real mass distribution.
    a, b, c = np.sort(ev)
    assert a + b >= c
    # Lateral symmetry: no Ixy, Iyz.
    assert abs(i[0, 1]) < 1e-6 * ev.max() and abs(i[1, 2]) < 1e-6 * ev.max()
