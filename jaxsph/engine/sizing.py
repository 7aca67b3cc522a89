"""Neighbour-list sizing: the first h solve and the specs a list is allocated with.

The cell-search list must reach every h (1 + margin) (λ h (1 + margin) with the cohesion option,
``NeighbourSpec.reach``); the compact row blocks are planned from the
measured neighbour counts (:func:`~jaxsph.neighbours.lists.plan_blocks`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.config import Config, ConfigError, Params
from jaxsph.core.state import State
from jaxsph.engine.memory import guard_search
from jaxsph.neighbours.cell_fill import fill_overflow, list_counts
from jaxsph.neighbours.cell_search import (
    CHUNK_CANDIDATES,
    FILL_CANDIDATES,
    grown_grid,
    plan_grid,
    search,
)
from jaxsph.neighbours.lists import (
    NeighbourBuilder,
    Neighbours,
    NeighbourSpec,
    plan_blocks,
    row_counts,
)
from jaxsph.physics.density import h_tolerance, solve_h
from jaxsph.physics.kernel import nominal_h


def _plan(cfg: Config, nbrs: Neighbours, multiplier: float):
    """(k_max, narrow row blocks) planned from the neighbour counts recorded in ``nbrs``."""
    return plan_blocks(np.asarray(nbrs.counts), cfg.neighbour_blocks, multiplier)


def _plan_short(cfg: Config, spec: NeighbourSpec, nbrs: Neighbours, multiplier: float):
    """The short list's (k_max, blocks) of a split spec from ``nbrs.short_counts``, else
    the spec's own (unused) values."""
    if not spec.split:
        return spec.short_k_max, spec.short_blocks
    return plan_blocks(np.asarray(nbrs.short_counts), cfg.neighbour_blocks, multiplier)


def with_grid(cfg: Config, spec: NeighbourSpec, pos, h) -> NeighbourSpec:
    """``spec`` with a cell grid sized for the search of ``h`` at ``pos`` (host side; the
    search buffers are measured, :func:`~jaxsph.neighbours.cell_search.plan_grid`)."""
    radius = spec.radius(jnp.asarray(h))
    grid = plan_grid(pos, radius, spec.box, cfg.capacity_multiplier, None, _candidates(spec))
    return spec.grown(grid=grid)


def _candidates(spec: NeighbourSpec) -> int:
    """Candidates per chunk of the cell search of ``spec``."""
    return CHUNK_CANDIDATES if spec.two_level else FILL_CANDIDATES


def common_grid(cfg: Config, spec: NeighbourSpec, states) -> NeighbourSpec:
    """``spec`` with search buffers that hold the search of every state in ``states`` (the
    members of an ensemble share one grid; its cells are ``spec``'s)."""
    grid = spec.grid
    for s in states:
        radius = spec.radius(s.h)
        grid = plan_grid(s.pos, radius, spec.box, cfg.capacity_multiplier, grid, _candidates(spec))
    return spec.grown(grid=grid)


def fit_neighbours(cfg: Config, pos, h, spec: NeighbourSpec):
    """A neighbour list at ``pos`` with h_ref = ``h`` that does not overflow: one cell search
    (its buffers grown until it holds every pair), the row blocks planned from the counts it
    gives (:func:`~jaxsph.neighbours.lists.plan_blocks`), then the compact lists packed from it.
    Every allocation is first checked against the memory limit (:func:`jaxsph.engine.memory.guard`).
    """
    n = pos.shape[0]
    if spec.grid is None:
        spec = with_grid(cfg, spec, pos, h)
    radius = spec.radius(jnp.asarray(h))
    if not spec.two_level:
        return _fit_one_level(cfg, pos, h, spec, radius)
    for _ in range(20):
        guard_search(cfg, pos, spec)  # one-line ConfigError if it cannot fit
        big = _search(pos, radius, spec.grid)
        if bool(big.overflow(spec.grid)):
            spec = spec.grown(grid=grown_grid(spec.grid, big.stats))
            continue
        long, short = row_counts(big, pos, h, spec)
        k_fit, blocks = plan_blocks(np.asarray(long), cfg.neighbour_blocks, cfg.capacity_multiplier)
        spec = spec.grown(k_max=k_fit, blocks=blocks)
        if short is not None:
            short_fit = plan_blocks(
                np.asarray(short), cfg.neighbour_blocks, cfg.capacity_multiplier
            )
            spec = spec.grown(short_k_max=short_fit[0], short_blocks=short_fit[1])
        guard_search(cfg, pos, spec)
        nbrs = NeighbourBuilder(spec, n, cfg.dim).compact(big, pos, h)
        if not bool(nbrs.overflow):
            return spec, nbrs
    raise RuntimeError("could not size the neighbour list")


_search = jax.jit(search, static_argnames="grid")
_list_counts = jax.jit(list_counts, static_argnames="grid")


