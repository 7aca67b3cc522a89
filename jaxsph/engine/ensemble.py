"""Ensembles: one configuration over a batch of parameter values or initial states, run as one
compiled ``vmap`` of the chunked scan.

Every member has its own state, time, Δt and neighbour list; they share one neighbour spec (the
largest any member needs), so their arrays stack. Neighbour rebuilds and the full h solve run
only when some member needs them (:mod:`jaxsph.core.batching`), and each member computes exactly
what it would alone: a member equals its unbatched run to rounding (1e-10 in float64 is tested).

Typical use::

    params = ensemble_params(cfg, 3, T0=[0.7, 0.8, 0.9])
    ens, carry = setup_ensemble(cfg, pos, mass, params=params)  # each member starts at its T0
    ens, carry = advance_ensemble(ens, carry, 1.0)               # with the params of set-up
    s = member(carry, 1).state
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from jax.tree_util import tree_map

from jaxsph.config import Config, ConfigError, Params, run_dtype
from jaxsph.core.batching import member
from jaxsph.engine import host_loop
from jaxsph.engine.memory import guard_search
from jaxsph.engine.placement import pick_devices
from jaxsph.engine.scan import make_chunk
from jaxsph.engine.simulation import Simulation, compiled, setup
from jaxsph.engine.sizing import common_grid, grown_spec, widened_spec
from jaxsph.engine.step import Carry
from jaxsph.neighbours.lists import NeighbourBuilder, Neighbours, NeighbourSpec, plan_blocks


class Ensemble:
    """``size`` members of one configuration sharing one neighbour spec.

    ``chunk_fn(n)``: the jitted, vmapped chunk (carry [B], params [B], t_target);
    ``run_steps(carry, params, n)``: exactly ``n`` steps of every member, pure and
    differentiable; ``sim``: the single-member :class:`~jaxsph.engine.simulation.Simulation` with
    the same spec (a member's carry runs on it unbatched, and its checkpoint restarts as a run).

    ``devices``: the devices the members are spread over (default: every device of every
    process, ``jax.devices()``; a number picks the first that many). With more than one, the
    member axis is sharded over a one-axis :class:`jax.sharding.Mesh` ("members") and each
    device runs its block of members in one compiled program (``shard_map``); a member count
    the device count does not divide is padded with copies of the last member, which never
    show in the outputs. With one device the chunk is the plain ``jit(vmap)``.
    """

    batched = True

    def __init__(
        self, cfg: Config, spec: NeighbourSpec, n: int, size: int, devices=None, params=None
    ):
        self.cfg, self.spec, self.n, self.size = cfg, spec, n, size
        self.params = params  # the members' Params [size] (None: cfg's for every member)
        self.devices = pick_devices(devices)
        self.sim = Simulation(cfg, spec, n)
        # shared with every equal ensemble in the process (compiled once)
        layout = (size, tuple(self.devices))
        self.builder, self.step, self._chunks = compiled(cfg, spec, n, True, layout)

    @property
    def mesh(self) -> Mesh:
        """The one-axis ("members") mesh of :attr:`devices`."""
        return Mesh(np.asarray(self.devices), ("members",))

    @property
    def padded_size(self) -> int:
        """Members including the padding: the next multiple of the device count."""
        d = len(self.devices)
        return -(-self.size // d) * d

    def chunk_program(self, n_steps: int):
        """The compiled chunk of ``n_steps`` steps on padded, member-sharded global arrays
        (carry [padded_size], params [padded_size], t_target); what :meth:`chunk_fn` runs."""
        key = ("program", n_steps)
        if key not in self._chunks:
            chunk = jax.vmap(make_chunk(self.step, n_steps, batched=True), in_axes=(0, 0, None))
            if len(self.devices) > 1:
                rows = PartitionSpec("members")
                # each device runs its members' vmapped chunk alone: no collective in the step
                # (a branch taken by none of a device's members is skipped on that device)
                specs = (rows, rows, PartitionSpec())
                chunk = jax.shard_map(
                    chunk, mesh=self.mesh, in_specs=specs, out_specs=rows, check_vma=False
                )
            self._chunks[key] = jax.jit(chunk)
        return self._chunks[key]

    @property
    def chunk_programs(self) -> dict:
        """The chunk programs made so far, by their number of steps (see
        :meth:`chunk_program`); a sweep of one shape needs one compiled program each."""
        return {key[1]: p for key, p in self._chunks.items() if key[0] == "program"}

    def chunk_fn(self, n_steps: int):
        """The ensemble chunk of ``n_steps`` steps (compiled once per length) on host-side
        batched carries [size]: pads, shards, runs :meth:`chunk_program` and returns the real
        members (gathered from every process under ``jax.distributed``)."""
        program = self.chunk_program(n_steps)
        if len(self.devices) == 1:
            return program

        def run(carry: Carry, params: Params, t_target) -> Carry:
            sharding = NamedSharding(self.mesh, PartitionSpec("members"))
            put = functools.partial(_global, sharding=sharding, pad=self.padded_size)
            t = jax.device_put(jnp.asarray(t_target), NamedSharding(self.mesh, PartitionSpec()))
            out = program(tree_map(put, carry), tree_map(put, params), t)
            return tree_map(lambda x: jnp.asarray(_gathered(x)[: self.size]), out)

        return run

    def run_steps(self, carry: Carry, params: Params, n_steps: int) -> Carry:
        """Exactly ``n_steps`` steps of every member; differentiable in ``params`` [B]."""
        chunk = make_chunk(self.step, n_steps, batched=True)
        t = jnp.asarray(jnp.inf, carry.state.time.dtype)
        return jax.vmap(chunk, in_axes=(0, 0, None))(carry, params, t)

    def fresh_neighbours(self, carry: Carry) -> Neighbours:
        """Lists for every member at its current state, one spec for all; refused
        in one line (:func:`jaxsph.engine.memory.guard_search`) when the rebuild cannot fit."""
        states = [member(carry, b).state for b in range(self.size)]
        _guard_batch(self.cfg, self.spec, states)
        return _common_neighbours(self.builder, states)

    def resized(self, spec: NeighbourSpec) -> Ensemble:
        """This ensemble (same members and devices) with neighbour spec ``spec``."""
        return Ensemble(self.cfg, spec, self.n, self.size, self.devices, self.params)

    def grown(self, out: Carry, members: Sequence[int]) -> Ensemble:
        """A larger common spec after ``members`` of ``out`` reported neighbour trouble."""
        specs = [
            grown_spec(self.cfg, self.spec, member(out, b).nbrs, member(out, b).state)
            for b in members
        ]
        return _resized(self, specs)

    def widened(self, carry: Carry, b: int) -> Ensemble:
        """More room in every list after member ``b`` failed its h solve."""
        return _resized(self, [widened_spec(self.spec, member(carry, b).nbrs, self.n)])


def ensemble_params(cfg: Config, size: int, dtype=None, **values) -> Params:
    """:class:`Params` with leaves of shape [size]: ``cfg``'s values, with ``values`` (one
    number or ``size`` numbers per parameter, e.g. ``kappa=[0.005, 0.01]``) replacing them."""
    dtype = run_dtype(dtype)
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


def setup_ensemble(
    cfg: Config,
    pos,
    mass,
    *,
    params=None,
    size=None,
    T=None,
    u=None,
    vel=None,
    dtype=None,
    devices=None,
):
    """Initial states of an ensemble and its :class:`Ensemble`.

    **Arguments:** ``pos`` [N, d] (shared) or [B, N, d]; ``mass`` scalar, [N] or [B, N];
    ``T`` / ``u`` / ``vel`` shared or per member (a leading axis of length B; a length-B
    sequence of scalars for ``T``). ``size`` is B when nothing else says it. ``devices``: see
    :class:`Ensemble` (default: all of them).
    ``params``: the members' :class:`~jaxsph.config.Params` (:func:`ensemble_params`): each
    member is set up with its own values (as :func:`~jaxsph.engine.simulation.setup` with
    ``params=``), starts at its own T0 (its ``quench_from`` with a quench) unless ``T`` or
    ``u`` is given, and :func:`advance_ensemble` runs with them unless told otherwise.

    **Returns:** ``(ens, carry)``, ``carry`` a :class:`~jaxsph.engine.step.Carry` with leaves [B,
    ...].
    """
    pos = np.asarray(pos)
    if params is not None:
        size = _batch_size(size, pos, T, u, vel, mass, len(np.asarray(params.T0)))
        if T is None and u is None:
            T = np.asarray(params.T0 if cfg.quench_from is None else params.quench_from)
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
                params=None if params is None else member(params, b),
            )
        )
    spec = _common_spec(cfg, [s for s, _ in members], [c.nbrs for _, c in members])
    states = [c.state for _, c in members]
    spec = common_grid(cfg, spec, states)
    _guard_batch(cfg, spec, states)  # all members' lists at once, before they are built
    ens = Ensemble(cfg, spec, states[0].n, size, devices, params)
    nbrs = _common_neighbours(ens.builder, states)
    return ens, Carry(_stack(states), nbrs, _stack([c.status for _, c in members]))


def advance_ensemble(
    ens: Ensemble,
    carry: Carry,
    t_target: float,
    *,
    params: Params | None = None,
    steps_per_chunk=None,
    retries: int = 2,
    max_grows: int = 8,
):
    """Run every member to ``t_target`` (one compiled call per chunk) with the host loop of
    :func:`jaxsph.engine.simulation.advance` (:mod:`jaxsph.engine.host_loop`): a chunk is redone
    for all members with a larger common spec when any member's list overflowed (the new lists pass
    the memory guard), a list still overflowing after ``max_grows`` enlargements in a row
    stops with :class:`~jaxsph.engine.errors.NeighbourListError`, an h-solve failure is retried
    ``retries`` times with wider lists, and any other failure raises
    :class:`~jaxsph.engine.errors.SimulationError` naming the member (``err.member``).

    ``params``: the members' :class:`~jaxsph.config.Params` [B] (default: those given to
    :func:`setup_ensemble`, else ``ens.cfg``'s for every member). The arguments are those of
    :func:`~jaxsph.engine.simulation.advance`.

    **Returns:** ``(ens, carry)``; ``ens`` may be re-sized.
    """
    if isinstance(t_target, Params):
        raise TypeError(
            "advance_ensemble(ens, carry, t_target, *, params=None): pass the parameters "
            "as params=..., after the target time"
        )
    if params is None:
        params = ens.params
    if params is None:
        params = ensemble_params(ens.cfg, ens.size, carry.state.time.dtype)
    return host_loop.run_to(ens, carry, params, t_target, steps_per_chunk, retries, max_grows)


# ---------------------------------------------------------------------------------------------


def _batch_size(size, pos, T, u, vel, mass, params_size=None) -> int:
    """B from ``size`` and the leading axes: pos [B, N, d], T [B] or [B, N], u [B, N],
    vel [B, N, d], mass [B, N], the params' [B]; all that give one must agree."""
    sizes = set() if size is None else {int(size)}
    if params_size is not None:
        sizes.add(int(params_size))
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
    """The first of ``specs`` with the widest margin and search buffers of them all."""
    grid = specs[0].grid
    grid = dataclasses.replace(
        grid,
        **{
            f: max(getattr(s.grid, f) for s in specs)
            for f in ("col_cap", "cand_cap", "pair_cap", "extra_cap")
        },
    )
    return specs[0].grown(
        grid=grid,
        margin=max(s.margin for s in specs),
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
    return ens.resized(spec)


def _common_neighbours(builder: NeighbourBuilder, states) -> Neighbours:
    """Every member's lists at its state with the one spec of the ensemble, stacked (a list
    that overflows is flagged, and the host loop grows the spec)."""
    return _stack([builder.allocate(s.pos, s.h) for s in states])


def _global(x, *, sharding: NamedSharding, pad: int):
    """Host array ``x`` [B, ...] padded to ``pad`` rows with copies of its last row, as a
    global array sharded by ``sharding`` (each process supplies its own devices' rows)."""
    x = np.asarray(x)
    if x.shape[0] < pad:
        x = np.concatenate([x, np.repeat(x[-1:], pad - x.shape[0], axis=0)])
    return jax.make_array_from_callback(x.shape, sharding, lambda index: x[index])


def _gathered(x) -> np.ndarray:
    """Every row of a member-sharded global array on this host (from all processes)."""
    if x.is_fully_addressable:
        return np.asarray(x)
    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def _guard_batch(cfg: Config, spec: NeighbourSpec, states) -> None:
    """The memory guard for the lists of a batch: every member holds its own lists, and a
    rebuild under the ensemble's ``vmap`` searches for all members at once."""
    guard_search(cfg, states[0].pos, spec, members=len(states))
