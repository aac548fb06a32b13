"""Tests of xv15gym.model.atmosphere: ISA tables, air-data speeds, Dryden turbulence, gusts."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from xv15gym.model import atmosphere as atm
from xv15gym.model import units as U

FT, KT = U.FT, U.KT

# U.S. Standard Atmosphere 1976 (NOAA-S/T 76-1562), Table I, tabulated at *geopotential*
# altitude H: (H m, T K, p Pa, rho kg/m^3).
USSA_GEOPOTENTIAL = [
    (0.0, 288.15, 101325.0, 1.2250),
    (1000.0, 281.65, 89874.6, 1.1117),
    (5000.0, 255.65, 54019.9, 0.73612),
    (11000.0, 216.65, 22632.1, 0.36392),
    (15000.0, 216.65, 12044.6, 0.19367),
]
# The same standard tabulated at *geometric* altitude Z (the usual Table I layout).
USSA_GEOMETRIC = [
    (1000.0, 281.651, 89876.3, 1.1117),
    (5000.0, 255.676, 54048.3, 0.73643),
    (11000.0, 216.774, 22699.9, 0.36480),
    (15000.0, 216.650, 12111.8, 0.19476),
]

# Dryden run: one lax.scan of N_STEPS over a vmapped batch of flight conditions x seeds.
N_STEPS = 20_000
N_SEEDS = 16
DT_S = 0.05
W20_MODERATE_MPS = 30.0 * KT
# (airspeed m/s, height AGL m): low altitude, the 1000-2000 ft blend, medium altitude.
CONDITIONS = [(60.0, 100.0), (80.0, 450.0), (100.0, 1500.0)]


@pytest.fixture(scope="module")
def isa_jit():
    return jax.jit(atm.isa)


@pytest.fixture(scope="module")
def step_jit():
    return jax.jit(atm.dryden_step)


@pytest.fixture(scope="module")
def scales_jit():
    return jax.jit(atm.dryden_scales)


@pytest.fixture(scope="module")
def air_data_jit():
    """(tas, altitude, dT) -> (cas, eas), jitted."""

    def air_data(tas, altitude_m, temperature_offset_k):
        air = atm.isa(altitude_m, temperature_offset_k)
        return atm.calibrated_airspeed(tas, air), atm.equivalent_airspeed(tas, air)

    return jax.jit(air_data)


@pytest.fixture(scope="module")
def dryden_run():
    """Gust histories, shape (conditions, seeds, steps, 3), from stationary starts."""

    def one(key, airspeed, altitude):
        init_key, run_key = jax.random.split(key)
        state0 = atm.dryden_stationary(init_key, jnp.float32)

        def body(state, step_key):
            return atm.dryden_step(state, step_key, DT_S, airspeed, altitude, W20_MODERATE_MPS)

        _, gusts = jax.lax.scan(body, state0, jax.random.split(run_key, N_STEPS))
        return gusts

    per_seed = jax.vmap(one, in_axes=(0, None, None))
    batch = jax.jit(jax.vmap(per_seed, in_axes=(None, 0, 0)))
    keys = jax.random.split(jax.random.key(20240611), N_SEEDS)
    speeds, heights = (jnp.asarray(c, jnp.float32) for c in zip(*CONDITIONS, strict=True))
    return np.asarray(batch(keys, speeds, heights), np.float64)


@pytest.fixture(scope="module")
def rollout_jit():
    """Jitted turbulence rollout from rest: (key, w20) -> gusts (steps, 3)."""

    def rollout(key, w20_mps):
        def body(state, step_key):
            return atm.dryden_step(state, step_key, 0.02, 5.0, 3.0, w20_mps)

        _, gusts = jax.lax.scan(body, atm.dryden_initial(jnp.float32), jax.random.split(key, 500))
        return gusts

    return jax.jit(rollout)


# --- ISA ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(("h_m", "t_k", "p_pa", "rho_kgm3"), USSA_GEOPOTENTIAL)
def test_isa_matches_ussa1976_geopotential_table(isa_jit, h_m, t_k, p_pa, rho_kgm3):
    air = isa_jit(jnp.float32(h_m))
    np.testing.assert_allclose(air.temperature_k, t_k, rtol=1e-3)
    np.testing.assert_allclose(air.pressure_pa, p_pa, rtol=1e-3)
    np.testing.assert_allclose(air.density_kgm3, rho_kgm3, rtol=1e-3)


@pytest.mark.parametrize(("z_m", "t_k", "p_pa", "rho_kgm3"), USSA_GEOMETRIC)
def test_isa_matches_ussa1976_geometric_table(isa_jit, z_m, t_k, p_pa, rho_kgm3):
    air = isa_jit(atm.geopotential_altitude(jnp.float32(z_m)))
    np.testing.assert_allclose(air.temperature_k, t_k, rtol=1e-3)
    np.testing.assert_allclose(air.pressure_pa, p_pa, rtol=1e-3)
    np.testing.assert_allclose(air.density_kgm3, rho_kgm3, rtol=1e-3)


def test_isa_sea_level_speed_of_sound_and_8000_ft_density(isa_jit):
    np.testing.assert_allclose(isa_jit(0.0).speed_of_sound_mps, 340.294, rtol=1e-5)
    rho_8000ft = isa_jit(8000.0 * FT).density_kgm3
    np.testing.assert_allclose(rho_8000ft, 0.96287, rtol=1e-3)
    np.testing.assert_allclose(rho_8000ft / U.SLUG_FT3, 0.0018683, rtol=1e-3)


def test_isa_is_continuous_at_tropopause_and_clipped_at_limits(isa_jit):
    below, above = isa_jit(jnp.array([10999.0, 11001.0]))[:2]
    np.testing.assert_allclose(below[0], below[1], rtol=1e-3)
    np.testing.assert_allclose(above[0], above[1], rtol=1e-3)
    for outside, limit in [(-5000.0, -610.0), (30000.0, 20000.0)]:
        np.testing.assert_array_equal(
            np.asarray(isa_jit(outside)), np.asarray(isa_jit(limit)), err_msg=str(outside)
        )


def test_isa_temperature_offset_keeps_pressure_and_shifts_temperature(isa_jit):
    heights = jnp.array([0.0, 3000.0, 15000.0])
    std, hot = isa_jit(heights), isa_jit(heights, 20.0)
    np.testing.assert_allclose(hot.pressure_pa, std.pressure_pa, rtol=1e-7)
    np.testing.assert_allclose(hot.temperature_k, std.temperature_k + 20.0, rtol=1e-7)
    np.testing.assert_allclose(
        hot.density_kgm3, std.density_kgm3 * std.temperature_k / hot.temperature_k, rtol=1e-6
    )
    np.testing.assert_allclose(
        hot.speed_of_sound_mps,
        np.sqrt(atm.GAMMA_AIR * atm.R_AIR_JKGK * np.asarray(hot.temperature_k)),
        rtol=1e-6,
    )
    cold = isa_jit(0.0, -15.0)
    np.testing.assert_allclose(
        cold.density_kgm3, atm.P0_PA / (atm.R_AIR_JKGK * (atm.T0_K - 15.0)), rtol=1e-6
    )


def test_isa_broadcasts_and_vmaps(isa_jit):
    heights = jnp.linspace(0.0, 6000.0, 7)
    offsets = jnp.linspace(-20.0, 20.0, 7)
    batched = jax.vmap(atm.isa)(heights, offsets)
    direct = isa_jit(heights, offsets)
    for got, want in zip(batched, direct, strict=True):
        assert got.shape == (7,)
        np.testing.assert_allclose(got, want, rtol=1e-6)
    assert isa_jit(heights[:, None], offsets[None, :]).density_kgm3.shape == (7, 7)


def test_isa_follows_dtype_in_x64(isa_jit, step_jit):
    with jax.enable_x64(True):
        air64 = isa_jit(jnp.float64(5000.0))
        assert air64.pressure_pa.dtype == jnp.float64
        np.testing.assert_allclose(air64.pressure_pa, 54019.9, rtol=2e-6)
        assert isa_jit(np.float32(5000.0)).pressure_pa.dtype == jnp.float32
        state = atm.dryden_initial(jnp.float64)
        new_state, gust = step_jit(state, jax.random.key(0), 0.1, 50.0, 100.0, 10.0)
        assert gust.dtype == jnp.float64
        assert all(leaf.dtype == jnp.float64 for leaf in new_state)
    # An integer altitude gives JAX's default float (float32 unless x64 is on globally).
    assert isa_jit(1000).density_kgm3.dtype == jnp.zeros(()).dtype


# --- Air-data speeds ---------------------------------------------------------------------------


def test_cas_and_eas_equal_tas_at_sea_level_isa(air_data_jit):
    tas = jnp.linspace(0.0, 160.0, 17)
    cas, eas = air_data_jit(tas, 0.0, 0.0)
    np.testing.assert_allclose(cas, tas, rtol=1e-5)
    np.testing.assert_allclose(eas, tas, rtol=1e-6)


def test_cas_below_tas_aloft_and_above_eas(air_data_jit):
    tas = jnp.linspace(20.0, 160.0, 8)
    cas, eas = air_data_jit(tas, 3000.0, 0.0)
    assert np.all(cas < tas)
    # Compressibility: aloft, the impact pressure of a TAS exceeds that of its EAS at sea level,
    # so CAS > EAS; the gap vanishes as the Mach number goes to zero.
    assert np.all(cas > eas)
    cas_slow, eas_slow = air_data_jit(10.0, 3000.0, 0.0)
    np.testing.assert_allclose(cas_slow, 10.0 * math.sqrt(0.74225), rtol=1e-3)  # sqrt(sigma)
    np.testing.assert_allclose(cas_slow / eas_slow, 1.0, atol=1e-4)


def test_cas_reproduces_the_impact_pressure_at_sea_level(air_data_jit):
    tas = jnp.array([30.0, 90.0, 150.0])
    cas, _ = air_data_jit(tas, 4000.0, 10.0)
    np.testing.assert_allclose(
        atm.impact_pressure(cas, atm.isa(0.0)),
        atm.impact_pressure(tas, atm.isa(4000.0, 10.0)),
        rtol=1e-5,
    )


def test_hot_day_lowers_cas_and_eas_at_same_tas(air_data_jit):
    std = air_data_jit(100.0, 2000.0, 0.0)
    hot = air_data_jit(100.0, 2000.0, 25.0)
    assert hot[0] < std[0] and hot[1] < std[1]


def test_air_data_gradients_are_finite_in_hover(air_data_jit):
    grad = jax.jit(jax.grad(lambda v: air_data_jit(v, 500.0, 0.0)[0]))
    assert np.isfinite(grad(0.0))
    np.testing.assert_allclose(
        grad(1.0), math.sqrt(atm.isa(500.0).density_kgm3 / atm.RHO0_KGM3), 1e-3
    )


# --- Wind and discrete gust --------------------------------------------------------------------


def test_wind_body_rotates_steady_wind():
    psi = math.pi / 2  # heading east
    dcm_b_from_ned = jnp.array(
        [[math.cos(psi), math.sin(psi), 0.0], [-math.sin(psi), math.cos(psi), 0.0], [0, 0, 1.0]]
    )
    wind_ned = jnp.array([-10.0, 0.0, 2.0])  # from the north, and a downdraft
    np.testing.assert_allclose(atm.wind_body(wind_ned, dcm_b_from_ned), [0.0, 10.0, 2.0], atol=1e-5)


def test_one_minus_cosine_gust_shape():
    amplitude = jnp.array([3.0, -1.0, 5.0])
    gust = jax.jit(jax.vmap(atm.one_minus_cosine_gust, in_axes=(0, None, None, None)))
    t = jnp.array([0.0, 1.99, 2.0, 3.0, 4.0, 5.0, 6.0, 6.01, 9.0])
    values = np.asarray(gust(t, 2.0, 4.0, amplitude))
    assert values.shape == (9, 3)
    np.testing.assert_allclose(values[4], amplitude, rtol=1e-6)  # mid-length peak
    for i in (0, 1, 2, 6, 7, 8):  # before, at the ends, after
        np.testing.assert_allclose(values[i], 0.0, atol=1e-6)
    np.testing.assert_allclose(values[3], 0.5 * np.asarray(amplitude), rtol=1e-5)
    np.testing.assert_allclose(values[3], values[5], rtol=1e-5)


# --- Dryden turbulence -------------------------------------------------------------------------


def test_dryden_scales_low_altitude_formulas(scales_jit):
    h_ft, w20 = 50.0, W20_MODERATE_MPS
    sigma, length = scales_jit(h_ft * FT, w20)
    c = 0.177 + 0.000823 * h_ft
    np.testing.assert_allclose(length, FT * np.array([h_ft / c**1.2, h_ft / c**1.2, h_ft]), 1e-5)
    sigma_w = 0.1 * w20
    np.testing.assert_allclose(sigma, [sigma_w / c**0.4, sigma_w / c**0.4, sigma_w], rtol=1e-5)
    np.testing.assert_allclose(scales_jit(0.0, w20), scales_jit(10.0 * FT, w20), rtol=1e-6)


def test_dryden_scales_medium_altitude_and_blend(scales_jit):
    sigma, length = scales_jit(5000.0 * FT, W20_MODERATE_MPS)
    np.testing.assert_allclose(length, 1750.0 * FT, rtol=1e-6)
    np.testing.assert_allclose(sigma, (10.6 - 0.5 / 3.0) * FT, rtol=1e-5)  # MIL-F-8785C Fig. 7
    sigma, length = scales_jit(1500.0 * FT, W20_MODERATE_MPS)
    np.testing.assert_allclose(length, 0.5 * (1000.0 + 1750.0) * FT, rtol=1e-6)
    np.testing.assert_allclose(sigma, 0.5 * (0.1 * W20_MODERATE_MPS + 9.4 * FT), rtol=1e-5)
    light, moderate, severe, between, double = (
        scales_jit(5000.0 * FT, w20_kt * KT)[0] for w20_kt in (15.0, 30.0, 45.0, 22.5, 90.0)
    )
    np.testing.assert_allclose(between, 0.5 * (light + moderate), rtol=1e-5)
    np.testing.assert_allclose(double, 2.0 * severe, rtol=1e-5)
    np.testing.assert_allclose(severe, (23.0 + (23.6 - 23.0) / 3.0) * FT, rtol=1e-5)


def test_dryden_standard_deviations_match_sigma(dryden_run, scales_jit):
    std = dryden_run.std(axis=(1, 2))  # (conditions, 3)
    for i, (_, height) in enumerate(CONDITIONS):
        sigma, _ = scales_jit(height, W20_MODERATE_MPS)
        np.testing.assert_allclose(std[i], sigma, rtol=0.1, err_msg=f"condition {i}")
    assert np.all(np.abs(dryden_run.mean(axis=(1, 2))) < 0.1 * std)


def test_dryden_autocorrelation_matches_dryden_form(dryden_run, scales_jit):
    airspeed, height = CONDITIONS[0]
    gusts = dryden_run[0]  # (seeds, steps, 3)
    _, length = scales_jit(height, W20_MODERATE_MPS)
    for axis in range(3):
        lag = round(float(length[axis]) / (airspeed * DT_S))  # one scale length of travel
        x = gusts[:, :, axis]
        rho = np.mean(x[:, lag:] * x[:, :-lag]) / np.mean(x * x)
        xi = lag * airspeed * DT_S / float(length[axis])
        # MIL-F-8785C Dryden correlations: exp(-xi) for u; (1 - xi/2) exp(-xi) for v, w.
        expected = math.exp(-xi) if axis == 0 else (1.0 - 0.5 * xi) * math.exp(-xi)
        np.testing.assert_allclose(rho, expected, atol=0.05, err_msg=f"axis {axis}")


def test_dryden_zero_intensity_gives_exactly_zero(rollout_jit, step_jit):
    gusts = rollout_jit(jax.random.key(1), 0.0)
    assert np.all(np.asarray(gusts) == 0.0)
    state = atm.dryden_stationary(jax.random.key(2), jnp.float32)
    _, gust = step_jit(state, jax.random.key(3), 0.02, 50.0, 100.0, 0.0)
    assert np.all(np.asarray(gust) == 0.0)


def test_dryden_is_reproducible_and_finite_in_hover(rollout_jit):
    a = np.asarray(rollout_jit(jax.random.key(7), 15.0 * KT))
    b = np.asarray(rollout_jit(jax.random.key(7), 15.0 * KT))
    c = np.asarray(rollout_jit(jax.random.key(8), 15.0 * KT))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all(np.isfinite(a)) and np.any(a != 0.0)


def test_dryden_step_handles_standstill_and_huge_steps(step_jit):
    state = atm.dryden_stationary(jax.random.key(4), jnp.float32)
    for dt_s, airspeed in [(0.0, 0.0), (1e-6, 0.0), (10.0, 150.0)]:
        new_state, gust = step_jit(state, jax.random.key(5), dt_s, airspeed, 2.0, 20.0)
        assert np.all(np.isfinite(np.asarray(gust))), (dt_s, airspeed)
        assert all(np.all(np.isfinite(np.asarray(leaf))) for leaf in new_state)
    # A zero step leaves the filter where it was.
    new_state, _ = step_jit(state, jax.random.key(5), 0.0, 50.0, 100.0, 20.0)
    for got, want in zip(new_state, state, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-6)


def test_dryden_table_interpolation_is_jnp_interp_without_its_search_loop():
    """The Dryden scales' short-table interpolation gives jnp.interp's numbers bit for bit, on
    and between the breakpoints and beyond both ends, in one comparison instead of a loop."""
    xp = jnp.asarray(atm._POE_ALTITUDE_FT, jnp.float32)
    fp = jnp.asarray(atm._POE_SIGMA_FTPS[1], jnp.float32)
    x = jnp.concatenate([xp, 0.5 * (xp[1:] + xp[:-1]), jnp.asarray([-1e3, 0.0, 1e6], jnp.float32)])
    x = jnp.concatenate([x, jnp.nextafter(xp, xp + 1.0), jnp.nextafter(xp, xp - 1.0)])
    ours = jax.jit(jax.vmap(lambda v: atm._interp(v, xp, fp)))(x)
    np.testing.assert_array_equal(np.asarray(ours), np.asarray(jnp.interp(x, xp, fp)))
    hlo = jax.jit(lambda v: atm._interp(v, xp, fp)).lower(x[0]).compile().as_text()
    assert " while(" not in hlo