def _fit_one_level(cfg: Config, pos, h, spec: NeighbourSpec, radius):
    """:func:`fit_neighbours` of a one-level spec: the counts of one sweep of the search
    (no pairs kept) plan the blocks, and the builder fills the lists."""
    n = pos.shape[0]
    h = jnp.asarray(h)
    for _ in range(20):
        guard_search(cfg, pos, spec)
        _, counts, stats = _list_counts(pos, radius, spec.keep_radii(h), spec.grid)
        if bool(fill_overflow(stats, spec.grid)):
            spec = spec.grown(grid=grown_grid(spec.grid, stats))
            continue
        counts = np.sort(np.asarray(counts), axis=1)
        k_fit, blocks = plan_blocks(counts[0], cfg.neighbour_blocks, cfg.capacity_multiplier)
        spec = spec.grown(k_max=k_fit, blocks=blocks)
        if spec.split:
            short_k, short_blocks = plan_blocks(
                counts[1], cfg.neighbour_blocks, cfg.capacity_multiplier
            )
            spec = spec.grown(short_k_max=short_k, short_blocks=short_blocks)
        guard_search(cfg, pos, spec)
        nbrs = builder(spec, n, cfg.dim).allocate(pos, h)
        if not bool(nbrs.overflow):
            return spec, nbrs
        spec = spec.grown(grid=grown_grid(spec.grid, nbrs.search))
        del nbrs  # freed before the larger lists are built
    raise RuntimeError("could not size the neighbour list")


def local_h(pos, mass, box: float, n_ngb: float, dim: int) -> np.ndarray:
    """A first guess of every particle's h (host side): the fixed-kernel-mass h at the density
    of the 3^d cells around its own, cells about the nominal h wide."""
    mass = np.broadcast_to(np.asarray(mass, np.float64), pos.shape[:1])
    h_bar = float(nominal_h(mass.sum() / box**dim, mass.mean(), n_ngb, dim))
    per_side = max(3, int(box / h_bar))
    cell = box / per_side
    ids = np.floor(np.asarray(pos, np.float64) / cell).astype(np.int64) % per_side
    flat = np.ravel_multi_index(tuple(ids.T), (per_side,) * dim)
    block = np.bincount(flat, mass, per_side**dim).reshape((per_side,) * dim)
    for axis in range(dim):  # the sum over the 3^d cells around each (periodic)
        block = block + np.roll(block, 1, axis) + np.roll(block, -1, axis)
    rho = block.reshape(-1)[flat] / (3.0 * cell) ** dim
    return np.asarray(nominal_h(rho, mass, n_ngb, dim))


def initial_density(cfg: Config, pos, mass, params: Params):
    """Converged h, rho, f for particles at ``pos``; returns (spec, nbrs, DensityResult).

    The h solve is :func:`solve_density`'s; the list is then rebuilt at the converged h.
    """
    dens = solve_density(cfg, pos, mass, params.n_ngb)[2]  # its lists freed before the fit
    spec = initial_spec(dens.h, cfg.box, cfg)  # skins: fractions of the converged mean h
    try:
        spec, nbrs = fit_neighbours(cfg, pos, dens.h, spec)
    except ConfigError as refused:
        if not spec.two_level:
            raise
        # the standing list does not fit: one level needs the least memory
        try:
            spec, nbrs = fit_neighbours(cfg, pos, dens.h, one_level(spec))
        except ConfigError:
            raise refused from None
        warnings.warn(
            f"{refused} -- using one-level neighbour lists instead (compact_skin = None)",
            stacklevel=2,
        )
    return spec, nbrs, dens


def solve_density(cfg: Config, pos, mass, n_ngb, spec: NeighbourSpec | None = None, grid=None):
    """The h solve of paper Eq. 5 from scratch at ``pos``: (spec, nbrs, DensityResult).

    The solve (:func:`~jaxsph.physics.density.solve_h`, ``cfg.h_init_iters`` Newton steps,
    then ``cfg.h_extra_iters`` more where unconverged) starts from :func:`local_h`; one
    one-level list reaching 1.3 times that serves it (1.5 times farther for the particles
    whose h hit its cap), sized by :func:`fit_neighbours` (memory guarded).

    ``spec``: the spec an earlier call returned, for a caller that solves at many nearby
    positions (the glass builder's density noise): its list is allocated first, and only
    re-planned if it overflows, so the list and the solve compile once per shape. ``grid``:
    a cell grid to start from instead of measuring one (:func:`with_grid`), e.g. that of a list
    of about the same radius at about the same positions (its buffers grow if they must).
    """
    dim = pos.shape[1]
    h0 = jnp.asarray(local_h(np.asarray(pos), np.asarray(mass), cfg.box, cfg.n_ngb, dim))
    h0 = h0.astype(pos.dtype)
    tol = h_tolerance(cfg, pos.dtype)
    reach = 1.3 * h0
    reuse = spec is not None
    # the lists serve only this solve: one level (no standing list, the least memory)
    if spec is None:
        spec = one_level(initial_spec(reach, cfg.box, cfg)).grown(grid=grid)
    nbrs = None
    for _ in range(10):
        nbrs = None  # the last try's lists are freed before the next ones are built
        if reuse:
            nbrs = builder(spec, pos.shape[0], dim).allocate(pos, reach)
            if bool(nbrs.overflow):
                nbrs = None
        if nbrs is None:
            spec, nbrs = fit_neighbours(cfg, pos, reach, spec)
        cap = nbrs.h_ref * (1.0 + spec.margin)
        dens = solve_h(
            pos, mass, h0, nbrs.hydro, cfg.box, n_ngb, cfg, cap, cfg.h_init_iters, cfg.h_extra_iters
        )
        if not bool(jnp.any(dens.h >= cap)) and float(jnp.max(dens.residual)) <= tol:
            break
        # the vapour's h outgrew the list: reach 1.5 times farther where h hit its cap (the
        # grid's cells are kept, its buffers grow if they must: fewer compilations)
        reach = jnp.where(dens.h >= cap, 1.5 * reach, reach)
        spec = one_level(initial_spec(reach, cfg.box, cfg)).grown(grid=spec.grid)
        reuse = False
    return spec, nbrs, dens


