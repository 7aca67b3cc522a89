"""van der Waals equation of state in reduced units (docs/equations.md §6; paper Eqs. 11, 12).

    P = rho k T / (1 - b rho) - a rho^2          (Eq. 11)
    u = k T - a rho,  so  T = (u + a rho) / k      (Eq. 12, c_v = k)
    c_s^2 = 2 k T / (1 - b rho)^2 - 2 a rho         (adiabatic, c_v = k; clamped at >= 0)

Critical point: T_c = 8a / (27 b k), rho_c = 1 / (3b), P_c = a / (27 b^2).
"""

from __future__ import annotations

import jax.numpy as jnp


def temperature(u, rho, a, k_B):
    """T(u, rho) = (u + a rho) / k (paper Eq. 12)."""
    return (u + a * rho) / k_B


def internal_energy(T, rho, a, k_B):
    """u(T, rho) = k T - a rho (paper Eq. 12)."""
    return k_B * T - a * rho


def pressure(rho, T, a, b, k_B):
    """P(rho, T) = rho k T / (1 - b rho) - a rho^2 (paper Eq. 11)."""
    return rho * k_B * T / (1.0 - b * rho) - a * rho * rho


def thermal_pressure(rho, T, b, k_B):
    """The repulsive (thermal) part of Eq. 11, P_th = rho k T / (1 - b rho); the cohesion
    option (:mod:`jaxsph.physics.cohesion`) takes the -a rho^2 part from the long-range density."""
    return rho * k_B * T / (1.0 - b * rho)


def thermal_sound_speed(rho, T, b, k_B):
    """c_th = sqrt((dP_th/drho)_s) = sqrt(2 k T) / (1 - b rho), c_v = k: the vdW adiabatic
    c with its -2 a rho left out, an upper bound (c_th^2 = c_s^2 + 2 a rho) used as the signal
    speed of the cohesion option (the cohesive force, smoothed over H, does not stiffen or
    soften modes of wavelength ~h)."""
    pos = T > 0.0
    return jnp.where(pos, jnp.sqrt(2.0 * k_B * jnp.where(pos, T, 1.0)), 0.0) / (1.0 - b * rho)


def sound_speed_sq(rho, T, a, b, k_B):
    """Adiabatic c_s^2 = (dP/drho)_s = 2 k T / (1 - b rho)^2 - 2 a rho for c_v = k
    (docs/equations.md §6)."""
    return 2.0 * k_B * T / (1.0 - b * rho) ** 2 - 2.0 * a * rho


def isothermal_sound_speed_sq(rho, T, a, b, k_B):
    """c_T^2 = (dP/drho)_T = k T / (1 - b rho)^2 - 2 a rho (negative inside the spinodal)."""
    return k_B * T / (1.0 - b * rho) ** 2 - 2.0 * a * rho


def sound_speed(rho, T, a, b, k_B):
    """c = sqrt(max(c_s^2, 0)), with a gradient-safe clamp (docs/equations.md §4, open point 2)."""
    c2 = sound_speed_sq(rho, T, a, b, k_B)
    pos = c2 > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, c2, 1.0)), 0.0)


def u_min(a, b):
    """Lowest admissible specific internal energy u_min = -a / b (T > 0, rho < 1/b)."""
    return -a / b


def critical_point(a=2.0, b=0.5, k_B=1.0):
    """(T_c, rho_c, P_c) = (8a/(27bk), 1/(3b), a/(27b^2)); (32/27, 2/3, 8/27) by default."""
    return 8.0 * a / (27.0 * b * k_B), 1.0 / (3.0 * b), a / (27.0 * b * b)


def spinodal_temperature(rho, a=2.0, b=0.5, k_B=1.0):
    """Isothermal spinodal k T = 2 a rho (1 - b rho)^2; T = rho (2 - rho)^2 by default."""
    return 2.0 * a * rho * (1.0 - b * rho) ** 2 / k_B
