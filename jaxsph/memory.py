"""Memory guard: refuse, in one line, a run whose neighbour search cannot fit in memory.

The memory of a run is dominated by the jax-md dense neighbour search
(:func:`jax_md.partition.neighbor_list`, format Dense). Every rebuild compares each particle
with a candidate row of M entries: the 3^d cells around its own, each padded to the cell
capacity C (the fullest cell's occupancy times ``capacity_multiplier``, plus
``extra_capacity``), so M = 3^d C; without a cell list (all pairs) M = N. Cells have side
L / floor(L / (r_list + skin)) (jax-md's ``cutoff = r_cutoff + dr_threshold``); the search
is over all pairs when the cutoff is not below L/3 or :func:`~jaxsph.neighbours.use_cell_list`
says so. In a liquid and its vapour the vapour's large h sets r_list, the liquid's cells are
full, and M reaches thousands.

Inside the compiled rebuild (``NeighbourBuilder.rebuild``) the [N, M] candidate arrays
(gathered neighbour positions, squared distances, candidate indices, masks and the cumsum of
the compaction) take, per entry, (d + 2) f + 13 bytes with a cell list and (d + 2) f + 9
without, for floats of f bytes; an all-pairs search in float32 under x64 adds 8 (its int64
candidate indices). These are fits to XLA's buffer assignment on the CPU (jax 0.10, jax-md
0.2.29). With the list [N, K] added, the estimate is 1.01 to 1.14 times XLA's temp + output
of the compiled update under x64 (2D and 3D, cells and all pairs, float32 and float64), and up
to 1.27 times in float32 without x64. The eager ``allocate`` needs less (12 bytes per entry),
so the compiled rebuild of every chunk sets the peak; the rest of a step adds about 20 %
(2D collision, N = 1e4: 0.94 GB above the start-up RSS for an estimate of 0.76 GB).
:func:`search_estimate` counts M from the actual cell occupancy (a host histogram, cheap even
for N = 1e6).
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import jax
import numpy as np

from .config import ConfigError
from .density import nominal_h
from .neighbours import NeighbourSpec, use_cell_list

#: Bytes per [N, M] candidate entry besides (d + 2) floats (see the module docstring).
_CELL_INDEX_BYTES = 13
_PAIRS_INDEX_BYTES = 9
#: Bytes per entry of the jax-md list [N, K]: the old list (argument) and the new one.
_LIST_BYTES = 8

_GB = 1e9


class SearchEstimate(NamedTuple):
    """Peak memory of one jax-md neighbour rebuild (see the module docstring).

    ``bytes``: the estimate; ``n``: particles; ``candidates``: M per particle; ``neighbours``:
    the estimated jax-md list width K; ``cell_side``: None for the all-pairs search;
    ``cell_max``: the fullest cell's occupancy (0 for all pairs); ``itemsize``: bytes of the
    run's floats.
    """

    bytes: int
    n: int
    candidates: int
    neighbours: int
    cell_side: float | None
    cell_max: int
    itemsize: int = 8


def _cells(box: float, cutoff: float) -> tuple[int, float]:
    """jax-md's cells per side and cell side for a cutoff (its float32 box arithmetic)."""
    box32 = np.float32(box)
    per_side = int(np.floor(box32 / np.float32(cutoff)))
    return per_side, float(box32 / np.float32(max(per_side, 1)))


def _cell_counts(pos: np.ndarray, per_side: int, side: float, weights=None) -> np.ndarray:
    """Particles (or their ``weights``) in every cell of a periodic grid of ``per_side``^d
    cells of side ``side``, shaped [per_side] * d."""
    shape = (per_side,) * pos.shape[1]
    ids = np.floor(pos / side).astype(np.int64) % per_side
    flat = np.ravel_multi_index(tuple(ids.T), shape)
    return np.bincount(flat, weights, per_side ** len(shape)).reshape(shape)


