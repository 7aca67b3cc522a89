"""Neighbour search on a sorted cell grid, with a radius per particle and memory linear in N.

Every particle i searches the ball of its own radius R_i: the pairs (i, j) with r_ij < R_i.
The union of i's and j's searches is the symmetric set r_ij < max(R_i, R_j) that SPH needs
when smoothing lengths differ (a liquid's particles then list the vapour particles whose large
support reaches them, without searching that far themselves).

**Cells.** The box is cut into ``cells``^d cubic cells; particles are sorted by cell index
(row-major, the last axis fastest), so the cells z0 .. z1 of one (x, y) column are one
contiguous range of the sorted particles. Particle i with cell side c looks at the cells within
w_i = ceil(R_i / c) cells of its own: (2 w_i + 1)^(d-1) columns, each at most two contiguous
ranges (two where the column wraps around the periodic box). In each column it scans only the
cells along the last axis that its ball reaches from its own position (none where the column
lies farther than R_i across the other axes): about half the candidates of the whole
(2 w_i + 1)^d stencil in 3D, the same pairs. A liquid particle with a small R_i scans about
3^d cells, a vapour particle with R_i = 3c about 7^d nearly empty ones: the work follows each
particle's own radius. Where 2 w_i + 1 exceeds ``cells`` a column or row is scanned once, not
twice, and that axis is not trimmed.

**Chunks.** Rows (in cell order, so a chunk is a compact region) are processed ``chunk`` at a
time by ``lax.map``. A chunk's cell columns are laid out flat, row after row, in a buffer of
``col_cap`` entries, and its candidates the same way in ``cand_cap`` entries (no padding to
the fullest cell); the pairs found are packed into
``pair_cap`` entries, and the pairs (j, i) that j's own search misses (r_ij >= R_j) into
``extra_cap`` entries. The largest buffer therefore holds one chunk's candidates, not N times
3^d times the fullest cell (the dense candidate array of a fixed-cutoff cell list).

**Result.** :class:`SearchResult`: entries (row, col) grouped by row in two segments, the own
searches (``own`` entries, row order of the sorted particles) and the added reverse pairs
(sorted by row). Unused entries have row = col = N. Statistics of the build (largest chunk
counts, the widest stencil needed) size the buffers; any of them above its capacity sets
``overflow``, and the caller redoes the work with larger sizes (:func:`grown_grid`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

#: Target number of candidates per chunk: bounds the largest temporary (~60 bytes each).
CHUNK_CANDIDATES = 1 << 20
#: The same for a one-level fill (:mod:`jaxsph.neighbours.cell_fill`), whose candidates carry about
#: twice the temporaries; its sweeps cost O(candidates) per chunk, so more chunks cost little.
FILL_CANDIDATES = 1 << 18
#: Cell side over the upper-quartile search radius.
CELL_FRACTION = 0.5


def nice_size(x: float) -> int:
    """The smallest of 2^k, 1.25 2^k, 1.5 2^k and 1.75 2^k that is >= x (at most 25 % more)."""
    x = max(float(x), 1.0)
    base = 2.0 ** math.floor(math.log2(x))
    return int(next(f * base for f in (1.0, 1.25, 1.5, 1.75, 2.0) if f * base >= x))


@dataclasses.dataclass(frozen=True)
class Grid:
    """Static sizes of a cell search (changing one recompiles).

    ``cells``: cells per side; ``chunk``: rows per chunk; ``col_cap`` / ``cand_cap`` /
    ``pair_cap`` / ``extra_cap``: per-chunk capacities of the cell columns scanned, the
    candidates, the pairs found and the reverse pairs added.
    """

    box: float
    cells: int
    col_cap: int
    chunk: int
    cand_cap: int
    pair_cap: int
    extra_cap: int

    @property
    def side(self) -> float:
        return self.box / self.cells


class SearchResult(NamedTuple):
    """The own-search entries, the reverse entries (both grouped by row) and statistics."""

    own_row: jnp.ndarray
    own_col: jnp.ndarray
    rev_row: jnp.ndarray
    rev_col: jnp.ndarray
    stats: jnp.ndarray

    def overflow(self, grid: Grid):
        """Did any chunk exceed a capacity, or a particle need a wider stencil?"""
        caps = jnp.array([grid.cand_cap, grid.pair_cap, grid.extra_cap, grid.col_cap], jnp.int32)
        return jnp.any(self.stats > caps)


def minimum_image(dx, box):
    """Periodic minimum image of a separation component (rounding form, fast on CPU)."""
    return dx - box * jnp.round(dx / box)


def cell_coords(pos, grid: Grid):
    """Integer cell coordinates [N, d] of positions in [0, box)."""
    c = jnp.floor(pos / grid.side).astype(jnp.int32)
    return jnp.clip(c, 0, grid.cells - 1)


def _flat_cell(coords, cells: int):
    idx = coords[..., 0]
    for k in range(1, coords.shape[-1]):
        idx = idx * cells + coords[..., k]
    return idx


def _expand(count, cap: int):
    """For a flat buffer of ``cap`` entries holding ``count[k]`` entries of item k after each
    other: the item of every entry, its index within the item, and the total."""
    offset = jnp.cumsum(count, dtype=jnp.int32) - count
    total = offset[-1] + count[-1]
    mark = jnp.zeros((cap,), jnp.int32).at[offset].add(1, mode="drop")
    item = jnp.cumsum(mark, dtype=jnp.int32) - 1
    return item, jnp.arange(cap, dtype=jnp.int32) - offset[item], total


def _ranges(coords, frac, reach, w, real, cell_start, grid: Grid, dim: int):
    """The sorted-particle ranges a chunk's rows scan: (row, start, length) [col_cap * 2] and
    the number of cell columns. Row i enumerates side_i^(d-1) columns, side_i = min(2 w_i + 1,
    cells) (a column or row of the grid once, never twice), and scans in each the cells along
    the last axis that its ball can reach: one or two contiguous ranges (:func:`_trim`)."""
    n_c = grid.cells
    side = jnp.minimum(2 * w + 1, n_c)
    row, k, total = _expand(jnp.where(real, side ** (dim - 1), 0), grid.col_cap)
    wr, sr = w[row], side[row]
    wraps = 2 * wr + 1 > n_c  # the row's stencil covers a whole axis: no trimming there
    outer, d2 = [], jnp.zeros(row.shape, frac.dtype)
    for m in range(dim - 1):  # the column's offsets: the base-side digits of k, minus w
        o = k % sr - wr
        outer.append(jnp.mod(coords[row, m] + o, n_c))
        u = frac[row, m]
        gap = jnp.maximum(jnp.maximum(o - u, u - o - 1), 0).astype(frac.dtype)
        d2 = d2 + jnp.where(wraps, 0, gap * gap)
        k = k // sr
    base = jnp.zeros_like(row)
    for o in outer:
        base = base * n_c + o
    base = base * n_c
    lo, length = _trim(frac[row, dim - 1], reach[row], d2, wr, sr, wraps)
    z_lo = jnp.mod(coords[row, dim - 1] + lo, n_c)
    len1 = jnp.minimum(length, n_c - z_lo)
    len2 = length - len1
    s1, e1 = cell_start[base + z_lo], cell_start[base + z_lo + len1]
    s2, e2 = cell_start[base], cell_start[base + len2]
    used = jnp.arange(grid.col_cap) < total
    start = jnp.stack([s1, s2], -1).reshape(-1)
    count = jnp.where(used[:, None], jnp.stack([e1 - s1, e2 - s2], -1), 0).reshape(-1)
    return jnp.repeat(row, 2), start, count, total


def _trim(u, reach, d2, w, side, wraps):
    """The cells a column is scanned over, as (first offset from the row's cell, count).

    ``u``: the row's position within its cell along the last axis, in cell sides; ``reach``:
    its search radius in cell sides (slightly enlarged, :func:`_row_geometry`); ``d2``: the
    squared distance, in cell sides, from the row's position to the nearest point of the
    column across the other axes. The column's cells that the ball reaches are those
    within h_z = sqrt(reach^2 - d2) along the last axis: offsets floor(u - h_z) ..
    floor(u + h_z), within -w .. w; none when d2 > reach^2. A stencil that wraps the last
    axis scans its whole column once (-w, ``side`` cells), as without trimming."""
    hz = jnp.sqrt(jnp.maximum(reach * reach - d2, 0))
    lo = jnp.clip(jnp.floor(u - hz).astype(jnp.int32), -w, w)
    hi = jnp.clip(jnp.floor(u + hz).astype(jnp.int32), -w, w)
    length = jnp.where(d2 > reach * reach, 0, hi - lo + 1)
    return jnp.where(wraps, -w, lo), jnp.where(wraps, side, length)


def _row_geometry(pos, radius, coords, grid: Grid):
    """Every row's position within its cell (``frac`` [N, d], in cell sides) and its search
    radius in cell sides, enlarged by 1e-4 (relative) plus 1e-4 so that rounding never trims a
    cell holding a candidate the final test r^2 < R^2 keeps: the trimmed scan gives exactly
    the pairs of the whole stencil."""
    frac = pos / grid.side - coords.astype(pos.dtype)
    return frac, radius / grid.side * (1.0 + 1e-4) + 1e-4


def _pack_left(keep, values, cap: int, fill):
    """Entries of ``values`` (tuple of [M] arrays) where ``keep``, packed into [cap] each."""
    dest = jnp.cumsum(keep, dtype=jnp.int32) - 1
    dest = jnp.where(keep, dest, cap)
    return tuple(jnp.full((cap,), fill, v.dtype).at[dest].set(v, mode="drop") for v in values)


def _prepare(pos, radius, grid: Grid):
    """Sorted order, cell starts, per-row cell coordinates and stencil half-widths w_i."""
    n, dim = pos.shape
    coords = cell_coords(pos, grid)
    cell = _flat_cell(coords, grid.cells)
    order = jnp.argsort(cell, stable=True).astype(jnp.int32)
    n_cells = grid.cells**dim
    cell_start = jnp.searchsorted(cell[order], jnp.arange(n_cells + 1, dtype=jnp.int32))
    cell_start = cell_start.astype(jnp.int32)
    w = jnp.ceil(radius / grid.side).astype(jnp.int32)
    n_chunks = -(-n // grid.chunk)
    pad = n_chunks * grid.chunk - n
    rows = jnp.concatenate([order, jnp.full((pad,), n, jnp.int32)])  # N: a padding row
    return order, cell_start, coords, w, rows.reshape(n_chunks, grid.chunk)


def chunk_candidates(rows, pos, radius, order, cell_start, coords, w, grid: Grid):
    """One chunk's candidate pairs, flat ([cand_cap] each): the local row in the chunk,
    (i, j), r^2, the own-search hits (r < R_i), those j's own search misses (r >= R_j), and
    the chunk's counts [candidates, hits, misses, cell columns]."""
    n, dim = pos.shape
    real = rows < n
    safe = jnp.where(real, rows, 0)
    frac, reach = _row_geometry(pos[safe], radius[safe], coords[safe], grid)
    rng_row, start, count, columns = _ranges(
        coords[safe], frac, reach, w[safe], real, cell_start, grid, dim
    )
    which, k, total = _expand(count, grid.cand_cap)
    u = jnp.arange(grid.cand_cap, dtype=jnp.int32)
    local = rng_row[which]
    j = order[jnp.clip(start[which] + k, 0, n - 1)]
    i = safe[local]
    r2 = sum(minimum_image(pos[i, a] - pos[j, a], grid.box) ** 2 for a in range(dim))
    own = (u < total) & (j != i) & (r2 < radius[i] * radius[i])
    rev = own & ~(r2 < radius[j] * radius[j])
    counts = jnp.stack([total, jnp.sum(own), jnp.sum(rev), columns]).astype(jnp.int32)
    return local, i, j, r2, own, rev, counts


def _chunk(rows, pos, radius, order, cell_start, coords, w, grid: Grid, emit: bool):
    """One chunk's search: its pairs, reverse pairs and counts (see the module docstring)."""
    n = pos.shape[0]
    _, i, j, _, keep, rev, counts = chunk_candidates(
        rows, pos, radius, order, cell_start, coords, w, grid
    )
    if not emit:
        return counts
    own = _pack_left(keep, (i, j), grid.pair_cap, n)
    back = _pack_left(rev, (j, i), grid.extra_cap, n)
    return (*own, *back, counts)


def _over_chunks(pos, radius, grid: Grid, emit: bool):
    """:func:`_chunk` over every chunk of rows (``lax.map``), outputs stacked per chunk."""
    order, cell_start, coords, w, rows = _prepare(pos, radius, grid)
    fn = functools.partial(
        _chunk,
        pos=pos,
        radius=radius,
        order=order,
        cell_start=cell_start,
        coords=coords,
        w=w,
        grid=grid,
        emit=emit,
    )
    return jax.lax.map(fn, rows)


@functools.partial(jax.jit, static_argnames=("grid",))
def chunk_counts(pos, radius, grid: Grid):
    """Per-chunk [candidates, pairs, reverse pairs, cell columns] ([n_chunks, 4]), for
    sizing: nothing but counts is kept."""
    return _over_chunks(pos, radius, grid, emit=False)


def search(pos, radius, grid: Grid) -> SearchResult:
    """Every pair with r_ij < radius_i, and the reverse pairs that make the set symmetric
    (r_ij < max(radius_i, radius_j)); jit-safe (``grid`` static)."""
    own_i, own_j, rev_i, rev_j, counts = _over_chunks(pos, radius, grid, emit=True)
    rev_i, rev_j = jax.lax.sort((rev_i.reshape(-1), rev_j.reshape(-1)), num_keys=1)
    return SearchResult(own_i.reshape(-1), own_j.reshape(-1), rev_i, rev_j, jnp.max(counts, axis=0))


def plan_grid(
    pos,
    radius,
    box: float,
    multiplier: float = 1.15,
    grid: Grid | None = None,
    candidates: int = CHUNK_CANDIDATES,
):
    """A :class:`Grid` whose capacities hold the search of ``radius`` at ``pos`` (host side).

    Cells are half the upper-quartile radius wide (most particles scan 5^d cells, covering
    their ball 2 (2D) to 4 (3D) times over); chunks hold about :data:`CHUNK_CANDIDATES`
    candidates; each capacity is ``multiplier`` times the largest chunk's count (measured),
    rounded up to one of 4 sizes per octave so that re-planned grids reuse compiled
    functions.
    ``grid``: a previous grid whose cells and capacities are kept where larger;
    ``candidates``: the target per chunk (:data:`FILL_CANDIDATES` for a one-level fill).
    """
    pos, radius = jnp.asarray(pos), jnp.asarray(radius)
    n, dim = pos.shape
    r = np.asarray(radius, np.float64)
    if grid is None:
        cells = max(1, math.floor(box / (CELL_FRACTION * float(np.quantile(r, 0.75)))))
        side = box / cells
        # the typical row scans 5^d cells of the mean number density
        per_row = max(5.0**dim * side**dim * n / box**dim, 1.0)
        chunk = int(min(n, max(64, candidates // per_row)))
        grid = Grid(float(box), cells, nice_size(5 ** (dim - 1) * chunk), chunk, 1, 1, 1)

    def cap(measured, old):
        return max(old, nice_size(measured * multiplier + 64))

    # each count is exact once the buffers before it hold their items: columns, then the
    # candidates in them, then the pairs among those (one pass each, compiled per size)
    top = np.asarray(chunk_counts(pos, radius, grid)).max(axis=0)
    grid = dataclasses.replace(grid, col_cap=cap(top[3], grid.col_cap))
    top = np.asarray(chunk_counts(pos, radius, grid)).max(axis=0)
    if top[0] > 1.5 * candidates and grid.chunk > 64:  # chunks too large: cut, recount
        chunk = max(64, int(grid.chunk * candidates / top[0]))
        grid = dataclasses.replace(grid, chunk=chunk, col_cap=1, cand_cap=1)
        top = np.asarray(chunk_counts(pos, radius, grid)).max(axis=0)
        grid = dataclasses.replace(grid, col_cap=cap(top[3], 1))
        top = np.asarray(chunk_counts(pos, radius, grid)).max(axis=0)
    grid = dataclasses.replace(grid, cand_cap=cap(top[0], grid.cand_cap))
    top = np.asarray(chunk_counts(pos, radius, grid)).max(axis=0)
    return dataclasses.replace(
        grid, pair_cap=cap(top[1], grid.pair_cap), extra_cap=cap(top[2], grid.extra_cap)
    )


def grown_grid(grid: Grid, stats, multiplier: float = 1.3) -> Grid:
    """A grid whose capacities exceed the recorded ``stats`` (host side, after an overflow)."""
    stats = [int(x) for x in np.asarray(stats)]

    def cap(measured, old):
        return old if measured <= old else nice_size(measured * multiplier + 64)

    return dataclasses.replace(
        grid,
        cand_cap=cap(stats[0], grid.cand_cap),
        pair_cap=cap(stats[1], grid.pair_cap),
        extra_cap=cap(stats[2], grid.extra_cap),
        col_cap=cap(stats[3], grid.col_cap),
    )


def search_bytes(grid: Grid, n: int, dim: int, itemsize: int) -> int:
    """Peak bytes of one :func:`search` (XLA's temporary and output buffers): one chunk's
    candidate and column buffers, the chunks' packed pairs and the sort by cell. The
    coefficients are a fit to XLA's buffer assignment on the CPU (jax 0.10; 2D and 3D, 2e3 to
    3e4 particles, float32 and float64: within 10 %)."""
    n_chunks = -(-n // grid.chunk)
    candidates = grid.cand_cap * (36 - itemsize)
    columns = grid.col_cap * 5 * itemsize
    outputs = n_chunks * (grid.pair_cap + grid.extra_cap) * 16
    return int(candidates + columns + outputs + 8 * n)


__all__ = [
    "CHUNK_CANDIDATES",
    "FILL_CANDIDATES",
    "Grid",
    "SearchResult",
    "cell_coords",
    "chunk_counts",
    "grown_grid",
    "minimum_image",
    "plan_grid",
    "search",
    "search_bytes",
]
