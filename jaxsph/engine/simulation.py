"""A compiled simulation: the step and its chunks for one configuration and neighbour spec,
the set-up of an initial state, and the host loop that advances to a time.

``setup`` -> ``(sim, carry)``; ``advance(sim, carry, t)`` runs chunks on the host, redoing a
chunk with larger neighbour lists when the list overflowed; ``sim.run_steps`` is the pure,
differentiable run (see :mod:`jaxsph.engine.differentiable` for long, checkpointed gradients).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from jaxsph.config import Config, ConfigError, Params, run_dtype
from jaxsph.core.state import State
from jaxsph.engine import errors, host_loop
from jaxsph.engine.memory import guard_search, guard_start
from jaxsph.engine.placement import on_host, on_mesh, pick_devices, place_particles
from jaxsph.engine.scan import make_chunk
from jaxsph.engine.sizing import builder as shared_builder
from jaxsph.engine.sizing import grown_spec, initial_density, widened_spec
from jaxsph.engine.step import (
    Carry,
    initial_rates,
    make_dynamic_step,
    make_static_step,
    refresh_eos,
)
from jaxsph.neighbours.lists import NeighbourBuilder, Neighbours, NeighbourSpec
from jaxsph.physics import eos


class Simulation:
    """A compiled run for one configuration and one neighbour spec.

    Create with :func:`setup`. ``advance(sim, carry, t)`` runs on the host with overflow redos;
    ``run_steps(carry, params, n)`` is a pure, differentiable function of ``params``.
    The jitted chunks are cached per chunk length, and shared by every simulation of the
    same (configuration, spec, N) in the process (:func:`compiled`): setting the same run up
    again, in a notebook cell or a sweep, compiles nothing new.
    """

    def __init__(self, cfg: Config, spec: NeighbourSpec, n: int, devices=None):
        self.cfg, self.spec, self.n = cfg, spec, n
        #: the devices of a sharded run (:func:`shard`), None for one device
        self.devices = tuple(devices) if devices is not None and len(devices) > 1 else None
        layout = None if self.devices is None else len(self.devices)
        self.builder, self.step, self._chunks = compiled(cfg, spec, n, layout=layout)

    def _like(self, spec: NeighbourSpec) -> Simulation:
        """This simulation (its devices too) with neighbour spec ``spec``."""
        return Simulation(self.cfg, spec, self.n, self.devices)

    def chunk_fn(self, n_steps: int, donate: bool = False):
        """The jitted chunk of ``n_steps`` steps (compiled once per length); a sharded run's
        is traced under its device mesh, so that each device sweeps its own rows.

        ``donate``: the chunk may write its lists over those of the carry it is given (XLA
        buffer donation), which then cannot be used again; a run then holds one copy of its
        lists instead of two (see :func:`advance`)."""
        key = ("donate", n_steps) if donate else n_steps
        if key not in self._chunks:
            chunk = make_chunk(self.step, n_steps)
            if self.devices is not None:
                chunk = on_mesh(chunk, self.devices)
            self._chunks[key] = _donating(chunk) if donate else jax.jit(chunk)
        return self._chunks[key]

    def run_steps(self, carry: Carry, params: Params, n_steps: int) -> Carry:
        """Exactly ``n_steps`` steps (no output-time target); differentiable in ``params``.

        Check the returned carry (:func:`jaxsph.check`): a failure or a neighbour
        overflow stops the steps early and is recorded there, never hidden."""
        return make_chunk(self.step, n_steps)(
            carry, params, jnp.asarray(jnp.inf, carry.state.time.dtype)
        )

    def grown(self, nbrs: Neighbours, state: State) -> Simulation:
        """A simulation with a larger neighbour spec after ``nbrs`` reported trouble."""
        read = on_host((nbrs.counts, nbrs.short_counts, nbrs.search, state.pos, state.h))
        nbrs = nbrs._replace(counts=read[0], short_counts=read[1], search=read[2])
        state = state._replace(pos=read[3], h=read[4])
        return self._like(grown_spec(self.cfg, self.spec, nbrs, state))

    def regrown(self, out: Carry, start: Carry) -> tuple[Simulation, Carry]:
        """After a pure run from ``start`` (:func:`~jaxsph.engine.differentiable.rollout`)
        ended with neighbour-list trouble in ``out``: a simulation whose lists hold what
        ``out`` met, and ``start`` with fresh lists of it, to rerun with::

            sim, start = sim.regrown(out, start)
        """
        sim = self.grown(out.nbrs, out.state)
        return sim, start._replace(nbrs=sim.fresh_neighbours(start.state))

    def widened(self, nbrs: Neighbours) -> Simulation:
        """A simulation with more room in every neighbour list (see
        :func:`~jaxsph.engine.sizing.widened_spec`)."""
        return self._like(widened_spec(self.spec, nbrs, self.n))

    def fresh_neighbours(self, state: State) -> Neighbours:
        """A new allocation at ``state`` (refused if it cannot fit in memory); a sharded
        run's is split over its devices like the rest of its carry."""
        guard_search(self.cfg, state.pos, self.spec, devices=self.devices)
        if self.devices is None:
            return self.builder.allocate(state.pos, state.h)
        if "allocate" not in self._chunks:
            self._chunks["allocate"] = jax.jit(on_mesh(self.builder.allocate, self.devices))
        nbrs = self._chunks["allocate"](state.pos, state.h)
        return place_particles(nbrs, self.devices)


