"""Ensembles: one configuration over a batch of parameter values or initial states, run as one
compiled ``vmap`` of the chunked scan.

Every member has its own state, time, Δt and neighbour list; they share one neighbour spec (the
largest any member needs), so their arrays stack. Neighbour rebuilds and the full h solve run
only when some member needs them (:mod:`jaxsph.batching`), and each member computes exactly what
it would alone: a member equals its unbatched run to rounding (1e-10 in float64 is tested).

Typical use::

    ens, carry = setup_ensemble(cfg, pos, mass, T=[0.7, 0.8, 0.9])     # pos [N, d] or [B, N, d]
    params = ensemble_params(cfg, 3, T0=[0.7, 0.8, 0.9])
    ens, carry = advance_ensemble(ens, carry, params, 1.0)
    s = member(carry, 1).state
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from . import errors
from .config import Config, ConfigError, Params
from .neighbours import NeighbourBuilder, Neighbours, NeighbourSpec, plan_blocks, quiet_jaxmd
from .scan import make_chunk
from .simulation import Simulation, setup
from .sizing import grown_spec, widened_spec
from .step import Carry, make_dynamic_step, make_static_step, neighbour_trouble


class Ensemble:
    """``size`` members of one configuration sharing one neighbour spec.

    ``chunk_fn(n)``: the jitted, vmapped chunk (carry [B], params [B], t_target);
    ``run_steps(carry, params, n)``: exactly ``n`` steps of every member, pure and
    differentiable; ``sim``: the single-member :class:`~jaxsph.simulation.Simulation` with the
    same spec (a member's carry runs on it unbatched, and its checkpoint restarts as a run).
    """

    def __init__(self, cfg: Config, spec: NeighbourSpec, n: int, size: int):
        self.cfg, self.spec, self.n, self.size = cfg, spec, n, size
        self.sim = Simulation(cfg, spec, n)
        self.builder = NeighbourBuilder(spec, n, cfg.dim)
        make = make_static_step if cfg.fixed_particles else make_dynamic_step
        self.step = make(cfg, self.builder, batched=True)
        self._chunks = {}

    def chunk_fn(self, n_steps: int):
        """The jitted ensemble chunk of ``n_steps`` steps (compiled once per length)."""
        if n_steps not in self._chunks:
            chunk = make_chunk(self.step, n_steps, batched=True)
            self._chunks[n_steps] = jax.jit(jax.vmap(chunk, in_axes=(0, 0, None)))
        return self._chunks[n_steps]

    def run_steps(self, carry: Carry, params: Params, n_steps: int) -> Carry:
        """Exactly ``n_steps`` steps of every member; differentiable in ``params`` [B]."""
        chunk = make_chunk(self.step, n_steps, batched=True)
        t = jnp.asarray(jnp.inf, carry.state.time.dtype)
        return jax.vmap(chunk, in_axes=(0, 0, None))(carry, params, t)

    def fresh_neighbours(self, carry: Carry) -> Neighbours:
        """Lists for every member at its current state, one jax-md capacity for all."""
        states = [member(carry, b).state for b in range(self.size)]
        return _common_neighbours(self.builder, states)


def ensemble_params(cfg: Config, size: int, dtype=None, **values) -> Params:
    """:class:`Params` with leaves of shape [size]: ``cfg``'s values, with ``values`` (one
    number or ``size`` numbers per parameter, e.g. ``kappa=[0.005, 0.01]``) replacing them."""
    dtype = dtype or (jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32)
    base = cfg.params(dtype)
    unknown = set(values) - set(Params._fields)
    if unknown:
        raise ConfigError(
            f"invalid ensemble parameter {sorted(unknown)[0]!r}: "
            f"allowed {', '.join(Params._fields)}"
        )
    leaves = {}
    for name in Params._fields:
        v = jnp.asarray(values.get(name, getattr(base, name)), dtype)
        if v.ndim == 1 and v.shape[0] != size:
            raise ConfigError(f"invalid {name}: {v.shape[0]} values for an ensemble of {size}")
        leaves[name] = jnp.broadcast_to(v, (size,))
    return Params(**leaves)


def setup_ensemble(cfg: Config, pos, mass, *, size=None, T=None, u=None, vel=None, dtype=None):
    """Initial states of an ensemble and its :class:`Ensemble`.

    **Arguments:** ``pos`` [N, d] (shared) or [B, N, d]; ``mass`` scalar, [N] or [B, N];
    ``T`` / ``u`` / ``vel`` shared or per member (a leading axis of length B; a length-B
    sequence of scalars for ``T``). ``size`` is B when nothing else says it.

    **Returns:** ``(ens, carry)``, ``carry`` a :class:`~jaxsph.step.Carry` with leaves [B, ...].
    """
    pos = np.asarray(pos)
    size = _batch_size(size, pos, T, u, vel, mass)
    members = []
    for b in range(size):
        members.append(
            setup(
                cfg,
                _take(pos, b, 3),
                _take(mass, b, 2),
                T=None if T is None else _take(T, b, 1 if np.ndim(T) == 1 else 2),
                u=None if u is None else _take(u, b, 2),
                vel=None if vel is None else _take(vel, b, 3),
                dtype=dtype,
            )
        )
    spec = _common_spec(cfg, [s for s, _ in members], [c.nbrs for _, c in members])
    states = [c.state for _, c in members]
    ens = Ensemble(cfg, spec, states[0].n, size)
    nbrs = _common_neighbours(ens.builder, states)
    return ens, Carry(_stack(states), nbrs, _stack([c.status for _, c in members]))


def member(carry: Carry, b: int) -> Carry:
    """Member ``b`` of a batched carry (runs unbatched on ``ens.sim``)."""
    return jax.tree_util.tree_map(lambda x: x[b], carry)


def advance_ensemble(
    ens: Ensemble, carry: Carry, params: Params, t_target: float, *, steps_per_chunk=None
):
    """Run every member to ``t_target`` (one compiled call per chunk); redo a chunk for all
    members with a larger common spec when any member's list overflowed; raise
    :class:`~jaxsph.errors.SimulationError` naming the member when one fails.

    **Returns:** ``(ens, carry)``; ``ens`` may be re-sized.
    """
    dt_max = float(jnp.max(params.dt_max))
    if steps_per_chunk is None:
        remaining = t_target - float(jnp.min(carry.state.time))
        steps_per_chunk = max(1, min(2000, math.ceil(remaining / dt_max * (1 + 1e-9))))
    target = jnp.asarray(t_target, carry.state.time.dtype)
    redos = 0
    while bool(jnp.any(carry.state.time < target)):
        out = ens.chunk_fn(steps_per_chunk)(carry, params, target)
        trouble = np.asarray(neighbour_trouble(out.nbrs))
        if trouble.any():
            specs = [
                grown_spec(ens.cfg, ens.spec, member(out, b).nbrs, member(out, b).state)
                for b in np.flatnonzero(trouble)
            ]
            ens = _resized(ens, specs)
            carry = carry._replace(nbrs=ens.fresh_neighbours(carry))
            continue
        codes = np.asarray(out.status.code)
        if (codes & errors.H_SOLVE).any() and redos < 2:
            redos += 1
            b = int(np.flatnonzero(codes & errors.H_SOLVE)[0])
            ens = _resized(ens, [widened_spec(ens.spec, member(carry, b).nbrs, ens.n)])
            carry = carry._replace(nbrs=ens.fresh_neighbours(carry))
            continue
        for b in np.flatnonzero(codes):
            try:
                errors.raise_if_failed(member(out, int(b)).status)
            except errors.SimulationError as err:
                err.args = (f"ensemble member {int(b)}: {err}",)
                err.member = int(b)
                raise
        carry = out
    return ens, carry


# ---------------------------------------------------------------------------------------------


def _batch_size(size, pos, T, u, vel, mass) -> int:
    """B from ``size`` and the leading axes: pos [B, N, d], T [B] or [B, N], u [B, N],
    vel [B, N, d], mass [B, N]; all that give one must agree."""
    sizes = set() if size is None else {int(size)}
    for x, batched_ndim in ((pos, 3), (u, 2), (vel, 3), (mass, 2)):
        if x is not None and np.ndim(x) == batched_ndim:
            sizes.add(np.shape(x)[0])
    if T is not None and np.ndim(T) in (1, 2):
        sizes.add(np.shape(T)[0])
    if len(sizes) != 1:
        raise ConfigError(
            "invalid ensemble: give the member count B once (size=B, or a leading axis of "
            f"length B on pos, T, u, vel or mass); got {sorted(sizes) or 'none'}"
        )
    return sizes.pop()


def _take(x, b: int, batched_ndim: int):
    """Member ``b`` of ``x`` when ``x`` carries the batch axis (ndim == batched_ndim)."""
    arr = np.asarray(x)
    return arr[b] if arr.ndim == batched_ndim else x


def _stack(carries: Sequence[Carry]) -> Carry:
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *carries)


def _covering(
    specs: Sequence[NeighbourSpec], *, k_max: int, blocks, short_k_max: int, short_blocks
) -> NeighbourSpec:
    """The first of ``specs`` with the widest reach, margin and jax-md headroom of them all."""
    return specs[0].grown(
        r_list=max(s.r_list for s in specs),
        margin=max(s.margin for s in specs),
        extra_capacity=max(s.extra_capacity for s in specs),
        k_max=k_max,
        blocks=blocks,
        short_k_max=short_k_max,
        short_blocks=short_blocks,
    )


def _common_spec(cfg: Config, sims: Sequence[Simulation], nbrs: Sequence[Neighbours]):
    """The smallest spec every member fits: widest reach and margins, blocks planned from the
    elementwise maximum of the members' sorted neighbour counts."""
    specs = [s.spec for s in sims]
    counts = np.max(np.stack([np.asarray(x.counts) for x in nbrs]), axis=0)
    k_fit, blocks = plan_blocks(counts, cfg.neighbour_blocks, cfg.capacity_multiplier)
    short_k, short_blocks = specs[0].short_k_max, specs[0].short_blocks
    if specs[0].split:  # the short list of the cohesion option, planned the same way
        short = np.max(np.stack([np.asarray(x.short_counts) for x in nbrs]), axis=0)
        short_k, short_blocks = plan_blocks(short, cfg.neighbour_blocks, cfg.capacity_multiplier)
        short_k = max(short_k, *(s.short_k_max for s in specs))
    return _covering(
        specs,
        k_max=max(k_fit, *(s.k_max for s in specs)),
        blocks=blocks,
        short_k_max=short_k,
        short_blocks=short_blocks,
    )


