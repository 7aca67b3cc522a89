"""Regular lattices (optionally jittered): quick, deterministic initial conditions."""

from __future__ import annotations

import numpy as np


def lattice(n_side: int, dim: int, box: float = 1.0, jitter: float = 0.0, seed: int = 0):
    """``n_side**dim`` points of a cubic lattice in [0, box)^dim, cell-centred.

    ``jitter`` is the standard deviation of a Gaussian displacement in units of the spacing.
    """
    g = (np.arange(n_side) + 0.5) * (box / n_side)
    grids = np.meshgrid(*([g] * dim), indexing="ij")
    pos = np.stack([x.ravel() for x in grids], axis=1)
    if jitter:
        rng = np.random.default_rng(seed)
        pos = pos + rng.normal(0.0, jitter * box / n_side, pos.shape)
    return np.mod(pos, box)


def slab(
    n: int,
    dim: int,
    *,
    rho_liquid: float = 1.45,
    rho_vapour: float = 0.1,
    rho_mean: float = 0.5,
    box: float = 1.0,
    jitter: float = 0.1,
    seed: int = 0,
):
    """About ``n`` equal-mass points of a liquid slab in its vapour (a phase-separated start).

    The slab |x - box/2| < w/2 holds a lattice at number density ``rho_liquid`` n / (rho_mean
    box^d), the rest one at ``rho_vapour``; w follows from the lever rule for ``rho_mean``.
    Each lattice is rounded to whole cells (densities within a few per cent of the targets)
    and jittered by ``jitter`` of its spacing. Returns ``pos`` [M, d] with M close to ``n``.
    """
    rng = np.random.default_rng(seed)
    mass = rho_mean * box**dim / n
    width = box * (rho_mean - rho_vapour) / (rho_liquid - rho_vapour)
    parts = []
    for rho, x0, length in (
        (rho_liquid, 0.5 * (box - width), width),
        (rho_vapour, 0.5 * (box + width), box - width),
    ):
        step = (mass / rho) ** (1.0 / dim)
        nx, ny = max(1, round(length / step)), max(1, round(box / step))
        axes = [x0 + (np.arange(nx) + 0.5) * (length / nx)]
        axes += [(np.arange(ny) + 0.5) * (box / ny)] * (dim - 1)
        grids = np.meshgrid(*axes, indexing="ij")
        pts = np.stack([g.ravel() for g in grids], axis=1)
        parts.append(pts + rng.normal(0.0, jitter * step, pts.shape))
    return np.mod(np.concatenate(parts), box)