@functools.lru_cache(maxsize=32)
def compiled(
    cfg: Config, spec: NeighbourSpec, n: int, batched: bool = False, layout=None
) -> tuple[NeighbourBuilder, object, dict]:
    """(builder, step, jitted chunks by key) of one (configuration, spec, N): a memo of pure
    functions over frozen, hashable keys, so that equal simulations (and equal ensembles:
    ``batched``, with ``layout`` = (members, devices); a sharded run: ``layout`` = its
    device count) share their compiled programs.
    ``jax.clear_caches()`` still frees the compiled code."""
    builder = shared_builder(spec, n, cfg.dim)
    make = make_static_step if cfg.fixed_particles else make_dynamic_step
    step = make(cfg, builder, batched=True) if batched else make(cfg, builder)
    return builder, step, {}


def _donating(chunk):
    """``jit(chunk)`` that donates the lists of the carry it is called with (its ``lower``
    takes the same arguments, for XLA's memory analysis)."""

    def split(state, nbrs, status, params, t_target):
        return chunk(Carry(state, nbrs, status), params, t_target)

    jitted = jax.jit(split, donate_argnums=1)

    def call(carry: Carry, params: Params, t_target) -> Carry:
        nbrs = _unshared(carry.nbrs, (carry.state, carry.status, params, t_target))
        return jitted(carry.state, nbrs, carry.status, params, t_target)

    call.lower = lambda carry, params, t_target: jitted.lower(
        carry.state, carry.nbrs, carry.status, params, t_target
    )
    return call


def _buffers(x):
    """The device buffers of array ``x`` (None for a non-array)."""
    if not isinstance(x, jax.Array):
        return None
    try:
        return tuple(s.data.unsafe_buffer_pointer() for s in x.addressable_shards)
    except Exception:  # a backend without raw pointers: the array itself
        return id(x)


def _unshared(nbrs, others):
    """``nbrs`` with a copy of every array whose buffer another leaf (of ``nbrs`` or of
    ``others``) holds too: a donated buffer must be passed once (a fresh list's positions
    and smoothing lengths of reference are often the state's own arrays)."""
    seen = {b for x in jax.tree.leaves(others) if (b := _buffers(x)) is not None}

    def own(x):
        key = _buffers(x)
        if key is None:
            return x
        if key in seen:
            return jnp.copy(x)
        seen.add(key)
        return x

    return jax.tree.map(own, nbrs)


def _check_support(cfg: Config, h) -> None:
    """One-line ConfigError when a start's widest kernel support (λ h with the cohesion
    option) reaches half the box: the minimum image would miss pairs there. During a run the
    same limit stops the run (``errors.SUPPORT``)."""
    h_max = float(jnp.max(h))
    widest = cfg.support_reach * h_max
    if cfg.support_too_wide(h_max):
        name = "cohesion_range h" if cfg.use_cohesion else "h"
        fix = (
            ", a smaller n_ngb or a smaller cohesion_range"
            if cfg.use_cohesion
            else (" or a smaller n_ngb")
        )
        raise ConfigError(
            f"invalid start: the widest kernel support ({name} = {widest:.3g}, in the least "
            f"dense particles) reaches half the box ({0.5 * cfg.box:g}), where the minimum "
            f"image misses pairs; use more particles{fix}"
        )


