"""Scaling thermostat (paper Eq. 14), a pure transform ``state -> state``.

    T_i' = T_i T0 / T_bar,      u_i <- u_i + k_B (T_i' - T_i)

T_bar is the mass-weighted mean temperature (equal to the particle mean for equal masses).
At fixed rho_i the update is exactly consistent with u = k_B T - a rho. With the cohesion
option (:mod:`jaxsph.physics.cohesion`) u = k_B T - a rho_bar, and rho_bar takes rho's place.

Beyond the paper (its outlook asks for finite quench rates), two options generalise the
factor T0 / T_bar, both pure and differentiable in their parameters:

- a **Berendsen-type relaxation** with time ``thermostat_tau`` τ_T (Berendsen et al. 1984,
  dT_bar/dt = (T0 - T_bar)/τ_T): per step of length Δt every T_i is multiplied by

      λ² = 1 + w (T0 / T_bar - 1),     w = min(Δt / τ_T, 1),

  so τ_T ≤ Δt is the paper's scaling thermostat (to rounding) and larger τ_T lets T_bar
  relax towards T0 over about τ_T;
- a **target schedule** T0(t) from ``quench_from`` T_s over ``quench_time`` τ_q: a linear
  ramp T0(t) = T_s + (T0 - T_s) min(t / τ_q, 1), or (``quench_exponential``) the approach
  T0(t) = T0 + (T_s - T0) exp(-t / τ_q).

With neither option the compiled step is the paper's thermostat op for op.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsph.core.state import State, cohesive_density
from jaxsph.physics import eos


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


def schedule_on(cfg) -> bool:
    """Static: does ``cfg`` compile the quench schedule or the Berendsen relaxation."""
    return cfg.use_quench or cfg.use_berendsen


def target_temperature(t, params, cfg):
    """The thermostat's target T0(t) at time ``t``: ``params.T0`` without a quench, else the
    linear ramp T_s + (T0 - T_s) min(t/τ_q, 1) or the exponential approach
    T0 + (T_s - T0) exp(-t/τ_q) (T_s = ``quench_from``, τ_q = ``quench_time``)."""
    if not cfg.use_quench:
        return params.T0
    T_s, tau_q = params.quench_from, params.quench_time
    if cfg.quench_exponential:
        return params.T0 + (T_s - params.T0) * jnp.exp(-t / tau_q)
    return T_s + (params.T0 - T_s) * jnp.clip(t / tau_q, 0.0, 1.0)


def thermostat_factor(T_bar, t, dt, params, cfg):
    """λ² of the step ending at ``t`` with length ``dt``: T0(t)/T_bar (paper Eq. 14), or the
    Berendsen factor 1 + min(Δt/τ_T, 1) (T0(t)/T_bar - 1) when ``thermostat_tau`` is set."""
    ratio = target_temperature(t, params, cfg) / T_bar
    if not cfg.use_berendsen:
        return ratio
    w = jnp.minimum(dt / params.thermostat_tau, 1.0)
    return 1.0 + w * (ratio - 1.0)


def thermostat_temperatures(T, mass, params, cfg, t=None, dt=None):
    """T_i after the thermostat of ``cfg`` for the step ending at ``t`` with length ``dt``
    (both needed only with a quench schedule or τ_T); the paper's Eq. 14 otherwise."""
    if not schedule_on(cfg):
        return scaled_temperatures(T, mass, params.T0)
    if t is None or dt is None:
        raise ValueError("the quench schedule and thermostat_tau need the step's time and dt")
    return T * thermostat_factor(mean_temperature(T, mass), t, dt, params, cfg)


def thermostat_transform(state: State, params, cfg, dt=None) -> State:
    """The configured thermostat as a pure transform of the state at the end of a step of
    length ``dt`` (its time is ``state.time``); exactly :func:`apply_thermostat` without a
    quench schedule or τ_T. T is refreshed, P and c are left to the caller."""
    if not schedule_on(cfg):
        return apply_thermostat(state, params)
    rho = cohesive_density(state)
    T = eos.temperature(state.u, rho, params.a, params.k_B)
    T_new = thermostat_temperatures(T, state.mass, params, cfg, state.time, dt)
    u = state.u + params.k_B * (T_new - T)
    return state._replace(u=u, T=eos.temperature(u, rho, params.a, params.k_B))
