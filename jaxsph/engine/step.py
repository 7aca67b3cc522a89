"""One time step: kick-drift-kick leapfrog from the enabled terms (docs/equations.md §7).

- dynamic runs: kick, drift, neighbour update, h solve (Eqs. 5, 7), [the long-range density
  pass of ``cohesion_range`` > 1, :mod:`jaxsph.physics.cohesion`], EOS, one pair pass for Eqs. 6, 8
  (+10, +9, + the cohesive terms), kick, optional thermostat (Eq. 14);
- ``fixed_particles`` (static conduction test): only the conduction pass (Eq. 9) and the
  optional thermostat; no momentum equation, no drift, no neighbour rebuild, no h solve.

Both integrate the conduction rate (Eq. 9) like the hydro du/dt: half kicks with the rate of
the previous step and with the new rate, evaluated once per step at the predicted
u + Δt du/dt; for static particles this is Heun's (trapezoidal) second-order scheme.
The thermostat rescales T after the kicks; the rates of the step are evaluated at the
predicted T already rescaled to mean T0 (Eq. 14), so the next first half kick uses a
pressure and a conduction rate consistent with the thermostatted state to O(Δt²), not the
pre-thermostat ones (no extra pair pass; position error 4.5x smaller). The thermostat itself,
a projection onto mean T = T0 at each sync point, stays first order in Δt (measured 1.2-1.3;
the step without it: 2.0; tests/test_thermostat.py).

Every step is a synchronisation point (global Δt = min of the Eq. 13 criteria and Δt_max).
A step that produces an invalid state is not committed: the carry keeps the last good state
and a :class:`~jaxsph.engine.errors.Status` naming the failure.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsph.config import Config, Params
from jaxsph.core.batching import member_cond
from jaxsph.core.state import State, cohesive_density
from jaxsph.engine import errors
from jaxsph.neighbours.lists import NeighbourBuilder, Neighbours
from jaxsph.neighbours.pairs import split_rows
from jaxsph.physics import cohesion, eos, forces, timestep
from jaxsph.physics.density import h_tolerance, solve_h
from jaxsph.physics.thermostat import thermostat_temperatures, thermostat_transform


class Carry(NamedTuple):
    state: State
    nbrs: Neighbours
    status: errors.Status


def refresh_eos(state: State, params: Params) -> State:
    """T, P, c from the current u and rho (paper Eqs. 11, 12); with the cohesion option (a
    state holding ``rho_coh``) those of :func:`jaxsph.physics.cohesion.cohesive_eos`."""
    if state.rho_coh is not None:
        return cohesion.cohesive_eos(state, params)
    T = eos.temperature(state.u, state.rho, params.a, params.k_B)
    P = eos.pressure(state.rho, T, params.a, params.b, params.k_B)
    c = eos.sound_speed(state.rho, T, params.a, params.b, params.k_B)
    return state._replace(T=T, P=P, c=c)


def failure_checks(state: State, residual, dt_i, params: Params, cfg: Config):
    """(code, bad-particle mask) of the checks of a freshly computed state: NaN/Inf, ρ ≥ 1/b,
    T ≤ 0, an unconverged h solve, Δt below Δt_min, a support reaching L/2 and, with fixed
    steps, a forced Δt; ``code`` ORs the :mod:`jaxsph.engine.errors` codes that fired."""
    finite = (
        jnp.all(jnp.isfinite(state.pos), axis=1)
        & jnp.all(jnp.isfinite(state.vel), axis=1)
        & jnp.isfinite(state.u)
        & jnp.isfinite(state.rho)
        & jnp.isfinite(state.h)
    )
    checks = [
        (errors.NAN, ~finite),
        (errors.DENSITY, state.rho * params.b >= 1.0),
        (errors.TEMPERATURE, state.T <= 0.0),
        (errors.H_SOLVE, residual > h_tolerance(cfg, state.u.dtype)),
        (errors.TIMESTEP, dt_i < params.dt_min),
        # a support reaching L/2 would see only the nearest image of a pair
        (errors.SUPPORT, cfg.support_too_wide(state.h)),
    ]
    if cfg.fixed_dt:
        checks.append((errors.DT_FORCED, params.dt_max > cfg.dt_overshoot * dt_i))
    code = jnp.zeros((), jnp.int32)
    bad = jnp.zeros(state.u.shape, bool)
    for c, b in checks:
        code = code | jnp.where(jnp.any(b), c, 0).astype(jnp.int32)
        bad = bad | b
    return code, bad


def _status(state: State, code, bad) -> errors.Status:
    """The failure record of ``state``: its step and time, and the first bad particles."""
    return errors.Status(
        code=code,
        step=state.step.astype(jnp.int32),
        time=state.time,
        count=jnp.sum(bad).astype(jnp.int32),
        first=jnp.nonzero(bad, size=errors.N_REPORTED, fill_value=-1)[0].astype(jnp.int32),
    )


def commit_step(
    old: Carry, new_state: State, new_nbrs: Neighbours, code, bad, batched=False
) -> Carry:
    """Take the new state if healthy, else keep the old one and record the failure.

    A failed step keeps the new lists: the run stops there, and a redo allocates fresh lists
    from its chunk's start. So the old lists are dead once the step has updated them, and
    XLA need not copy them through the step's branches (a third of a step's memory that
    grows with N, docs/performance.md)."""

    def fail(_):
        return Carry(old.state, new_nbrs, _status(new_state, code, bad))

    # A step taken with a troubled neighbour list is not judged: the driver redoes the chunk
    # with a larger list, so the trouble flags must survive (and stop the scan).
    code = jnp.where(neighbour_trouble(new_nbrs), 0, code)
    cond = member_cond if batched else jax.lax.cond
    return cond(code == 0, lambda _: Carry(new_state, new_nbrs, old.status), fail, None)


def finish_step(state: State, residual, params: Params, cfg: Config, dt=None):
    """Thermostat (of the step of length ``dt`` that ended at ``state.time``), EOS refresh and
    next Δt; returns (state, per-particle Δt)."""
    if cfg.thermostat:
        state = thermostat_transform(state, params, cfg, dt)
    state = refresh_eos(state, params)
    dt, dt_i = step_dt(state, params, cfg)
    return state._replace(dt=dt), dt_i


def step_dt(state: State, params: Params, cfg: Config):
    """(Δt of the next step, per-particle Δt_i of Eq. 13) at ``state``: ``params.dt_max``
    with ``fixed_dt``, else the smaller of it and min Δt_i. ``params`` is the one source of
    Δt_max: set-up, every step and a member or rollout with its own ``dt_max`` all use it."""
    dt_i = timestep.of_config(state, params, cfg)
    dt = params.dt_max if cfg.fixed_dt else jnp.minimum(params.dt_max, jnp.min(dt_i))
    return jnp.asarray(dt, state.time.dtype), dt_i


def predicted_temperature(u_pred, state: State, params: Params, cfg: Config, t=None, dt=None):
    """T at which a step's rates are evaluated: T(u_pred, rho) (rho_bar with the cohesion
    option), rescaled to mean T0 when the thermostat is on (Eq. 14; what the state will hold
    after :func:`finish_step`, to O(Δt²)); with a quench schedule or τ_T, by the factor of the
    step of length ``dt`` ending at ``t`` (:mod:`jaxsph.physics.thermostat`)."""
    T = eos.temperature(u_pred, cohesive_density(state), params.a, params.k_B)
    return thermostat_temperatures(T, state.mass, params, cfg, t, dt) if cfg.thermostat else T


def _step_size(state: State, params: Params, cfg: Config, t_target):
    """Δt for this step from ``params`` and the state (:func:`step_dt`, equal to the
    ``state.dt`` the previous step recorded with the same ``params``), shortened to land
    exactly on ``t_target``."""
    dt = params.dt_max if cfg.fixed_dt else step_dt(state, params, cfg)[0]
    dt = jnp.asarray(dt, state.time.dtype)
    remaining = t_target - state.time
    return jnp.where(dt >= remaining * (1.0 - 1e-9), remaining, dt)


def make_static_step(cfg: Config, builder: NeighbourBuilder, *, batched: bool = False):
    """Step for particles held at rest: conduction (Eq. 9) and optional thermostat only."""
    box = cfg.box

    def step(carry: Carry, params: Params, t_target) -> Carry:
        s = carry.state
        dt = _step_size(s, params, cfg, t_target)
        new = s
        if cfg.use_conduction:
            u_half = s.u + 0.5 * dt * s.dudt_cond
            u_pred = u_half + 0.5 * dt * s.dudt_cond
            T = predicted_temperature(u_pred, s, params, cfg, s.time + dt, dt)
            pairs = carry.nbrs.hydro
            rate = forces.all_conduction(pairs, s.pos, s.mass, s.h, T, s.rho, box, params.kappa)
            new = new._replace(u=u_half + 0.5 * dt * rate, dudt_cond=rate)
        new = new._replace(time=s.time + dt, step=s.step + 1)
        new, dt_i = finish_step(new, jnp.zeros_like(s.u), params, cfg, dt)
        code, bad = failure_checks(new, jnp.zeros_like(s.u), dt_i, params, cfg)
        return commit_step(carry, new, carry.nbrs, code, bad, batched)

    return step


def make_dynamic_step(cfg: Config, builder: NeighbourBuilder, *, batched: bool = False):
    """Full KDK step with neighbour update, h solve and the enabled pair terms."""
    spec = builder.spec
    box = cfg.box

    def step(carry: Carry, params: Params, t_target) -> Carry:
        carry = split_rows(carry)
        s = carry.state
        dt = _step_size(s, params, cfg, t_target)
        dudt = s.dudt + s.dudt_cond if cfg.use_conduction else s.dudt
        vel_half = s.vel + 0.5 * dt * s.acc
        u_half = s.u + 0.5 * dt * dudt
        pos = jnp.mod(s.pos + dt * vel_half, box)
        vel_pred = vel_half + 0.5 * dt * s.acc
        u_pred = u_half + 0.5 * dt * dudt

        # predictor from continuity: d ln h / dt = -(d ln rho / dt) / d
        h_guess = s.h * jnp.exp(-dt * s.drho_dt / (s.rho * pos.shape[1]))
        nbrs = builder.update(carry.nbrs, pos, h_guess, batched=batched)
        h_cap = nbrs.h_ref * (1.0 + spec.margin)
        h_guess = jnp.minimum(h_guess, h_cap)
        dens = solve_h(
            pos,
            s.mass,
            h_guess,
            nbrs.hydro,
            box,
            params.n_ngb,
            cfg,
            h_cap,
            cfg.h_iters,
            cfg.h_extra_iters,
            linearised=cfg.h_linearised,
            batched=batched,
        )
        cap_hit = jnp.any((dens.h >= h_cap) & (dens.residual > h_tolerance(cfg, pos.dtype)))
        nbrs = nbrs._replace(cutoff_short=nbrs.cutoff_short | cap_hit)

        coh, terms = None, {}
        if cfg.use_cohesion:  # the long-range pass on the long list (jaxsph.physics.cohesion)
            coh = cohesion.cohesive_density(
                pos, s.mass, dens.h, dens.rho, dens.f, nbrs.pairs, box, params.n_ngb, cfg,
                vel=vel_pred, a=params.a,
            )  # fmt: skip
            terms = {"cohesion_zeta": coh.zeta}
        rho_coh = None if coh is None else coh.rho
        s_pred = s._replace(rho=dens.rho, rho_coh=rho_coh)
        T = predicted_temperature(u_pred, s_pred, params, cfg, s.time + dt, dt)
        if cfg.use_cohesion:
            P, c = cohesion.force_eos(dens.rho, T, params)
        else:
            P = eos.pressure(dens.rho, T, params.a, params.b, params.k_B)
            c = eos.sound_speed(dens.rho, T, params.a, params.b, params.k_B)
        rates = forces.all_rates(
            nbrs.hydro,
            pos,
            vel_pred,
            s.mass,
            dens.h,
            dens.rho,
            dens.f,
            T,
            P,
            c,
            box,
            params,
            use_viscosity=cfg.use_viscosity,
            use_conduction=cfg.use_conduction,
            **terms,
        )
        if coh is not None:
            rates = cohesion.add_long_range(rates, coh)
        vel = vel_half + 0.5 * dt * rates.acc
        u = u_half + 0.5 * dt * rates.dudt
        if cfg.use_conduction:
            u = u + 0.5 * dt * rates.dudt_cond
        new = s._replace(
            pos=pos,
            vel=vel,
            u=u,
            h=dens.h,
            rho=dens.rho,
            f=dens.f,
            acc=rates.acc,
            dudt=rates.dudt,
            dudt_cond=rates.dudt_cond,
            vsig=rates.vsig,
            drho_dt=rates.drho_dt,
            time=s.time + dt,
            step=s.step + 1,
            rho_coh=rho_coh,
        )
        new, dt_i = finish_step(new, dens.residual, params, cfg, dt)
        code, bad = failure_checks(new, dens.residual, dt_i, params, cfg)
        return split_rows(commit_step(carry, new, nbrs, code, bad, batched))

    return step


def neighbour_trouble(nbrs: Neighbours):
    """True when the neighbour list overflowed or its reach became too short."""
    return nbrs.overflow | nbrs.cutoff_short


def _initial_cohesion(cfg: Config, state: State, nbrs: Neighbours, params: Params):
    """(state with rho_bar and its EOS, the pair pass's cohesion terms, thermal P) at t = 0."""
    s = state
    coh = cohesion.cohesive_density(
        s.pos, s.mass, s.h, s.rho, s.f, nbrs.pairs, cfg.box, params.n_ngb, cfg,
        vel=s.vel, a=params.a,
    )  # fmt: skip
    u = s.u + params.a * (s.rho - coh.rho) if s.rho_coh is None else s.u
    state = refresh_eos(s._replace(u=u, rho_coh=coh.rho), params)
    P = eos.thermal_pressure(state.rho, state.T, params.b, params.k_B)
    return state, coh, P


@functools.partial(jax.jit, static_argnames="cfg")
def initial_rates(cfg: Config, state: State, nbrs: Neighbours, params: Params) -> State:
    """Rates and Δt of the initial state (the leapfrog needs a^0 and (du/dt)^0).

    With the cohesion option rho_bar is summed here; a state without it (fresh from ``setup``,
    u = k T - a rho) is converted at fixed T, u <- u + a (rho - rho_bar)
    (:mod:`jaxsph.physics.cohesion`)."""
    terms, P, coh = {}, state.P, None
    if cfg.use_cohesion:
        state, coh, P = _initial_cohesion(cfg, state, nbrs, params)
        terms = {"cohesion_zeta": coh.zeta}
    if cfg.fixed_particles:
        if cfg.use_conduction:
            s = state
            rate = forces.all_conduction(
                nbrs.hydro, s.pos, s.mass, s.h, s.T, s.rho, cfg.box, params.kappa
            )
            state = state._replace(dudt_cond=rate)
    else:
        r = forces.all_rates(
            nbrs.hydro,
            state.pos,
            state.vel,
            state.mass,
            state.h,
            state.rho,
            state.f,
            state.T,
            P,
            state.c,
            cfg.box,
            params,
            use_viscosity=cfg.use_viscosity,
            use_conduction=cfg.use_conduction,
            **terms,
        )
        if coh is not None:
            r = cohesion.add_long_range(r, coh)
        state = state._replace(
            acc=r.acc, dudt=r.dudt, dudt_cond=r.dudt_cond, vsig=r.vsig, drho_dt=r.drho_dt
        )
    return state._replace(dt=step_dt(state, params, cfg)[0])