def setup(cfg: Config, pos, mass, *, vel=None, u=None, T=None, ids=None, dtype=None, params=None):
    """Initial state, neighbours and a :class:`Simulation` for particles at ``pos``.

    **Arguments:** ``pos`` [N, d] in [0, box); ``mass`` [N] or scalar; either ``u`` [N] or
    ``T`` (scalar or [N]; then u = k_B T - a rho with the SPH density, docs/equations.md §12).
    ``params``: the :class:`~jaxsph.config.Params` the run will advance with, when they differ
    from ``cfg``'s (the h solve's N_ngb, the a and k_B of u, the initial rates and Δt_max are
    then theirs); pass the same to :func:`advance`.

    **Returns:** ``(sim, carry)`` with ``carry`` a :class:`Carry`.
    """
    dtype = run_dtype(dtype)
    pos = jnp.asarray(pos, dtype)
    n, dim = pos.shape
    if dim != cfg.dim:
        raise ConfigError(f"invalid pos: {dim}-dimensional positions for dim = {cfg.dim}")
    cfg.validate(n)  # the nominal support is under half the box
    guard_start(cfg, n, itemsize=dtype.itemsize)  # refused before any neighbour search
    params = cfg.params(dtype) if params is None else jax.tree.map(_as(dtype), params)
    mass = jnp.broadcast_to(jnp.asarray(mass, dtype), (n,))
    spec, nbrs, dens = initial_density(cfg, pos, mass, params)
    _check_support(cfg, dens.h)
    if u is None:
        if T is None:
            raise ConfigError("setup needs either u or T (scalar or one per particle)")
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
        dt=params.dt_max,
    )
    state = jax.jit(refresh_eos)(state, params)
    state = initial_rates(cfg, state, nbrs, params)
    sim = Simulation(cfg, spec, n)
    return sim, Carry(state, nbrs, errors.Status.healthy(dtype))


def shard(sim: Simulation, carry: Carry, devices=None) -> tuple[Simulation, Carry]:
    """One run spread over several devices: ``(sim, carry)`` to pass to :func:`advance` (or
    :func:`~jaxsph.engine.differentiable.rollout`, whose gradients follow).

    ``devices``: every device of the process (None, the default), the first that many (an
    int) or a sequence. The particles' rows are split evenly over them: N must be a multiple
    of the device count. The neighbour lists are re-allocated with row blocks that the count
    divides (``NeighbourSpec.row_quantum``), and every array with one row per particle or per
    list row is split over the devices, the rest replicated; the jitted chunk then runs as one
    SPMD program traced under the device mesh, in which each device fills and sweeps its own
    list rows; a run equals its single-device run to rounding. Overflow redos, failure stops
    and restarts work as on one device (a device's trouble stops the whole chunk). The state
    and the lists divide by D; the search and the per-particle fields every pass reads stay
    replicated (docs/devices.md). With one device, ``(sim, carry)`` unchanged.
    """
    chosen = pick_devices(devices)
    if len(chosen) == 1:
        return sim, carry
    d = len(chosen)
    if sim.n % d:
        raise ConfigError(
            f"invalid devices = {d}: N = {sim.n} particles do not split evenly over {d} "
            f"devices; use a multiple of {d} particles or another device count"
        )
    spec = dataclasses.replace(sim.spec, row_quantum=d)
    sharded = Simulation(sim.cfg, spec, sim.n, chosen)
    carry = place_particles(carry, chosen)
    return sharded, carry._replace(nbrs=sharded.fresh_neighbours(carry.state))


def _as(dtype):
    return lambda x: jnp.asarray(x, dtype)


def advance(
    sim: Simulation,
    carry: Carry,
    t_target: float,
    *,
    params: Params | None = None,
    steps_per_chunk: int | None = None,
    retries: int = 2,
    max_grows: int = 8,
    donate: bool = False,
):
    """Run to ``t_target`` on the host; raise :class:`~jaxsph.engine.errors.SimulationError` on
    failure.

    A chunk whose neighbour list overflowed (or reached too short) is redone from its start
    with a larger list. A chunk that failed in the h solve is redone up to ``retries`` times
    with wider lists too: pairs dropped by a full list can make the solve fail before the
    overflow flag is seen. Redos are deterministic, so restarts stay bitwise equal. A chunk
    that still overflows after ``max_grows`` enlargements in a row (particles piling up, as in
    a blow-up) stops the run with :class:`~jaxsph.engine.errors.NeighbourListError` instead of
    growing the list without end.

    ``params``: the :class:`~jaxsph.config.Params` to run with (default ``sim.cfg``'s); one
    compiled simulation serves every value, as for :func:`jaxsph.engine.ensemble.advance_ensemble`.

    ``donate``: let the chunks write their neighbour lists over those of ``carry`` (XLA buffer
    donation), so that a run holds one copy of its lists, not two (about 220 bytes per
    particle less in 2D at N_ngb 30, docs/performance.md). ``carry.nbrs`` is then deleted:
    use it for nothing afterwards (its state stays valid). The command-line runs donate;
    the default keeps ``carry`` whole, e.g. to advance the same start twice.

    **Returns:** ``(sim, carry)``; ``sim`` may be a re-sized simulation.
    """
    dtype = carry.state.time.dtype
    params = sim.cfg.params(dtype) if params is None else jax.tree.map(_as(dtype), params)
    engine = host_loop.SingleEngine(sim)
    engine, carry = host_loop.run_to(
        engine, carry, params, t_target, steps_per_chunk, retries, max_grows, donate
    )
    return engine.sim, carry