def search_estimate(pos, spec: NeighbourSpec, dim: int, dtype) -> SearchEstimate:
    """Peak bytes of a jax-md neighbour rebuild for ``pos`` (host array [N, d]) with the
    cutoff and capacities of ``spec``, in a float ``dtype`` run.

    The list width K is estimated from the fullest cell: its number density times the volume
    of the cutoff ball, times ``capacity_multiplier``, plus ``extra_capacity``.
    """
    pos = np.asarray(pos, np.float64)
    n = pos.shape[0]
    f = np.dtype(dtype).itemsize
    index = jax.dtypes.canonicalize_dtype(np.int64).itemsize  # jnp.arange: 8 under x64
    cutoff = spec.r_list + spec.skin
    per_side, side = _cells(spec.box, cutoff)
    cell_list = use_cell_list(spec, n, dim) and cutoff < np.float32(spec.box) / 3.0
    ball = math.pi ** (dim / 2) / math.gamma(dim / 2 + 1) * cutoff**dim
    k, cell_max, cell_bytes, counts = float(n), 0, 0, None
    if per_side >= 3:
        counts = _cell_counts(pos, per_side, side)
        k = counts.max() / side**dim * ball  # the fullest cell's density in the cutoff ball
    k = min(int(k * spec.capacity_multiplier + spec.extra_capacity), n - 1)
    if cell_list:
        # jax-md sizes the cells' capacity on the grid of cells of side `side` recomputed in
        # float32, which can have one cell per side fewer (L / fl(L / 7) < 7)
        grid = _cells(spec.box, side)
        if counts is None or grid[0] != per_side:
            counts = _cell_counts(pos, *grid)
        cell_max = int(counts.max())
        capacity = int(cell_max * spec.capacity_multiplier) + spec.extra_capacity
        m = 3**dim * capacity
        per_entry = (dim + 2) * f + _CELL_INDEX_BYTES
        cell_bytes = per_side**dim * capacity * (dim * f + 4)  # cell positions and ids
    else:
        m, side = n, None
        per_entry = (dim + 2) * f + _PAIRS_INDEX_BYTES + 2 * max(0, index - f)
    k = min(k, m)
    total = n * m * per_entry + n * k * _LIST_BYTES + cell_bytes + 2 * n * dim * f
    return SearchEstimate(int(total), n, m, k, side, cell_max, f)


def largest_h(pos, mass, box: float, n_ngb: float, dim: int) -> float:
    """An estimate of the largest converged h from the host positions, so that a run can be
    refused before the h solve allocates lists that a vapour's large h makes too big.

    The fixed-kernel-mass h at the lowest density of the 3^d blocks of cells around the
    occupied cells; cells start at the nominal h and grow by 1.5 until every such block holds
    at least ``n_ngb`` particles (the noise of an SPH density). Blocks wider than a vapour
    region mix in liquid and make it low (a weaker check). Measured against the solved max h:
    +5 % and +1 % on 2D slabs in vapour (N = 1000, 4000), -23 % on uniform random points.
    """
    pos = np.asarray(pos, np.float64)
    mass = np.broadcast_to(np.asarray(mass, np.float64), pos.shape[:1])
    mean = float(mass.mean())
    h0 = float(nominal_h(mass.sum() / box**dim, mean, n_ngb, dim))
    side = h0
    while (per_side := int(box / side)) >= 3:
        cell = box / per_side
        count, weight = (_cell_counts(pos, per_side, cell, w) for w in (None, mass))
        block_count, block_mass = count, weight
        for axis in range(dim):  # sums over the 3^d cells around each (periodic)
            block_count = (
                block_count + np.roll(block_count, 1, axis) + np.roll(block_count, -1, axis)
            )
            block_mass = block_mass + np.roll(block_mass, 1, axis) + np.roll(block_mass, -1, axis)
        if block_count[count > 0].min() >= n_ngb:
            rho = block_mass[count > 0].min() / (3.0 * cell) ** dim
            return float(nominal_h(rho, mean, n_ngb, dim))
        side *= 1.5
    return h0


def available_bytes() -> int:
    """Memory available to a new allocation: MemAvailable of /proc/meminfo (Linux), else the
    free physical pages (``os.sysconf``)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def _gb(x: float) -> str:
    return f"{x / _GB:.3g} GB"


def check_search(estimate: SearchEstimate, limit_gb: float | None = None) -> SearchEstimate:
    """Raise a one-line :class:`~jaxsph.config.ConfigError` when ``estimate`` exceeds
    ``limit_gb`` (None: :func:`available_bytes`); return ``estimate`` otherwise."""
    limit = available_bytes() if limit_gb is None else limit_gb * _GB
    if estimate.bytes <= limit:
        return estimate
    if estimate.cell_side is None:
        how = f"all-pairs search, {estimate.candidates} candidates per particle"
    else:
        how = (
            f"cells of side {estimate.cell_side:.3g}, up to {estimate.cell_max} particles per cell"
        )
    have = "available" if limit_gb is None else "allowed by memory_limit_gb"
    float32 = ", float32" if estimate.itemsize > 4 else ""
    raise ConfigError(
        f"N = {estimate.n} needs about {_gb(estimate.bytes)} for the neighbour search ({how}), "
        f"{_gb(limit)} {have}: use fewer particles, a smaller n_ngb{float32} "
        "or set memory_limit_gb"
    )


def guard_search(cfg, pos, spec: NeighbourSpec) -> SearchEstimate:
    """:func:`check_search` of the jax-md rebuild for ``pos`` and ``spec`` against
    ``cfg.memory_limit_gb``; call before every fresh jax-md allocation."""
    estimate = search_estimate(pos, spec, cfg.dim, pos.dtype)
    return check_search(estimate, cfg.memory_limit_gb)


__all__ = [
    "SearchEstimate",
    "available_bytes",
    "check_search",
    "guard_search",
    "largest_h",
    "search_estimate",
]
