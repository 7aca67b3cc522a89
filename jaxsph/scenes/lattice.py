"""Regular lattices (optionally jittered): quick, deterministic initial conditions.

The liquid–vapour starts (:func:`slab`, :func:`coexisting_slab`, and the droplet scenes) jitter
their lattices with bounded noise (:func:`displace`): each coordinate moves by a uniform draw
of standard deviation ``jitter`` times the spacing, at most sqrt(3) jitter spacings. Two
neighbours then stay at least (1 - 2 sqrt(3) jitter) spacings apart along each axis however
many points there are, so the densest particle of a start does not grow with N. (Gaussian
displacements, used there before, put a few pairs of a million-particle liquid within a fifth
of a spacing: their SPH density, 30 % of which is a particle's own kernel at N_ngb = 30, then
passed 1/b.) :func:`lattice` keeps Gaussian noise: it makes disordered test systems.
"""

from __future__ import annotations

import math

import numpy as np


def displace(pts, jitter: float, spacing: float, rng):
    """``pts`` moved by independent uniform displacements of standard deviation ``jitter``
    ``spacing`` per coordinate (bounded by sqrt(3) jitter spacing; see the module note)."""
    half = math.sqrt(3.0) * jitter * spacing
    return pts + rng.uniform(-half, half, np.shape(pts))


def lattice(n_side: int, dim: int, box: float = 1.0, jitter: float = 0.0, seed: int = 0):
    """``n_side**dim`` points of a cubic lattice in [0, box)^dim, cell-centred.

    ``jitter`` is the standard deviation of a Gaussian displacement in units of the spacing
    (unbounded: for disordered test systems; the coexistence starts use :func:`displace`).
    """
    g = (np.arange(n_side) + 0.5) * (box / n_side)
    grids = np.meshgrid(*([g] * dim), indexing="ij")
    pos = np.stack([x.ravel() for x in grids], axis=1)
    if jitter:
        rng = np.random.default_rng(seed)
        pos = pos + rng.normal(0.0, jitter * box / n_side, pos.shape)
    return np.mod(pos, box)


def layer_cells(length: float, rho: float, mass: float, dim: int, box: float = 1.0):
    """(nx, ny): lattice cells along x and across for density ``rho`` of particles of
    ``mass`` in a layer ``length`` thick spanning the box (rounded to whole cells)."""
    step = (mass / rho) ** (1.0 / dim)
    return max(1, round(length / step)), max(1, round(box / step))


def layer(x0: float, length: float, nx: int, ny: int, dim: int, box: float = 1.0):
    """Cell-centred nx * ny^(d-1) points filling x0 <= x < x0 + length across the box."""
    axes = [x0 + (np.arange(nx) + 0.5) * (length / nx)]
    axes += [(np.arange(ny) + 0.5) * (box / ny)] * (dim - 1)
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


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
        pts = layer(x0, length, *layer_cells(length, rho, mass, dim, box), dim, box)
        parts.append(displace(pts, jitter, step, rng))
    return np.mod(np.concatenate(parts), box)


def coexisting_slab(
    n: int,
    dim: int,
    rho_liquid: float,
    rho_vapour: float,
    rho_mean: float,
    *,
    box: float = 1.0,
    jitter: float = 0.1,
    seed: int = 0,
):
    """A liquid slab in its vapour with the *exact* nominal phase densities (docs/equations.md §13
    set-up).

    Like :func:`slab`, a cell-centred lattice fills the slab (normal to x, centred at
    box/2) and another the vapour, each rounded to whole cells for about ``n`` equal-mass
    points at mean density ``rho_mean``. Then, instead of accepting the rounding in the
    densities, the common mass and the slab width absorb it:

        m = box^d / (N_l / rho_liquid + N_v / rho_vapour),   w = m N_l / (rho_liquid box^(d-1)),

    so the liquid lattice has m N_l / (w box^(d-1)) = ``rho_liquid`` and the vapour
    ``rho_vapour`` to rounding error; the mean density m (N_l + N_v) / box^d is ``rho_mean``
    within the cell rounding. Each point is displaced (:func:`displace`) by ``jitter`` times its
    lattice spacing.

    **Returns:** (pos [N_l + N_v, d] in [0, box), mass per particle m, slab width w, N_l).
    """
    if not 0.0 < rho_vapour < rho_mean < rho_liquid:
        raise ValueError(
            f"need 0 < rho_vapour < rho_mean < rho_liquid, got {rho_vapour}, {rho_mean}, "
            f"{rho_liquid}"
        )
    m0 = rho_mean * box**dim / n
    w0 = box * (rho_mean - rho_vapour) / (rho_liquid - rho_vapour)
    cells = []
    for rho, length in ((rho_liquid, w0), (rho_vapour, box - w0)):
        cells.append(layer_cells(length, rho, m0, dim, box))
    (nx_l, ny_l), (nx_v, ny_v) = cells
    n_l, n_v = nx_l * ny_l ** (dim - 1), nx_v * ny_v ** (dim - 1)
    mass = box**dim / (n_l / rho_liquid + n_v / rho_vapour)
    width = mass * n_l / (rho_liquid * box ** (dim - 1))
    rng = np.random.default_rng(seed)
    parts = []
    for (nx, ny), x0, length in (
        ((nx_l, ny_l), 0.5 * (box - width), width),
        ((nx_v, ny_v), 0.5 * (box + width), box - width),
    ):
        pts = layer(x0, length, nx, ny, dim, box)
        spacing = (length / nx * (box / ny) ** (dim - 1)) ** (1.0 / dim)
        parts.append(displace(pts, jitter, spacing, rng))
    pos = np.mod(np.concatenate(parts), box)
    return np.where(pos < box, pos, 0.0), float(mass), float(width), int(n_l)
