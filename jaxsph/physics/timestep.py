"""Timestep criteria (paper Eq. 13; docs/equations.md §7) plus the explicit-conduction limit.

    dt_i = min[ sqrt(2 eta1 h_i / |a_i|),  eta2 h_i / v_i^sig,  eta3 (u_i - u_min) / |du_i/dt|,
                eta_c rho_i k_B h_i^2 / kappa_i,  dt_max ]

The global step is the minimum over particles (every step is a synchronisation point).
|du/dt| is the total rate (hydro + viscous + conduction).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxsph.physics import eos


def _limit(num, den):
    """num / den with den = 0 mapped to +inf."""
    ok = den > 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), jnp.inf)


def particle_timesteps(state, params, *, dynamic: bool, conduction: bool):
    """Per-particle Δt_i of Eq. 13 (without the Δt_max cap)."""
    h = state.h
    dt = jnp.full(h.shape, jnp.inf, dtype=h.dtype)
    if dynamic:
        amag = jnp.sqrt(jnp.sum(state.acc**2, axis=1))
        dt = jnp.minimum(dt, jnp.sqrt(_limit(2.0 * params.eta_acc * h, amag)))
        dt = jnp.minimum(dt, _limit(params.eta_courant * h, state.vsig))
    dudt = jnp.abs(state.dudt + state.dudt_cond)
    du = state.u - eos.u_min(params.a, params.b)
    dt = jnp.minimum(dt, _limit(params.eta_u * du, dudt))
    if conduction:
        kappa = jnp.broadcast_to(params.kappa, h.shape)
        dt = jnp.minimum(dt, _limit(params.eta_cond * state.rho * params.k_B * h * h, kappa))
    return dt


def global_timestep(state, params, *, dynamic: bool, conduction: bool):
    """Δt = min(Δt_max, min_i Δt_i)."""
    dt_i = particle_timesteps(state, params, dynamic=dynamic, conduction=conduction)
    return jnp.minimum(params.dt_max, jnp.min(dt_i))


def of_config(state, params, cfg):
    """Per-particle Δt_i of Eq. 13 with the criteria ``cfg`` (a Config) enables."""
    return particle_timesteps(
        state,
        params,
        dynamic=not cfg.fixed_particles,
        conduction=cfg.use_conduction,
    )
