"""Neighbour-list sizing: the first h solve and the specs a list is allocated with.

The jax-md list must reach every h (1 + margin) (λ h (1 + margin) with the cohesion option,
``NeighbourSpec.reach``); the compact row blocks are planned from the
measured neighbour counts (:func:`~jaxsph.neighbours.plan_blocks`).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .config import Config, Params
from .density import h_tolerance, nominal_h, solve_h
from .kernel import volume_factor
from .memory import guard_search, largest_h
from .neighbours import NeighbourBuilder, Neighbours, NeighbourSpec, plan_blocks
from .state import State


def _sized_spec(cfg: Config, h_reach, k_max: int, base: NeighbourSpec | None = None):
    """A spec whose jax-md cutoff covers smoothing lengths up to ``h_reach`` (1 + margin)."""
    spec = base or initial_spec(h_reach, cfg.box, cfg)
    r_list = float(jnp.max(h_reach)) * (1.0 + spec.margin) * 1.15 * spec.reach
    return spec.grown(r_list=max(r_list, spec.r_list), k_max=k_max)


def _plan(cfg: Config, nbrs: Neighbours, multiplier: float):
    """(k_max, narrow row blocks) planned from the neighbour counts recorded in ``nbrs``."""
    return plan_blocks(np.asarray(nbrs.counts), cfg.neighbour_blocks, multiplier)


def _plan_short(cfg: Config, spec: NeighbourSpec, nbrs: Neighbours, multiplier: float):
    """The short list's (k_max, blocks) of a split spec from ``nbrs.short_counts``, else
    the spec's own (unused) values."""
    if not spec.split:
        return spec.short_k_max, spec.short_blocks
    return plan_blocks(np.asarray(nbrs.short_counts), cfg.neighbour_blocks, multiplier)


def _fit_neighbours(cfg: Config, pos, h, spec: NeighbourSpec, big=None):
    """A neighbour list at ``pos`` with h_ref = ``h`` that does not overflow, its row blocks
    planned from its counts (:func:`~jaxsph.neighbours.plan_blocks`).

    Reuses the jax-md list ``big`` when it still reaches far enough (only re-compacts).
    """
    for _ in range(20):
        builder = NeighbourBuilder(spec, pos.shape[0], cfg.dim)
        if big is not None and float(jnp.max(h)) * (1 + spec.margin) * spec.reach <= spec.r_list:
            nbrs = builder.compact(big, pos, h)
        else:
            guard_search(cfg, pos, spec)  # one-line ConfigError if it cannot fit
            nbrs = builder.allocate(pos, h)
        k_fit, blocks = _plan(cfg, nbrs, cfg.capacity_multiplier)
        short_fit = _plan_short(cfg, spec, nbrs, cfg.capacity_multiplier)
        if not bool(nbrs.overflow) and not bool(nbrs.cutoff_short):
            if (k_fit, blocks, *short_fit) == (
                spec.k_max,
                spec.blocks,
                spec.short_k_max,
                spec.short_blocks,
            ):
                return spec, nbrs
            # re-pack into the planned blocks, same jax-md list
            spec, big = spec.grown(k_max=k_fit, blocks=blocks), nbrs.big
            spec = spec.grown(short_k_max=short_fit[0], short_blocks=short_fit[1])
            continue
        big = None if bool(nbrs.big.did_buffer_overflow) or bool(nbrs.cutoff_short) else nbrs.big
        spec = spec.grown(k_max=max(k_fit, spec.k_max), blocks=blocks)
        spec = spec.grown(
            short_k_max=max(short_fit[0], spec.short_k_max), short_blocks=short_fit[1]
        )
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
    # before any allocation: the solve's last list must reach the vapour's large h
    h_big = largest_h(np.asarray(pos), np.asarray(mass), cfg.box, cfg.n_ngb, dim)
    guard_search(cfg, pos, _sized_spec(cfg, np.array([h_big]), 8, spec))
    big = None
    for _ in range(10):
        spec, nbrs = _fit_neighbours(cfg, pos, reach, spec, big)
        cap = nbrs.h_ref * (1.0 + spec.margin)
        dens = solve(pos, mass, h0, nbrs.hydro, cap)
        if not bool(jnp.any(dens.h >= cap)) and float(jnp.max(dens.residual)) <= tol:
            break
        reach, big = 1.5 * reach, None
        spec = _sized_spec(cfg, reach, spec.k_max, spec)
    spec = _with_compact_skin(cfg, spec, dens.h)  # a fraction of the converged mean h
    spec, nbrs = _fit_neighbours(cfg, pos, dens.h, spec, nbrs.big)
    return spec, nbrs, dens