@functools.lru_cache(maxsize=16)
def builder(spec: NeighbourSpec, n: int, dim: int) -> NeighbourBuilder:
    """The builder of ``spec``'s lists for n particles, one per shape: its jitted allocation
    compiles once however often it is called."""
    return NeighbourBuilder(spec, n, dim)


def one_level(spec: NeighbourSpec) -> NeighbourSpec:
    """``spec`` with one level (no standing list: every due compaction is a rebuild, and
    the search fills the lists itself, :mod:`jaxsph.neighbours.cell_fill`) and no cell grid yet."""
    return dataclasses.replace(spec, compact_skin=None, grid=None)


def _with_compact_skin(cfg: Config, spec: NeighbourSpec, h) -> NeighbourSpec:
    """``spec`` with the compact skin ``cfg.compact_skin`` mean(``h``), times λ^d with the
    cohesion option (``Config`` docstring); the big list's skin is at least twice that, so
    that particles may travel as far again before the next cell search."""
    if cfg.compact_skin is None:
        return spec
    scale = float(cfg.cohesion_range) ** cfg.dim
    compact = cfg.compact_skin * scale * float(np.mean(np.asarray(h)))
    return dataclasses.replace(spec, compact_skin=compact, skin=max(spec.skin, 2.0 * compact))


def grown_spec(cfg: Config, spec: NeighbourSpec, nbrs: Neighbours, state: State) -> NeighbourSpec:
    """A larger spec after ``nbrs`` reported trouble (overflow or an h at its cap).

    The row blocks are re-planned from the counts of every rebuild since ``nbrs`` was
    allocated (:func:`~jaxsph.neighbours.lists.plan_blocks`); the widest block never narrows; the
    search buffers grow past the largest counts recorded."""
    k_fit, blocks = _plan(cfg, nbrs, cfg.capacity_multiplier)
    k_max = max(spec.k_max, k_fit)
    short_k, short_blocks = _plan_short(cfg, spec, nbrs, cfg.capacity_multiplier)
    short_k = max(spec.short_k_max, short_k)
    grid = grown_grid(spec.grid, nbrs.search)
    unchanged = (grid, k_max, blocks, short_k, short_blocks) == (
        spec.grid,
        spec.k_max,
        spec.blocks,
        spec.short_k_max,
        spec.short_blocks,
    )
    if bool(nbrs.overflow) and unchanged:
        k_max = math.ceil(spec.k_max * 1.5)
        short_k = math.ceil(spec.short_k_max * 1.5)
    margin = old_margin = spec.margin
    if bool(nbrs.cutoff_short):
        margin = min(2.0 * margin, 0.5)
    spec = spec.grown(
        k_max=k_max,
        margin=margin,
        blocks=blocks,
        short_k_max=short_k,
        short_blocks=short_blocks,
        grid=grid,
    )
    if margin != old_margin:  # a wider margin searches farther: measure the buffers again
        spec = with_grid(cfg, spec, state.pos, state.h)
    return spec


def widened_spec(spec: NeighbourSpec, nbrs: Neighbours, n: int) -> NeighbourSpec:
    """More room in every list (every row block 1.25 times wider, with 1.25 times the rows
    above each block boundary, and the search buffers 1.25 times larger), for a failure that
    a dropped pair may have caused without raising an overflow flag."""
    del nbrs
    grid = spec.grid
    grid = dataclasses.replace(
        grid,
        cand_cap=math.ceil(1.25 * grid.cand_cap),
        pair_cap=math.ceil(1.25 * grid.pair_cap),
        extra_cap=math.ceil(1.25 * grid.extra_cap),
    )
    return spec.widened(1.25, n).grown(grid=grid)


def initial_spec(h, box, cfg) -> NeighbourSpec:
    """Sizes for a start with smoothing lengths ``h`` (host arrays); no grid yet."""
    h = np.asarray(h)
    spec = NeighbourSpec(
        box=float(box),
        skin=cfg.skin * float(h.mean()),
        margin=cfg.h_margin,
        k_max=8,
        reach=float(cfg.cohesion_range),  # the cohesion pass needs pairs within λ h
    )
    return _with_compact_skin(cfg, spec, h)
