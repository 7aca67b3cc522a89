"""Scaling thermostat (paper Eq. 14; sheet §7), a pure transform ``state -> state``.

    T_i' = T_i T0 / T_bar,      u_i <- u_i + k_B (T_i' - T_i)

T_bar is the mass-weighted mean temperature (equal to the particle mean for equal masses).
At fixed rho_i the update is exactly consistent with u = k_B T - a rho. With the cohesion
option (:mod:`jaxsph.cohesion`) u = k_B T - a rho_bar, and rho_bar takes rho's place.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import eos
from .state import State, cohesive_density


def mean_temperature(T, mass):
    """Mass-weighted mean temperature sum m T / sum m."""
    return jnp.sum(mass * T) / jnp.sum(mass)


def scaled_temperatures(T, mass, T0):
    """T_i' = T_i T0 / T_bar (paper Eq. 14)."""
    return T * (T0 / mean_temperature(T, mass))


def scale_temperatures(u, rho, mass, T0, a, k_B):
    """Internal energies after scaling every T_i by T0 / T_bar (paper Eq. 14)."""
    T = eos.temperature(u, rho, a, k_B)
    return u + k_B * (scaled_temperatures(T, mass, T0) - T)


@jax.jit
def apply_thermostat(state: State, params) -> State:
    """The thermostat as a pure state transform; T is refreshed, P and c are left to the caller."""
    rho = cohesive_density(state)
    u = scale_temperatures(state.u, rho, state.mass, params.T0, params.a, params.k_B)
    return state._replace(u=u, T=eos.temperature(u, rho, params.a, params.k_B))