def _resized(ens: Ensemble, specs: Sequence[NeighbourSpec]) -> Ensemble:
    """An ensemble whose spec covers the current one and every spec in ``specs``; the row
    blocks are those of the widest spec (the last of equally wide ones)."""
    every = [ens.spec, *specs]
    widest = max(reversed(every), key=lambda s: s.k_max)
    short = max(reversed(every), key=lambda s: s.short_k_max)
    spec = _covering(
        every,
        k_max=widest.k_max,
        blocks=widest.blocks,
        short_k_max=short.short_k_max,
        short_blocks=short.short_blocks,
    )
    return Ensemble(ens.cfg, spec, ens.n, ens.size)


def _common_neighbours(builder: NeighbourBuilder, states) -> Neighbours:
    """Every member's lists at its state with one jax-md capacity (that of the fullest
    member), so the records stack; grows the capacity until no member overflows."""
    extra = builder.spec.extra_capacity
    for _ in range(10):
        with quiet_jaxmd():
            bigs = [builder.fn.allocate(s.pos, extra_capacity=extra) for s in states]
            ref = max(bigs, key=lambda x: x.max_occupancy)
            shared = [builder.fn.update(s.pos, ref) for s in states]
        if not any(bool(x.did_buffer_overflow) for x in shared):
            return _stack(
                [builder.compact(big, s.pos, s.h) for big, s in zip(shared, states, strict=True)]
            )
        extra = max(16, 2 * extra)
    raise RuntimeError("could not size a common neighbour list for the ensemble")
