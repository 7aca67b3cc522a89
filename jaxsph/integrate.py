"""Kick-drift-kick leapfrog, step assembly and the chunked ``lax.scan`` driver (sheet §7).

A step is assembled from the terms the configuration enables:

- dynamic runs: kick, drift, neighbour update, h solve (Eqs. 5, 7), EOS, one pair pass for
  Eqs. 6, 8 (+10, +9), kick, conduction at the sync point, optional thermostat (Eq. 14);
- ``fixed_particles`` (static conduction test): only the conduction pass (Eq. 9) and the
  optional thermostat; no momentum equation, no drift, no neighbour rebuild, no h solve.

Every step is a synchronisation point (global Δt = min of the Eq. 13 criteria and Δt_max).
A step that produces an invalid state is not committed: the scan carries the last good state
and a :class:`~jaxsph.errors.Status` naming the failure.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import eos, errors, forces, timestep
from .config import Config, Params
from .density import h_tolerance, nominal_h, solve_h
from .neighbours import NeighbourBuilder, Neighbours, NeighbourSpec, initial_spec, plan_blocks
from .state import State
from .thermostat import apply_thermostat


class Carry(NamedTuple):
    state: State
    nbrs: Neighbours
    status: errors.Status


def refresh_eos(state: State, params: Params) -> State:
    """T, P, c from the current u and rho (paper Eqs. 11, 12)."""
    T = eos.temperature(state.u, state.rho, params.a, params.k_B)
    P = eos.pressure(state.rho, T, params.a, params.b, params.k_B)
    c = eos.sound_speed(state.rho, T, params.a, params.b, params.k_B)
    return state._replace(T=T, P=P, c=c)


def _failure(state: State, residual, dt_i, params: Params, cfg: Config):
    """(code, bad-particle mask) of the checks of a freshly computed state."""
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
    ]
    code = jnp.zeros((), jnp.int32)
    bad = jnp.zeros(state.u.shape, bool)
    for c, b in checks:
        code = code | jnp.where(jnp.any(b), c, 0).astype(jnp.int32)
        bad = bad | b
    return code, bad


def _commit(old: Carry, new_state: State, new_nbrs: Neighbours, code, bad) -> Carry:
    """Take the new state if healthy, else keep the old one and record the failure."""

    def fail(_):
        first = jnp.nonzero(bad, size=errors.N_REPORTED, fill_value=-1)[0].astype(jnp.int32)
        status = errors.Status(
            code=code,
            step=new_state.step.astype(jnp.int32),
            time=new_state.time,
            count=jnp.sum(bad).astype(jnp.int32),
            first=first,
        )
        return old._replace(status=status)

    # A step taken with a troubled neighbour list is not judged: the driver redoes the chunk
    # with a larger list, so the trouble flags must survive (and stop the scan).
    code = jnp.where(neighbour_trouble(new_nbrs), 0, code)
    return jax.lax.cond(code == 0, lambda _: Carry(new_state, new_nbrs, old.status), fail, None)


def _finish(state: State, residual, params: Params, cfg: Config):
    """Thermostat, EOS refresh and next Δt; returns (state, per-particle Δt)."""
    if cfg.thermostat:
        state = apply_thermostat(state, params)
    state = refresh_eos(state, params)
    dt_i = timestep.particle_timesteps(
        state, params, dynamic=not cfg.fixed_particles, conduction=cfg.use_conduction
    )
    dt = params.dt_max if cfg.fixed_dt else jnp.minimum(params.dt_max, jnp.min(dt_i))
    return state._replace(dt=jnp.asarray(dt, state.time.dtype)), dt_i


def _step_size(state: State, t_target):
    """Δt for this step, shortened to land exactly on ``t_target``."""
    remaining = t_target - state.time
    return jnp.where(state.dt >= remaining * (1.0 - 1e-9), remaining, state.dt)


def make_static_step(cfg: Config, builder: NeighbourBuilder):
    """Step for particles held at rest: conduction (Eq. 9) and optional thermostat only."""
    box = cfg.box

    def step(carry: Carry, params: Params, t_target) -> Carry:
        s = carry.state
        dt = _step_size(s, t_target)
        new = s
        if cfg.use_conduction:
            pairs = carry.nbrs.pairs
            rate = forces.all_conduction(pairs, s.pos, s.mass, s.h, s.T, s.rho, box, params.kappa)
            new = new._replace(u=s.u + dt * rate, dudt_cond=rate)
        new = new._replace(time=s.time + dt, step=s.step + 1)
        new, dt_i = _finish(new, jnp.zeros_like(s.u), params, cfg)
        code, bad = _failure(new, jnp.zeros_like(s.u), dt_i, params, cfg)
        return _commit(carry, new, carry.nbrs, code, bad)

    return step


def make_dynamic_step(cfg: Config, builder: NeighbourBuilder):
    """Full KDK step with neighbour update, h solve and the enabled pair terms."""
    spec = builder.spec
    box = cfg.box

    def step(carry: Carry, params: Params, t_target) -> Carry:
        s = carry.state
        dt = _step_size(s, t_target)
        vel_half = s.vel + 0.5 * dt * s.acc
        u_half = s.u + 0.5 * dt * s.dudt
        pos = jnp.mod(s.pos + dt * vel_half, box)
        vel_pred = vel_half + 0.5 * dt * s.acc
        u_pred = u_half + 0.5 * dt * s.dudt

        # predictor from continuity: d ln h / dt = -(d ln rho / dt) / d
        h_guess = s.h * jnp.exp(-dt * s.drho_dt / (s.rho * pos.shape[1]))
        nbrs = builder.update(carry.nbrs, pos, h_guess)
        h_cap = nbrs.h_ref * (1.0 + spec.margin)
        h_guess = jnp.minimum(h_guess, h_cap)
        dens = solve_h(
            pos,
            s.mass,
            h_guess,
            nbrs.pairs,
            box,
            params.n_ngb,
            cfg,
            h_cap,
            cfg.h_iters,
            cfg.h_extra_iters,
            linearised=cfg.h_linearised,
        )
        cap_hit = jnp.any((dens.h >= h_cap) & (dens.residual > h_tolerance(cfg, pos.dtype)))
        nbrs = nbrs._replace(cutoff_short=nbrs.cutoff_short | cap_hit)

        T = eos.temperature(u_pred, dens.rho, params.a, params.k_B)
        P = eos.pressure(dens.rho, T, params.a, params.b, params.k_B)
        c = eos.sound_speed(dens.rho, T, params.a, params.b, params.k_B)
        rates = forces.all_rates(
            nbrs.pairs,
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
        )
        vel = vel_half + 0.5 * dt * rates.acc
        u = u_half + 0.5 * dt * rates.dudt
        if cfg.use_conduction:
            u = u + dt * rates.dudt_cond  # Eq. 9 integrated at the synchronisation point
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
        )
        new, dt_i = _finish(new, dens.residual, params, cfg)
        code, bad = _failure(new, dens.residual, dt_i, params, cfg)
        return _commit(carry, new, nbrs, code, bad)

    return step


def neighbour_trouble(nbrs: Neighbours):
    """True when the neighbour list overflowed or its reach became too short."""
    return nbrs.overflow | nbrs.cutoff_short


def make_chunk(step, n_steps: int):
    """``lax.scan`` of ``n_steps`` steps towards ``t_target``; finished or failed steps are
    skipped, as are steps after a neighbour problem (the driver then redoes the chunk)."""

    def chunk(carry: Carry, params: Params, t_target) -> Carry:
        def body(c, _):
            active = (c.state.time < t_target) & (c.status.code == 0) & ~neighbour_trouble(c.nbrs)
            return jax.lax.cond(active, lambda x: step(x, params, t_target), lambda x: x, c), None

        out, _ = jax.lax.scan(body, carry, None, length=n_steps)
        return out

    return chunk


class Simulation:
    """A compiled run for one configuration and one neighbour spec.

    Create with :func:`setup`. ``advance(carry, t)`` runs on the host with overflow retries;
    ``run_steps(carry, params, n)`` is a pure, differentiable function of ``params``.
    """

    def __init__(self, cfg: Config, spec: NeighbourSpec, n: int):
        self.cfg, self.spec, self.n = cfg, spec, n
        self.builder = NeighbourBuilder(spec, n, cfg.dim)
        make = make_static_step if cfg.fixed_particles else make_dynamic_step
        self.step = make(cfg, self.builder)
        self._chunks = {}

    def chunk_fn(self, n_steps: int):
        """The jitted chunk of ``n_steps`` steps (compiled once per length)."""
        if n_steps not in self._chunks:
            self._chunks[n_steps] = jax.jit(make_chunk(self.step, n_steps))
        return self._chunks[n_steps]

    def run_steps(self, carry: Carry, params: Params, n_steps: int) -> Carry:
        """Exactly ``n_steps`` steps (no output-time target); differentiable in ``params``."""
        return make_chunk(self.step, n_steps)(
            carry, params, jnp.asarray(jnp.inf, carry.state.time.dtype)
        )

    def grown(self, nbrs: Neighbours, state: State) -> Simulation:
        """A simulation with a larger neighbour spec after ``nbrs`` reported trouble.

        The row blocks are re-planned from the counts of every rebuild since ``nbrs`` was
        allocated (:func:`~jaxsph.neighbours.plan_blocks`); the widest block never narrows."""
        spec = self.spec
        k_fit, blocks = _plan(self.cfg, nbrs, spec.capacity_multiplier)
        k_max = max(spec.k_max, k_fit)
        if bool(nbrs.overflow) and (k_max, blocks) == (spec.k_max, spec.blocks):
            k_max = math.ceil(spec.k_max * 1.5)
        extra = spec.extra_capacity
        if bool(nbrs.big.did_buffer_overflow):
            extra = max(2 * extra, 16)
        margin, r_list = spec.margin, spec.r_list
        if bool(nbrs.cutoff_short):
            margin = min(2.0 * margin, 0.5)
            r_list = max(r_list * 1.3, float(jnp.max(state.h)) * (1 + margin) * 1.15)
        new = spec.grown(
            r_list=r_list, k_max=k_max, margin=margin, extra_capacity=extra, blocks=blocks
        )
        return Simulation(self.cfg, new, self.n)

    def fresh_neighbours(self, state: State) -> Neighbours:
        return self.builder.allocate(state.pos, state.h)


def _sized_spec(cfg: Config, h_reach, k_max: int, base: NeighbourSpec | None = None):
    """A spec whose jax-md cutoff covers smoothing lengths up to ``h_reach`` (1 + margin)."""
    spec = base or initial_spec(h_reach, cfg.box, cfg)
    r_list = float(jnp.max(h_reach)) * (1.0 + spec.margin) * 1.15
    return spec.grown(r_list=max(r_list, spec.r_list), k_max=k_max)


def _plan(cfg: Config, nbrs: Neighbours, multiplier: float):
    """(k_max, narrow row blocks) planned from the neighbour counts recorded in ``nbrs``."""
    return plan_blocks(np.asarray(nbrs.counts), cfg.neighbour_blocks, multiplier)


def _fit_neighbours(cfg: Config, pos, h, spec: NeighbourSpec, big=None):
    """A neighbour list at ``pos`` with h_ref = ``h`` that does not overflow, its row blocks
    planned from its counts (:func:`~jaxsph.neighbours.plan_blocks`).

    Reuses the jax-md list ``big`` when it still reaches far enough (only re-compacts).
    """
    for _ in range(20):
        builder = NeighbourBuilder(spec, pos.shape[0], cfg.dim)
        if big is not None and float(jnp.max(h)) * (1 + spec.margin) <= spec.r_list:
            nbrs = builder.compact(big, pos, h)
        else:
            nbrs = builder.allocate(pos, h)
        k_fit, blocks = _plan(cfg, nbrs, cfg.capacity_multiplier)
        if not bool(nbrs.overflow) and not bool(nbrs.cutoff_short):
            if (k_fit, blocks) == (spec.k_max, spec.blocks):
                return spec, nbrs
            # re-pack into the planned blocks, same jax-md list
            spec, big = spec.grown(k_max=k_fit, blocks=blocks), nbrs.big
            continue
        big = None if bool(nbrs.big.did_buffer_overflow) or bool(nbrs.cutoff_short) else nbrs.big
        spec = spec.grown(k_max=max(k_fit, spec.k_max), blocks=blocks)
        if bool(nbrs.cutoff_short):
            spec = _sized_spec(cfg, h, spec.k_max, spec)
        if bool(nbrs.big.did_buffer_overflow):
            spec = spec.grown(extra_capacity=max(16, 2 * spec.extra_capacity))
    raise RuntimeError("could not size the neighbour list")


def initial_density(cfg: Config, pos, mass, params: Params):
    """Converged h, rho, f for particles at ``pos``; returns (spec, nbrs, DensityResult).

    One jax-md allocation reaching 1.4 x the nominal h serves the whole solve; the compact
    list is then re-packed at the converged h (rebuilt only if h moved further).
    """
    n, dim = pos.shape
    rho_bar = float(jnp.sum(mass)) / cfg.box**dim
    h0 = jnp.full((n,), nominal_h(rho_bar, float(jnp.mean(mass)), cfg.n_ngb, dim), pos.dtype)
    tol = h_tolerance(cfg, pos.dtype)
    solve = jax.jit(
        lambda p, m, hh, pairs, cap: solve_h(
            p,
            m,
            hh,
            pairs,
            cfg.box,
            params.n_ngb,
            cfg,
            cap,
            cfg.h_init_iters,
            cfg.h_extra_iters,
        )
    )
    reach = 1.4 * h0
    spec = _sized_spec(cfg, reach, 8)
    big = None
    for _ in range(10):
        spec, nbrs = _fit_neighbours(cfg, pos, reach, spec, big)
        cap = nbrs.h_ref * (1.0 + spec.margin)
        dens = solve(pos, mass, h0, nbrs.pairs, cap)
        if not bool(jnp.any(dens.h >= cap)) and float(jnp.max(dens.residual)) <= tol:
            break
        reach, big = 1.5 * reach, None
        spec = _sized_spec(cfg, reach, spec.k_max, spec)
    spec, nbrs = _fit_neighbours(cfg, pos, dens.h, spec, nbrs.big)
    return spec, nbrs, dens


def setup(cfg: Config, pos, mass, *, vel=None, u=None, T=None, ids=None, dtype=None):
    """Initial state, neighbours and a :class:`Simulation` for particles at ``pos``.

    **Arguments:** ``pos`` [N, d] in [0, box); ``mass`` [N] or scalar; either ``u`` [N] or
    ``T`` (scalar or [N]; then u = k_B T - a rho with the SPH density, sheet open point 6).

    **Returns:** ``(sim, carry)`` with ``carry`` a :class:`Carry`.
    """
    dtype = dtype or (jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32)
    pos = jnp.asarray(pos, dtype)
    n, dim = pos.shape
    if dim != cfg.dim:
        from .config import ConfigError

        raise ConfigError(f"invalid pos: {dim}-dimensional positions for dim = {cfg.dim}")
    cfg.validate(n)
    if cfg.box < 2.0 * _support_estimate(cfg, n):
        from .config import ConfigError

        raise ConfigError(
            f"invalid box = {cfg.box}: smaller than two support radii "
            f"(2 h = {2 * _support_estimate(cfg, n):.3g}); use more particles or fewer n_ngb"
        )
    params = cfg.params(dtype)
    mass = jnp.broadcast_to(jnp.asarray(mass, dtype), (n,))
    spec, nbrs, dens = initial_density(cfg, pos, mass, params)
    if u is None:
        if T is None:
            raise ValueError("setup needs either u or T")
        u = eos.internal_energy(
            jnp.broadcast_to(jnp.asarray(T, dtype), (n,)), dens.rho, params.a, params.k_B
        )
    u = jnp.asarray(u, dtype)
    vel = jnp.zeros_like(pos) if vel is None else jnp.asarray(vel, dtype)
    ids = jnp.arange(n, dtype=jnp.int32) if ids is None else jnp.asarray(ids)
    zeros = jnp.zeros((n,), dtype)
    state = State(
        pos=pos,
        vel=vel,
        u=u,
        mass=mass,
        h=dens.h,
        rho=dens.rho,
        f=dens.f,
        T=zeros,
        P=zeros,
        c=zeros,
        acc=jnp.zeros_like(pos),
        dudt=zeros,
        dudt_cond=zeros,
        vsig=zeros,
        drho_dt=zeros,
        ids=ids,
        time=jnp.zeros((), dtype),
        step=jnp.zeros((), jnp.int32),
        dt=jnp.asarray(cfg.dt_max, dtype),
    )
    state = jax.jit(refresh_eos)(state, params)
    state = initial_rates(cfg, state, nbrs, params)
    sim = Simulation(cfg, spec, n)
    return sim, Carry(state, nbrs, errors.Status.healthy(dtype))


@functools.partial(jax.jit, static_argnames="cfg")
def initial_rates(cfg: Config, state: State, nbrs: Neighbours, params: Params) -> State:
    """Rates and Δt of the initial state (the leapfrog needs a^0 and (du/dt)^0)."""
    if cfg.fixed_particles:
        if cfg.use_conduction:
            s = state
            rate = forces.all_conduction(
                nbrs.pairs, s.pos, s.mass, s.h, s.T, s.rho, cfg.box, params.kappa
            )
            state = state._replace(dudt_cond=rate)
    else:
        r = forces.all_rates(
            nbrs.pairs,
            state.pos,
            state.vel,
            state.mass,
            state.h,
            state.rho,
            state.f,
            state.T,
            state.P,
            state.c,
            cfg.box,
            params,
            use_viscosity=cfg.use_viscosity,
            use_conduction=cfg.use_conduction,
        )
        state = state._replace(
            acc=r.acc, dudt=r.dudt, dudt_cond=r.dudt_cond, vsig=r.vsig, drho_dt=r.drho_dt
        )
    dt_i = timestep.particle_timesteps(
        state, params, dynamic=not cfg.fixed_particles, conduction=cfg.use_conduction
    )
    dt = cfg.dt_max if cfg.fixed_dt else jnp.minimum(params.dt_max, jnp.min(dt_i))
    return state._replace(dt=jnp.asarray(dt, state.time.dtype))


def _support_estimate(cfg: Config, n: int) -> float:
    from .kernel import volume_factor

    return (cfg.n_ngb * cfg.box**cfg.dim / (volume_factor(cfg.dim) * n)) ** (1.0 / cfg.dim)


def advance(sim: Simulation, carry: Carry, t_target: float, *, steps_per_chunk: int | None = None):
    """Run to ``t_target`` on the host; redo chunks after neighbour trouble; raise on failure.

    Returns ``(sim, carry)``: ``sim`` may be a re-sized simulation.
    """
    cfg = sim.cfg
    if steps_per_chunk is None:
        remaining = t_target - float(carry.state.time)
        steps_per_chunk = max(1, min(2000, math.ceil(remaining / cfg.dt_max * (1 + 1e-9))))
    params = cfg.params(carry.state.time.dtype)
    target = jnp.asarray(t_target, carry.state.time.dtype)
    while float(carry.state.time) < float(target):  # compare in the run's dtype (float32)
        out = sim.chunk_fn(steps_per_chunk)(carry, params, target)
        if bool(neighbour_trouble(out.nbrs)):
            sim = sim.grown(out.nbrs, out.state)
            carry = carry._replace(nbrs=sim.fresh_neighbours(carry.state))
            continue
        errors.raise_if_failed(out.status)
        carry = out
    return sim, carry


__all__ = ["Carry", "Simulation", "setup", "advance", "refresh_eos", "initial_rates", "np"]
