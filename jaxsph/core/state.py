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
    - ``rho_coh`` [N]: the long-range density ρ̄ of the cohesion option
      (:mod:`jaxsph.physics.cohesion`, ``Config.cohesion_range`` > 1); None otherwise, so the
      default run's pytree (and its checkpoints) hold no extra leaf.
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
    rho_coh: jnp.ndarray | None = None

    @property
    def n(self) -> int:
        return self.pos.shape[0]

    @property
    def dim(self) -> int:
        return self.pos.shape[1]


def cohesive_density(state: State):
    """The density of the cohesive terms, u = k_B T - a rho_a (paper Eq. 12): ``rho_coh``
    with the cohesion option, else ``rho``."""
    return state.rho if state.rho_coh is None else state.rho_coh


def kinetic_energy(state: State):
    """E_kin = Σ m v² / 2."""
    return 0.5 * jnp.sum(state.mass * jnp.sum(state.vel**2, axis=1))


def internal_energy_total(state: State):
    """E_int = Σ m u."""
    return jnp.sum(state.mass * state.u)
