"""Standard atmosphere, air-data speeds, steady wind, Dryden turbulence and discrete gusts.

Modelling assumptions:

- **Atmosphere.** ISA (ISO 2533:1975, identical to the U.S. Standard Atmosphere 1976 below 32 km):
  dry air as a perfect gas, hydrostatic equilibrium, constant gravity ``g0``. Troposphere with
  lapse rate -0.0065 K/m up to 11 km geopotential, isothermal lower stratosphere from 11 km to
  20 km. The altitude argument is *geopotential* altitude (the difference from geometric altitude
  is 0.1 % at 6 km) and is clipped to [-610 m (-2000 ft), 20 000 m].
- **Non-standard day (ISA + dT).** The altitude is read as pressure altitude: pressure follows the
  standard profile, the temperature is shifted by ``dT`` and the density follows from the gas law.
  This is the usual performance-data convention; it ignores the change of the geometric height of
  a pressure level on a hot or cold day.
- **Air-data speeds.** Subsonic isentropic pitot relation (Mach < 1), referenced to ISA sea level.
- **Turbulence.** Dryden form of MIL-F-8785C sec. 3.7 / MIL-HDBK-1797 App. A: linear translational
  gust velocities u, v, w only (the rotational gusts p, q, r are left out, because the rotor and
  wing loads are computed from the local air velocity). The scale lengths and intensities are the
  low-altitude ones below 1000 ft AGL, the medium/high-altitude ones above 2000 ft, and a linear
  blend of the two in between. The gust velocities are expressed directly in body axes (the
  "turbulence frame" is taken to coincide with the body frame); MIL-F-8785C defines the
  low-altitude components along the mean wind and the vertical, a distinction that only matters
  for steep attitudes near the ground. Height is floored at 10 ft and airspeed at 1 m/s, so the
  filters stay well-defined in a low hover. The filters are discretised exactly (a zero-order hold
  on the white noise): the discrete sequence has the continuous PSD's variance and
  autocorrelation at the sample instants for any step size. Turbulence is advanced once per
  environment step and held over the physics substeps.
- **Frames.** SI units and radians; earth axes are NED; body axes are x forward, y right, z down.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike, DTypeLike

from xv15gym.model import rng
from xv15gym.model import units as U

# --- ISA defining constants: ISO 2533:1975 / U.S. Standard Atmosphere 1976, Part 1.
R_AIR_JKGK = 287.05287  # specific gas constant of dry air, J/(kg K)
G0_MPS2 = U.G0  # standard gravity, m/s^2
GAMMA_AIR = 1.4  # ratio of specific heats, -
T0_K = 288.15  # sea-level temperature, K
P0_PA = 101325.0  # sea-level pressure, Pa
LAPSE_KPM = -0.0065  # troposphere temperature gradient, K/m
H_TROPOPAUSE_M = 11000.0  # geopotential altitude of the tropopause, m
H_MIN_M = -610.0  # lower altitude limit of the model (-2000 ft), m
H_MAX_M = 20000.0  # top of the isothermal layer, m
R_EARTH_M = 6356766.0  # effective Earth radius for geopotential altitude, m (USSA 1976 eq. 18)

# Derived once from the constants above (not independent data).
RHO0_KGM3 = P0_PA / (R_AIR_JKGK * T0_K)  # 1.225 kg/m^3
A0_MPS = math.sqrt(GAMMA_AIR * R_AIR_JKGK * T0_K)  # 340.294 m/s
T_TROPOPAUSE_K = T0_K + LAPSE_KPM * H_TROPOPAUSE_M  # 216.65 K
_TROPO_EXPONENT = -G0_MPS2 / (LAPSE_KPM * R_AIR_JKGK)  # 5.25588, -
P_TROPOPAUSE_PA = P0_PA * (T_TROPOPAUSE_K / T0_K) ** _TROPO_EXPONENT  # 22632.06 Pa

# --- Dryden turbulence data, MIL-F-8785C sec. 3.7 (repeated in MIL-HDBK-1797 App. A).
_L_HIGH_FT = 1750.0  # medium/high-altitude scale length L_u = L_v = L_w, ft
_H_LOW_FT = 1000.0  # top of the low-altitude model, ft AGL
_H_HIGH_FT = 2000.0  # bottom of the medium/high-altitude model, ft AGL
_H_FLOOR_FT = 10.0  # height floor of the low-altitude formulas, ft
_V_FLOOR_MPS = 1.0  # airspeed floor of the shaping filters, m/s
# MIL-F-8785C Fig. 7, p. 49: medium/high-altitude rms intensity sigma_u = sigma_v = sigma_w (ft/s)
# against altitude (ft) for the probabilities of exceedance 1e-2, 1e-3 and 1e-5, which MIL-F-8785C
# sec. 3.7 pairs with light, moderate and severe turbulence (W20 = 15, 30, 45 kt). Digitised
# values as tabulated in JSBSim src/models/atmosphere/FGWinds.cpp (POE_Table rows 3, 4, 6).
_POE_ALTITUDE_FT = np.array(
    [500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0, 65000.0, 75000.0,
     80000.0]
)  # fmt: skip
_POE_SIGMA_FTPS = np.array(
    [
        [6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0],  # light, 1e-2
        [8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0],  # moderate, 1e-3
        [15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1],  # severe, 1e-5
    ]
)
_W20_LEVELS_KT = np.array([15.0, 30.0, 45.0])  # light, moderate, severe wind at 20 ft, kt

_SQRT3 = math.sqrt(3.0)


class AirState(NamedTuple):
    """Local air properties; every field has the shape of the broadcast inputs.

    Attributes:
        density_kgm3: Air density rho, kg/m^3.
        pressure_pa: Static pressure p, Pa.
        temperature_k: Static temperature T, K.
        speed_of_sound_mps: Speed of sound a, m/s.
    """

    density_kgm3: jax.Array
    pressure_pa: jax.Array
    temperature_k: jax.Array
    speed_of_sound_mps: jax.Array


class DrydenState(NamedTuple):
    """Normalised states of the Dryden shaping filters.

    The states are scaled so that their stationary covariance is the identity whatever the airspeed
    and scale length: a change of flight condition changes only the step's transition, never the
    state's variance, and a stationary start is a standard-normal draw (``dryden_stationary``).

    Attributes:
        u: Longitudinal filter state (first order), shape ``()``, -.
        v: Lateral filter states (second order), shape ``(2,)``, -.
        w: Vertical filter states (second order), shape ``(2,)``, -.
    """

    u: jax.Array
    v: jax.Array
    w: jax.Array


def _float_dtype(*values: ArrayLike) -> np.dtype:
    """Floating dtype of the inputs: theirs if floating, else JAX's default float."""
    return jnp.result_type(*values, float)