def _with_compact_skin(cfg: Config, spec: NeighbourSpec, h) -> NeighbourSpec:
    """``spec`` with the compact skin ``cfg.compact_skin`` mean(``h``), times λ^d with the
    cohesion option (at most its skin; ``Config`` docstring)."""
    if cfg.compact_skin is None:
        return spec
    scale = float(cfg.cohesion_range) ** cfg.dim
    skin = min(cfg.compact_skin * scale * float(np.mean(np.asarray(h))), spec.skin)
    return dataclasses.replace(spec, compact_skin=skin)


def support_estimate(cfg: Config, n: int) -> float:
    """The nominal support radius h of ``n`` particles filling the box."""
    return (cfg.n_ngb * cfg.box**cfg.dim / (volume_factor(cfg.dim) * n)) ** (1.0 / cfg.dim)


def grown_spec(cfg: Config, spec: NeighbourSpec, nbrs: Neighbours, state: State) -> NeighbourSpec:
    """A larger spec after ``nbrs`` reported trouble (overflow or too short a reach).

    The row blocks are re-planned from the counts of every rebuild since ``nbrs`` was
    allocated (:func:`~jaxsph.neighbours.plan_blocks`); the widest block never narrows."""
    k_fit, blocks = _plan(cfg, nbrs, spec.capacity_multiplier)
    k_max = max(spec.k_max, k_fit)
    short_k, short_blocks = _plan_short(cfg, spec, nbrs, spec.capacity_multiplier)
    short_k = max(spec.short_k_max, short_k)
    unchanged = (k_max, blocks, short_k, short_blocks) == (
        spec.k_max,
        spec.blocks,
        spec.short_k_max,
        spec.short_blocks,
    )
    if bool(nbrs.overflow) and unchanged:
        k_max = math.ceil(spec.k_max * 1.5)
        short_k = math.ceil(spec.short_k_max * 1.5)
    extra = spec.extra_capacity
    if bool(nbrs.big.did_buffer_overflow):
        extra = max(2 * extra, 16)
    margin, r_list = spec.margin, spec.r_list
    if bool(nbrs.cutoff_short):
        margin = min(2.0 * margin, 0.5)
        r_list = max(r_list * 1.3, float(jnp.max(state.h)) * (1 + margin) * 1.15 * spec.reach)
    return spec.grown(
        r_list=r_list,
        k_max=k_max,
        margin=margin,
        extra_capacity=extra,
        blocks=blocks,
        short_k_max=short_k,
        short_blocks=short_blocks,
    )


def widened_spec(spec: NeighbourSpec, nbrs: Neighbours, n: int) -> NeighbourSpec:
    """More room in both lists (jax-md dense and compact: every row block 1.25 times wider,
    with 1.25 times the rows above each block boundary), for a failure that a dropped pair may
    have caused without raising an overflow flag."""
    extra = max(16, 2 * spec.extra_capacity, int(nbrs.big.max_occupancy) // 2)
    return spec.widened(1.25, n).grown(extra_capacity=extra)


def initial_spec(h, box, cfg, k_max=None) -> NeighbourSpec:
    """Sizes for a start with smoothing lengths ``h`` (host arrays)."""
    h = np.asarray(h)
    margin = cfg.h_margin
    reach = float(cfg.cohesion_range)  # the cohesion pass needs pairs within λ h
    r_list = float(h.max()) * (1.0 + margin) * 1.15 * reach
    skin = cfg.skin * float(h.mean())
    if k_max is None:
        k_max = 8
    spec = NeighbourSpec(
        box=float(box),
        r_list=r_list,
        skin=skin,
        margin=margin,
        k_max=int(k_max),
        capacity_multiplier=cfg.capacity_multiplier,
        reach=reach,
    )
    return _with_compact_skin(cfg, spec, h)
