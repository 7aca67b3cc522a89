"""Particle state: a frozen pytree (NamedTuple) of arrays.

Primary fields are evolved (pos, vel, u); the others are derived at the last force
evaluation and kept because the timestep criteria and outputs need them.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class State(NamedTuple):
    """SPH particles. Shapes: N particles, d dimensions.

    - ``pos`` [N, d], ``vel`` [N, d], ``u`` [N] specific internal energy, ``mass`` [N].
    - ``h`` [N] support radius, ``rho`` [N] corrected density, ``f`` [N] grad-h factor.
    - ``T``, ``P``, ``c`` [N]: temperature, pressure, sound speed (van der Waals).
    - ``acc`` [N, d], ``dudt`` [N] (hydro + viscous), ``dudt_cond`` [N] (Eq. 9),
      ``vsig`` [N] maximum signal velocity, ``drho_dt`` [N] (predicts the next h).
    - ``ids`` [N] stable particle ids; ``time``, ``step``, ``dt`` (the next step's Δt) scalars.
    """

    pos: jnp.ndarray
    vel: jnp.ndarray
    u: jnp.ndarray
    mass: jnp.ndarray
    h: jnp.ndarray
    rho: jnp.ndarray
    f: jnp.ndarray
    T: jnp.ndarray
    P: jnp.ndarray
    c: jnp.ndarray
    acc: jnp.ndarray
    dudt: jnp.ndarray
    dudt_cond: jnp.ndarray
    vsig: jnp.ndarray
    drho_dt: jnp.ndarray
    ids: jnp.ndarray
    time: jnp.ndarray
    step: jnp.ndarray
    dt: jnp.ndarray

    @property
    def n(self) -> int:
        return self.pos.shape[0]

    @property
    def dim(self) -> int:
        return self.pos.shape[1]


def kinetic_energy(state: State):
    """E_kin = Σ m v² / 2."""
    return 0.5 * jnp.sum(state.mass * jnp.sum(state.vel**2, axis=1))


def internal_energy_total(state: State):
    """E_int = Σ m u."""
    return jnp.sum(state.mass * state.u)