def _safe_sqrt(x: jax.Array) -> jax.Array:
    """sqrt of a quantity that is >= 0 up to rounding; 0 (with a zero gradient) where x <= 0."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def geopotential_altitude(geometric_altitude_m: ArrayLike) -> jax.Array:
    """Geopotential altitude of a geometric altitude above mean sea level.

    Source: U.S. Standard Atmosphere 1976, eq. 18, H = r0 Z / (r0 + Z) with r0 = 6 356 766 m.

    Args:
        geometric_altitude_m: Geometric altitude Z, m; any shape.

    Returns:
        Geopotential altitude H, m; same shape, in the input's floating dtype.
    """
    z = jnp.asarray(geometric_altitude_m, _float_dtype(geometric_altitude_m))
    return R_EARTH_M * z / (R_EARTH_M + z)


def isa(altitude_m: ArrayLike, temperature_offset_k: ArrayLike = 0.0) -> AirState:
    """ISA air properties at a geopotential (pressure) altitude, optionally on an ISA + dT day.

    Source: U.S. Standard Atmosphere 1976, eqs. 23 (T), 33a/33b (p), 42 (rho) and 50 (a); the same
    layers as ISO 2533:1975.

    Args:
        altitude_m: Geopotential altitude H, m; any shape; clipped to [-610, 20000] m.
        temperature_offset_k: Temperature deviation dT from ISA, K; broadcasts with altitude.

    Returns:
        AirState with the broadcast shape of the inputs, in their floating dtype.
    """
    dtype = _float_dtype(altitude_m, temperature_offset_k)
    h = jnp.clip(jnp.asarray(altitude_m, dtype), H_MIN_M, H_MAX_M)
    dt = jnp.asarray(temperature_offset_k, dtype)

    # Each layer is evaluated on altitudes clipped to its own range, so that the branch not taken
    # stays finite and jnp.where gives clean gradients.
    h_tropo = jnp.minimum(h, H_TROPOPAUSE_M)
    t_tropo = T0_K + LAPSE_KPM * h_tropo
    p_tropo = P0_PA * (t_tropo / T0_K) ** _TROPO_EXPONENT
    h_strat = jnp.maximum(h - H_TROPOPAUSE_M, 0.0)
    p_strat = P_TROPOPAUSE_PA * jnp.exp(-G0_MPS2 * h_strat / (R_AIR_JKGK * T_TROPOPAUSE_K))

    in_troposphere = h <= H_TROPOPAUSE_M
    temperature = jnp.where(in_troposphere, t_tropo, T_TROPOPAUSE_K) + dt
    pressure = jnp.where(in_troposphere, p_tropo, p_strat)
    temperature, pressure = jnp.broadcast_arrays(temperature, pressure)
    return AirState(
        density_kgm3=pressure / (R_AIR_JKGK * temperature),
        pressure_pa=pressure,
        temperature_k=temperature,
        speed_of_sound_mps=jnp.sqrt(GAMMA_AIR * R_AIR_JKGK * temperature),
    )


def impact_pressure(true_airspeed_mps: ArrayLike, air: AirState) -> jax.Array:
    """Pitot impact pressure q_c = p_t - p of a subsonic flow.

    Source: isentropic (St Venant) pitot relation, q_c = p [(1 + (gamma-1)/2 M^2)^(gamma/(gamma-1))
    - 1]; Gracey, NASA RP-1046 (1980), ch. 2.

    Args:
        true_airspeed_mps: True airspeed magnitude V, m/s; valid for Mach < 1.
        air: Local air state (``isa``).

    Returns:
        Impact pressure q_c, Pa; broadcast shape of the inputs.
    """
    mach_sq = (jnp.asarray(true_airspeed_mps) / air.speed_of_sound_mps) ** 2
    # expm1/log1p keep q_c accurate at low Mach, where (1 + x)^k - 1 would cancel in float32.
    k = GAMMA_AIR / (GAMMA_AIR - 1.0)
    return air.pressure_pa * jnp.expm1(k * jnp.log1p(0.5 * (GAMMA_AIR - 1.0) * mach_sq))


def calibrated_airspeed(true_airspeed_mps: ArrayLike, air: AirState) -> jax.Array:
    """Calibrated airspeed: the sea-level ISA speed that gives the same impact pressure.

    Source: subsonic CAS relation, V_c = a0 sqrt(2/(gamma-1) [(q_c/p0 + 1)^((gamma-1)/gamma) - 1]);
    Gracey, NASA RP-1046 (1980), ch. 2 (the pitot relation with p, a -> p0, a0).

    Args:
        true_airspeed_mps: True airspeed magnitude V, m/s; valid for Mach < 1.
        air: Local air state (``isa``).

    Returns:
        Calibrated airspeed V_c, m/s (>= 0); broadcast shape of the inputs.
    """
    qc = impact_pressure(true_airspeed_mps, air)
    k = (GAMMA_AIR - 1.0) / GAMMA_AIR
    bracket = jnp.expm1(k * jnp.log1p(qc / P0_PA))
    return A0_MPS * _safe_sqrt(2.0 / (GAMMA_AIR - 1.0) * bracket)


def equivalent_airspeed(true_airspeed_mps: ArrayLike, air: AirState) -> jax.Array:
    """Equivalent airspeed, the sea-level speed with the same dynamic pressure.

    Source: V_e = V sqrt(rho / rho0) (equal dynamic pressure); Gracey, NASA RP-1046 (1980), ch. 2.

    Args:
        true_airspeed_mps: True airspeed V, m/s.
        air: Local air state (``isa``).

    Returns:
        Equivalent airspeed V_e, m/s; broadcast shape of the inputs.
    """
    return jnp.asarray(true_airspeed_mps) * jnp.sqrt(air.density_kgm3 / RHO0_KGM3)


def wind_body(wind_ned_mps: ArrayLike, dcm_b_from_ned: ArrayLike) -> jax.Array:
    """Steady wind rotated from earth (NED) into body axes.

    Source: vector transformation v_b = C_b/n v_n.

    Args:
        wind_ned_mps: Wind velocity (air-mass velocity over the ground), NED, shape ``(3,)``, m/s.
        dcm_b_from_ned: Direction-cosine matrix from NED to body axes, shape ``(3, 3)``.

    Returns:
        Wind velocity in body axes, shape ``(3,)``, m/s.
    """
    return jnp.asarray(dcm_b_from_ned) @ jnp.asarray(wind_ned_mps)


def dryden_scales(altitude_m: ArrayLike, w20_mps: ArrayLike) -> tuple[jax.Array, jax.Array]:
    """Dryden rms intensities and scale lengths of the u, v, w gust components.

    Source: MIL-F-8785C sec. 3.7 and Figs. 7, 10, 11 (MIL-HDBK-1797 App. A): below
    1000 ft L_u = L_v = h/(0.177 + 0.000823 h)^1.2, L_w = h (ft), sigma_w = 0.1 W20,
    sigma_u = sigma_v = sigma_w/(0.177 + 0.000823 h)^0.4; above 2000 ft L = 1750 ft and
    sigma_u = sigma_v = sigma_w from Fig. 7 at the exceedance probability of the intensity.

    MIL-HDBK-1797 writes the v filter with 2 L_v and L_v = L_u/2; that is the same filter as
    MIL-F-8785C's L_v = L_u used here. Between 1000 and 2000 ft both the lengths and the
    intensities are blended linearly from their 1000 ft values to the medium/high-altitude ones.
    The medium/high-altitude intensity is interpolated linearly in W20 between 0 and the light,
    moderate and severe curves (15, 30, 45 kt) and scaled in proportion to W20 above 45 kt.

    Args:
        altitude_m: Height above ground level, m, scalar; floored at 10 ft.
        w20_mps: Wind speed at 20 ft AGL defining the intensity, m/s, scalar (>= 0).

    Returns:
        ``(sigma_mps, length_m)``: rms gust velocities and scale lengths of (u, v, w), each of
        shape ``(3,)``, in m/s and m.
    """
    dtype = _float_dtype(altitude_m, w20_mps)
    h_ft = jnp.maximum(jnp.asarray(altitude_m, dtype) / U.FT, _H_FLOOR_FT)
    w20 = jnp.maximum(jnp.asarray(w20_mps, dtype), 0.0)

    h_low = jnp.minimum(h_ft, _H_LOW_FT)
    c = 0.177 + 0.000823 * h_low
    length_u_low_ft = h_low / c**1.2
    sigma_w_low = 0.1 * w20
    sigma_u_low = sigma_w_low / c**0.4

    altitude_table_ft = jnp.asarray(_POE_ALTITUDE_FT, dtype)
    sigma_levels = jnp.stack(
        [
            _interp(h_ft, altitude_table_ft, jnp.asarray(row * U.FT, dtype))
            for row in _POE_SIGMA_FTPS
        ]
    )
    w20_levels = jnp.asarray(_W20_LEVELS_KT * U.KT, dtype)
    sigma_high = jnp.where(
        w20 <= w20_levels[-1],
        _interp(
            w20,
            jnp.concatenate([jnp.zeros((1,), dtype), w20_levels]),
            jnp.concatenate([jnp.zeros((1,), dtype), sigma_levels]),
        ),
        sigma_levels[-1] * w20 / w20_levels[-1],
    )

    blend = jnp.clip((h_ft - _H_LOW_FT) / (_H_HIGH_FT - _H_LOW_FT), 0.0, 1.0)
    length_u = U.FT * (length_u_low_ft + blend * (_L_HIGH_FT - length_u_low_ft))
    length_w = U.FT * (h_low + blend * (_L_HIGH_FT - h_low))
    sigma_u = sigma_u_low + blend * (sigma_high - sigma_u_low)
    sigma_w = sigma_w_low + blend * (sigma_high - sigma_w_low)
    return (
        jnp.stack([sigma_u, sigma_u, sigma_w]),
        jnp.stack([length_u, length_u, length_w]),
    )


def _interp(x: jax.Array, xp: jax.Array, fp: jax.Array) -> jax.Array:
    """``jnp.interp(x, xp, fp)`` for a short table, the same arithmetic with the interval found
    by comparing against every breakpoint, which for a few points is cheaper than a binary
    search (the Dryden scales are looked up once per env step)."""
    i = jnp.clip(jnp.searchsorted(xp, x, side="right", method="compare_all"), 1, xp.shape[0] - 1)
    df = fp[i] - fp[i - 1]
    dx = xp[i] - xp[i - 1]
    delta = x - xp[i - 1]
    dx0 = jnp.abs(dx) <= np.spacing(np.finfo(xp.dtype).eps)
    f = jnp.where(dx0, fp[i - 1], fp[i - 1] + (delta / jnp.where(dx0, 1, dx)) * df)
    f = jnp.where(x < xp[0], fp[0], f)
    return jnp.where(x > xp[-1], fp[-1], f)


def dryden_initial(dtype: DTypeLike | None = None) -> DrydenState:
    """Filter states at rest (no turbulence yet); the filters settle within a few L/V.

    Args:
        dtype: Floating dtype of the states; JAX's default float when None.

    Returns:
        DrydenState of zeros.
    """
    return DrydenState(u=jnp.zeros((), dtype), v=jnp.zeros((2,), dtype), w=jnp.zeros((2,), dtype))


def dryden_stationary(key: jax.Array, dtype: DTypeLike | None = None) -> DrydenState:
    """Filter states drawn from the stationary distribution, for a start in developed turbulence.

    The normalised states have identity stationary covariance, so this is a standard-normal draw.

    Args:
        key: PRNG key.
        dtype: Floating dtype of the states; JAX's default float when None.

    Returns:
        DrydenState with independent N(0, 1) entries.
    """
    z = rng.normal(key, 5, dtype)
    return DrydenState(u=z[0], v=z[1:3], w=z[3:5])


def _first_order_step(z: jax.Array, delta: jax.Array, noise: jax.Array) -> jax.Array:
    """Exact step of the unit-variance Gauss-Markov process dz/dt' = -z + sqrt(2) n, t' = tV/L."""
    return jnp.exp(-delta) * z + _safe_sqrt(-jnp.expm1(-2.0 * delta)) * noise


def _lower_gamma3(x: jax.Array) -> jax.Array:
    """Regularised lower incomplete gamma P(3, x) = 1 - e^-x (1 + x + x^2/2), accurate at small x.

    Source: DLMF 8.7.1 series e^-x sum_{n>=3} x^n/n! below x = 1 (truncated after x^12, relative
    error < 1e-9), closed form above, where its cancellation costs less than a factor 15.
    """
    x_small = jnp.minimum(x, 1.0)
    series = jnp.zeros_like(x_small)
    for n in range(12, 2, -1):
        series = series * x_small + 1.0 / math.factorial(n)
    small = jnp.exp(-x_small) * x_small**3 * series
    large = -jnp.expm1(-x) - jnp.exp(-x) * x * (1.0 + 0.5 * x)
    return jnp.where(x < 1.0, small, large)


def _second_order_step(z: jax.Array, delta: jax.Array, noise: jax.Array) -> jax.Array:
    """Exact step of the Dryden v/w shaping filter in normalised states.

    With t' = tV/L, G(s') = (1 + sqrt(3) s')/(1 + s')^2 is realised as z1' = z2,
    z2' = -z1 - 2 z2 + 2 n (unit white noise n), which has identity stationary covariance and
    output y = (z1 + sqrt(3) z2)/2 of unit variance. The step is z+ = Phi z + chol(I - Phi Phi^T) e
    with Phi = e^-d [[1 + d, d], [-d, 1 - d]] (double pole at -1), d = dt V / L.
    """
    decay = jnp.exp(-delta)
    z1 = decay * ((1.0 + delta) * z[0] + delta * z[1])
    z2 = decay * (-delta * z[0] + (1.0 - delta) * z[1])
    # Process covariance Q = I - Phi Phi^T in closed form; with x = 2d:
    # q11 = P(3, x) ~ 4d^3/3, q12 = x^2/2 e^-x, q22 = 1 - e^-x (1 - x + x^2/2) ~ 4d.
    x = 2.0 * delta
    q11 = _lower_gamma3(x)
    q12 = 0.5 * x**2 * jnp.exp(-x)
    q22 = -jnp.expm1(-x) + jnp.exp(-x) * x * (1.0 - 0.5 * x)
    l11 = _safe_sqrt(q11)
    has_noise = l11 > 0
    l21 = jnp.where(has_noise, q12 / jnp.where(has_noise, l11, 1.0), 0.0)
    l22 = _safe_sqrt(q22 - l21**2)
    return jnp.stack([z1 + l11 * noise[0], z2 + l21 * noise[0] + l22 * noise[1]])


def _second_order_output(z: jax.Array) -> jax.Array:
    """Unit-variance output y = (z1 + sqrt(3) z2)/2 of the normalised v/w filter."""
    return 0.5 * (z[0] + _SQRT3 * z[1])


def dryden_step(
    state: DrydenState,
    key: jax.Array,
    dt_s: ArrayLike,
    airspeed_mps: ArrayLike,
    altitude_m: ArrayLike,
    w20_mps: ArrayLike,
) -> tuple[DrydenState, jax.Array]:
    """Advance the Dryden turbulence filters by one step and return the gust velocity.

    Source: MIL-F-8785C sec. 3.7, Dryden forms (MIL-HDBK-1797 App. A):
    H_u = sigma_u sqrt(2 L_u/(pi V)) / (1 + L_u s/V), H_v,w = sigma sqrt(L/(pi V))
    (1 + sqrt(3) L s/V)/(1 + L s/V)^2, discretised exactly for white-noise input held over dt.

    Args:
        state: Filter states; their dtype sets the dtype of the outputs.
        key: PRNG key for this step's white noise.
        dt_s: Step length dt, s (> 0).
        airspeed_mps: True airspeed magnitude V, m/s; floored at 1 m/s.
        altitude_m: Height above ground level, m; floored at 10 ft.
        w20_mps: Turbulence intensity as the wind speed at 20 ft AGL, m/s (MIL-F-8785C light,
            moderate, severe: 15, 30, 45 kt = 7.72, 15.43, 23.15 m/s); 0 gives no turbulence.

    Returns:
        ``(new_state, gust_velocity_body_mps)``: the advanced states and the gust (air-mass)
        velocity (u_g, v_g, w_g) in body axes, shape ``(3,)``, m/s. Add it to the steady wind
        before forming the air-relative velocity.
    """
    dtype = state.u.dtype
    sigma, length = dryden_scales(jnp.asarray(altitude_m, dtype), jnp.asarray(w20_mps, dtype))
    speed = jnp.maximum(jnp.asarray(airspeed_mps, dtype), _V_FLOOR_MPS)
    delta = jnp.asarray(dt_s, dtype) * speed / length
    noise = rng.normal(key, 5, dtype)
    # The v and w filters in one call, on arrays over the two axes (columns): one kernel per
    # operation for both instead of one each.
    vw = _second_order_step(
        jnp.stack([state.v, state.w], axis=-1),
        delta[1:],
        jnp.stack([noise[1:3], noise[3:5]], axis=-1),
    )
    new_state = DrydenState(
        u=_first_order_step(state.u, delta[0], noise[0]), v=vw[:, 0], w=vw[:, 1]
    )
    unit_gust = jnp.stack(
        [new_state.u, _second_order_output(new_state.v), _second_order_output(new_state.w)]
    )
    return new_state, sigma * unit_gust


def one_minus_cosine_gust(
    t_s: ArrayLike, start_s: ArrayLike, length_s: ArrayLike, amplitude_mps: ArrayLike
) -> jax.Array:
    """Discrete 1-cosine gust velocity at time t.

    Source: MIL-F-8785C sec. 3.7 / MIL-HDBK-1797 App. A, v = (v_m/2)(1 - cos(pi x/d_m)) for
    0 <= x <= 2 d_m, written in time with the whole gust length_s = 2 d_m / V.

    Args:
        t_s: Time t, s, scalar.
        start_s: Time the gust starts, s.
        length_s: Duration of the whole gust (zero to peak to zero), s (> 0).
        amplitude_mps: Peak gust velocity v_m, any shape (e.g. ``(3,)`` in NED or body axes, as
            the caller chooses), m/s.

    Returns:
        Gust velocity, shape of ``amplitude_mps``, m/s: the amplitude at start + length/2, zero
        before the start and after start + length.
    """
    amplitude = jnp.asarray(amplitude_mps)
    dtype = _float_dtype(t_s, start_s, length_s, amplitude)
    elapsed = jnp.asarray(t_s, dtype) - jnp.asarray(start_s, dtype)
    length = jnp.maximum(jnp.asarray(length_s, dtype), jnp.finfo(dtype).tiny)
    phase = jnp.clip(elapsed / length, 0.0, 1.0)
    shape = jnp.where(
        (elapsed >= 0.0) & (elapsed <= length), 0.5 * (1.0 - jnp.cos(2.0 * jnp.pi * phase)), 0.0
    )
    return (shape * amplitude).astype(dtype)
