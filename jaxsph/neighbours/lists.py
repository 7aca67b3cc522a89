"""Neighbour pairs for variable smoothing lengths: a cell search with a radius per particle.

**Two levels.** A standing list ("big", :class:`~jaxsph.neighbours.cell_search.SearchResult`) holds
the pairs with r < max(R_i, R_j) at the positions x0 of its build, R_i = (1 + margin)^2 reach h_i
+ skin (``reach`` = λ with the cohesion option, whose pass needs support λ h; ``skin`` =
``NeighbourSpec.skin``). It is found by :func:`jaxsph.neighbours.cell_search.search`: particles
sorted by cell, each scanning the cells within its own radius, chunk by chunk, so memory is linear
in N and each particle's work follows its own h (a liquid particle never scans as far as the
vapour's support). The compact list of row blocks holds only the pairs that can interact,
r < reach max(h_i, h_j)(1 + margin) + s_c, with the compact skin s_c = ``compact_skin``
(<= ``skin``). Each step takes one of three outcomes (:meth:`NeighbourBuilder.update`), with
d_1 >= d_2 the two largest displacements of any particles (minimum image):

- *keep*: d_1 + d_2 <= s_c since the last compaction (positions x1, smoothing lengths h_ref)
  and no h grew by more than margin/2. A pair missing from the compact list had
  r(x1) >= max h_ref (1 + margin) + s_c, so now r > max h_ref (1 + margin) >= max(h_i, h_j)
  (the h solve caps h at h_ref (1 + margin) and flags a hit): it cannot interact.
- *re-compact* from the big list when the compact list is due and the big list still holds
  every pair the compaction keeps: every h <= (1 + margin) h0 (h0: h at the big build) and,
  with d_1 + d_2 measured since x0, d_1 + d_2 + s_c <= skin (less 1e-5 R for the rounding of
  r^2). A kept pair then had r(x0) <= r + d_1 + d_2 < reach (1 + margin) max(h_i, h_j) + s_c
  + d_1 + d_2 <= max(R_i, R_j).
- *rebuild* both lists otherwise (a cell search costs a few steps' work).

Without a compact skin (``compact_skin = None``) the list is one level: the search radius is
R_i = (1 + margin) reach h_i + skin, no big list is kept, the search fills the row blocks
itself without any flat list of pairs (:mod:`jaxsph.neighbours.cell_fill`: the least memory), and
every due compaction is a rebuild, due when any particle moved more than skin/2 or any h grew by
more than margin/2. Guarantees, checked at run time:

- overflow of any list or search buffer
  (:meth:`jaxsph.neighbours.cell_search.SearchResult.overflow`) and an h cap hit are flagged in
  :class:`Neighbours` so the driver redoes the chunk with larger sizes: no pair within max(h_i, h_j)
  is ever dropped silently.

**Row blocks.** Neighbour counts can differ by a factor of 30 between a liquid and its vapour,
so the compact list is split into a few blocks of rows of different widths: a pass costs
sum_b N_b K_b instead of N K_max. The sizes (N_b, K_b) are static (:class:`NeighbourSpec`);
at every compaction the particles are sorted by their count and the N_1 with the fewest
neighbours fill block 1, the next N_2 block 2, and so on. A block whose largest count exceeds
its width sets ``overflow``. Pair passes work on one block at a time (row-side values
``x[rows]``); :func:`map_blocks` puts their per-row results back in particle order. With one
block the rows are all particles in order (``rows = None``) and nothing is sorted.

**Planning** (:func:`plan_blocks`, host side) from the sorted counts c: a block whose rows have
at most t neighbours is ``block_width(t)`` = ceil(multiplier t) + 4 wide, and every block
boundary at count t leaves ceil(multiplier #{c > t}) + 4 rows to the wider blocks above it.
The row headroom matters because assignment is by rank: if more particles than planned grow
past a boundary, the surplus lands in the narrower block and overflows its width. Among the
boundaries that minimise sum_b N_b K_b, a further block is taken only when it saves at least
10 % of the slots (each block costs extra gathers and launches).

**Short list of the cohesion option.** With ``reach`` = λ > 1 every compaction packs two
lists from the same big-list entries: ``pairs`` reaching λ max(h_i, h_j)(1 + margin) + s_c
(the long-range cohesion pass, :mod:`jaxsph.physics.cohesion`) and ``short`` reaching
max(h_i, h_j)(1 + margin) + s_c (the h solve and the hydro pass, :attr:`Neighbours.hydro`),
with its own row blocks (``short_k_max``, ``short_blocks``) and counts. The keep / re-compact /
rebuild rules above hold for both with the same d_1 + d_2, so the hydro passes sum over the
pairs of the paper's model, not λ^d times as many.

Padding entries point to the particle itself; ``Block.mask`` (the entries that do not) is
computed, not stored.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.core.batching import member_cond
from jaxsph.neighbours.block_plan import MIN_BLOCK_GAIN, block_width, blocks_from_edges, plan_blocks
from jaxsph.neighbours.cell_fill import Layout, fill_lists, fill_overflow
from jaxsph.neighbours.cell_search import Grid, SearchResult, minimum_image, search
from jaxsph.neighbours.pairs import PairList


@dataclasses.dataclass(frozen=True)
class NeighbourSpec:
    """Static sizes of the neighbour machinery (changing one recompiles).

    ``blocks``: (rows, width) of the narrow row blocks, narrowest first; the remaining rows
    (the particles with the most neighbours) form the last block, ``k_max`` wide. Empty: one
    block of all particles. ``reach``: the list holds pairs within ``reach`` max(h_i, h_j)
    (1 + margin) + compact skin (1; λ = ``Config.cohesion_range`` for the cohesion pass, whose
    support is λ h; with λ > 1 a second, short list of reach 1 serves the hydro passes, its
    blocks ``short_blocks`` and widest width ``short_k_max``). ``skin``: the big list's skin;
    ``compact_skin``: the compact list's (<= ``skin``; None: ``skin``, one level, every
    compaction a rebuild; see the module docstring). ``grid``: the cell search's sizes
    (:class:`~jaxsph.neighbours.cell_search.Grid`; None until planned from the particles,
    :func:`jaxsph.engine.sizing.initial_density`). ``row_quantum``: every block's row
    count is a multiple of it (the narrow blocks give their remainder rows to the next, wider
    block, which always holds them), so that a run sharded over that many devices splits
    every block evenly (:func:`jaxsph.engine.simulation.shard`); 1: no rounding.
    """

    box: float
    skin: float
    margin: float
    k_max: int
    blocks: tuple[tuple[int, int], ...] = ()
    reach: float = 1.0
    compact_skin: float | None = None
    short_k_max: int = 8
    short_blocks: tuple[tuple[int, int], ...] = ()
    grid: Grid | None = None
    row_quantum: int = 1

    def __post_init__(self):  # JSON gives lists; a static jit argument must be hashable
        for name in ("blocks", "short_blocks"):
            blocks = tuple((int(r), int(k)) for r, k in getattr(self, name))
            object.__setattr__(self, name, blocks)
        if isinstance(self.grid, dict):
            object.__setattr__(self, "grid", Grid(**self.grid))
        if self.compact_skin is not None and not 0 < self.compact_skin <= self.skin:
            raise ValueError(f"compact_skin {self.compact_skin} not in (0, skin = {self.skin}]")

    @property
    def two_level(self) -> bool:
        """Are compactions from the standing big list allowed (``compact_skin`` set)?"""
        return self.compact_skin is not None

    @property
    def split(self) -> bool:
        """Is there a separate short list for the hydro passes (``reach`` > 1)?"""
        return self.reach != 1.0

    @property
    def pair_skin(self) -> float:
        """The compact list's skin (``compact_skin``, or ``skin`` with one level)."""
        return self.skin if self.compact_skin is None else self.compact_skin

    @property
    def search_scale(self) -> float:
        """R_i = search_scale h_i + skin: the radius of every particle's own search."""
        scale = (1.0 + self.margin) * self.reach
        return scale * (1.0 + self.margin) if self.two_level else scale

    def radius(self, h):
        """The search radius R_i of smoothing lengths ``h`` (module docstring)."""
        return self.search_scale * h + self.skin

    def keep_radii(self, h) -> tuple:
        """A one-level fill's keep radius of each list after the first (whose keep radius is
        :meth:`radius`): the short list's (1 + margin) h + skin of a :attr:`split` spec."""
        return ((1.0 + self.margin) * h + self.pair_skin,) if self.split else ()

    def layouts(self, n: int) -> tuple:
        """The row-block layout of every list (the long one, then the short one if split)."""
        return (self.layout(n), self.short_layout(n)) if self.split else (self.layout(n),)

    #: The fields :meth:`grown` may change.
    GROWABLE = ("k_max", "margin", "blocks", "short_k_max", "short_blocks", "grid")

    def grown(self, **changes) -> NeighbourSpec:
        """A larger spec after an overflow: the :data:`GROWABLE` fields given (None keeps a
        field's value)."""
        unknown = set(changes) - set(self.GROWABLE)
        if unknown:
            raise TypeError(f"grown() cannot change {sorted(unknown)}")
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def layout(self, n: int) -> tuple[tuple[int, int], ...]:
        """(rows, width) of every block for ``n`` particles, the widest last."""
        return _layout(n, self.blocks, self.k_max, self.row_quantum)

    def short_layout(self, n: int) -> tuple[tuple[int, int], ...]:
        """The short list's (rows, width) per block (:attr:`split` specs only)."""
        return _layout(n, self.short_blocks, self.short_k_max, self.row_quantum)

    def slots(self, n: int) -> int:
        """Listed pair slots sum_b N_b K_b (the cost of one pass)."""
        return sum(r * k for r, k in self.layout(n))

    def widened(self, factor: float, n: int) -> NeighbourSpec:
        """Every block ``factor`` wider, and ``factor`` more rows above each block boundary
        (both lists of a :attr:`split` spec)."""
        k_max, blocks = _widened(self.layout(n), factor, n)
        if not self.split:
            return self.grown(k_max=k_max, blocks=blocks)
        short_k, short_blocks = _widened(self.short_layout(n), factor, n)
        return self.grown(
            k_max=k_max, blocks=blocks, short_k_max=short_k, short_blocks=short_blocks
        )


def _layout(n: int, blocks, k_max: int, quantum: int = 1) -> tuple[tuple[int, int], ...]:
    if quantum > 1:  # whole multiples of the quantum; the remainders move up a block
        edges = np.cumsum([r for r, _ in blocks])
        edges = (edges // quantum) * quantum
        rows = np.diff(np.concatenate([[0], edges]))
        blocks = tuple((int(r), k) for r, (_, k) in zip(rows, blocks, strict=True) if r > 0)
    rest = n - sum(r for r, _ in blocks)
    if rest < 1 or any(r < 1 or k < 1 for r, k in blocks):
        raise ValueError(f"row blocks {blocks} do not fit {n} particles")
    return (*blocks, (rest, k_max))


def _widened(layout, factor: float, n: int):
    above = np.cumsum([r for r, _ in layout][::-1])[::-1]  # rows from each block up
    edges = [n] + [min(n, math.ceil(factor * int(a))) for a in above[1:]]
    return blocks_from_edges(edges, [math.ceil(factor * k) for _, k in layout])


class Neighbours(NamedTuple):
    """Compact neighbour list and its bookkeeping (a pytree).

    - ``pairs``: the :class:`PairList`; ``h_ref`` [N]: h at the last compaction; ``ref_pos``
      [N, d]: positions then.
    - ``big``: the standing cell-search list (None with one level); ``big_pos`` [N, d] and
      ``h_big`` [N]: positions and h at its build.
    - ``n_rebuilds`` (cell searches after the allocation), ``n_compactions`` (compactions
      from a standing big list, not counting those of the rebuilds), ``max_count``:
      statistics; ``overflow`` / ``cutoff_short`` (an h that reached its cap): problems that
      make the driver redo a chunk.
    - ``counts`` [N]: the sorted per-particle neighbour counts, each rank's maximum over the
      compactions since allocation (``counts[-1] == max_count``); blocks are planned from it.
    - ``search`` [4]: the largest search counts since allocation (candidates, pairs and
      reverse pairs of a chunk, stencil half-width), from which the grid is re-sized.
    - ``short`` / ``short_counts``: the short list of a :attr:`NeighbourSpec.split` spec and
      its counts (None otherwise); :attr:`hydro` is the list the h solve and hydro pass use.
    """

    pairs: PairList
    h_ref: jnp.ndarray
    ref_pos: jnp.ndarray
    big: SearchResult | None
    big_pos: jnp.ndarray | None
    h_big: jnp.ndarray | None
    n_rebuilds: jnp.ndarray
    n_compactions: jnp.ndarray
    max_count: jnp.ndarray
    overflow: jnp.ndarray
    cutoff_short: jnp.ndarray
    counts: jnp.ndarray
    search: jnp.ndarray
    short: PairList | None = None
    short_counts: jnp.ndarray | None = None

    @property
    def hydro(self) -> PairList:
        """The pairs within max(h_i, h_j) (1 + margin) + compact skin: ``short`` with the
        cohesion option, else ``pairs``."""
        return self.pairs if self.short is None else self.short


class Packed(NamedTuple):
    """A compaction's lists, sorted counts and block overflows (short ones: None unless split)."""

    pairs: PairList
    ranked: jnp.ndarray
    over: jnp.ndarray
    short: PairList | None = None
    short_ranked: jnp.ndarray | None = None
    short_over: jnp.ndarray | None = None


def _slots(row, keep, n: int):
    """Rank of every kept entry among the kept entries of its row (entries grouped by row:
    each row's entries one contiguous run), and the kept count of every row ([n + 1], the
    last for the unused row n)."""
    keep = keep.astype(jnp.int32)
    before = jax.lax.associative_scan(jnp.add, keep) - keep
    at = jnp.arange(row.shape[0], dtype=jnp.int32)
    head = jnp.concatenate([jnp.ones((1,), bool), row[1:] != row[:-1]])
    first = jax.lax.associative_scan(jnp.maximum, jnp.where(head, at, 0))  # its run starts
    return before - before[first], jax.ops.segment_sum(keep, row, num_segments=n + 1)


def _segments(big: SearchResult, keep_own, keep_rev, n: int):
    """(row, col, slot, keep) of both segments of ``big`` and the kept count of every row."""
    slot_own, count_own = _slots(big.own_row, keep_own, n)
    slot_rev, count_rev = _slots(big.rev_row, keep_rev, n)
    slot_rev = slot_rev + count_own[big.rev_row]
    segments = (
        (big.own_row, big.own_col, slot_own, keep_own),
        (big.rev_row, big.rev_col, slot_rev, keep_rev),
    )
    return segments, (count_own + count_rev)[:n]


def _pack_blocks(segments, count, layout, n: int):
    """(PairList, sorted counts, overflow of a block) of the kept entries of ``segments``:
    rows ranked by count (:class:`~jaxsph.neighbours.cell_fill.Layout`), every kept entry
    written at its row's base plus its slot in one flat buffer of all the blocks' slots (one
    scatter per segment), the blocks cut from it."""
    place = Layout(count, layout)
    bufs = place.empty()
    for row, col, slot, keep in segments:
        ok = keep & (slot < place.width[row])  # row n (unused entries) has width 0
        bufs = place.write(bufs, jnp.where(ok, place.base[row] + slot, place.total), col)
    pairs, over = place.blocks(bufs)
    return pairs, place.ranked, over


def _within(big: SearchResult, pos, h, scale, skin, box):
    """Which entries of each segment of ``big`` lie within scale max(h_i, h_j) + skin."""
    n = pos.shape[0]
    keep = []
    for row, col in ((big.own_row, big.own_col), (big.rev_row, big.rev_col)):
        valid = row < n
        i, j = jnp.where(valid, row, 0), jnp.where(valid, col, 0)
        r2 = sum(minimum_image(pos[i, k] - pos[j, k], box) ** 2 for k in range(pos.shape[1]))
        reach = scale * jnp.maximum(h[i], h[j]) + skin
        keep.append(valid & (r2 < reach * reach))
    return keep


def _compact(big: SearchResult, pos, h, spec: NeighbourSpec) -> Packed:
    """Keep pairs with r < reach max(h_i, h_j)(1 + margin) + compact skin, packed into row
    blocks (and, for a split spec, those with r < max(h_i, h_j)(1 + margin) + compact skin
    into the short list's blocks)."""
    n = pos.shape[0]
    scale = (1.0 + spec.margin) * spec.reach
    keep = _within(big, pos, h, scale, spec.pair_skin, spec.box)
    segments, count = _segments(big, *keep, n)
    long = _pack_blocks(segments, count, spec.layout(n), n)
    if not spec.split:
        return Packed(*long)
    keep = _within(big, pos, h, 1.0 + spec.margin, spec.pair_skin, spec.box)
    segments, count = _segments(big, *keep, n)
    return Packed(*long, *_pack_blocks(segments, count, spec.short_layout(n), n))


@functools.partial(jax.jit, static_argnames="spec")
def row_counts(big: SearchResult, pos, h, spec: NeighbourSpec):
    """The sorted per-particle counts the compact lists of ``spec`` would hold (the long
    list's, and the short list's or None), for planning their row blocks (host side)."""
    n = pos.shape[0]
    scale = (1.0 + spec.margin) * spec.reach
    long = jnp.sort(_segments(big, *_within(big, pos, h, scale, spec.pair_skin, spec.box), n)[1])
    if not spec.split:
        return long, None
    keep = _within(big, pos, h, 1.0 + spec.margin, spec.pair_skin, spec.box)
    return long, jnp.sort(_segments(big, *keep, n)[1])


class NeighbourBuilder:
    """Builds, re-compacts and updates the lists of one :class:`NeighbourSpec` (with a grid)."""

    def __init__(self, spec: NeighbourSpec, n: int, dim: int):
        spec.layout(n)  # the blocks fit n particles
        if spec.grid is None:
            raise ValueError("the spec has no cell grid yet: plan it with jaxsph.engine.sizing")
        self.spec, self.n, self.dim = spec, n, dim
        self._allocate = jax.jit(self._build)

    def allocate(self, pos, h) -> Neighbours:
        """A fresh list at ``pos`` (host side; compiled once per spec)."""
        return self._allocate(pos, h)

    def compact(self, big: SearchResult, pos, h) -> Neighbours:
        """A fresh record whose compact lists are packed from an existing big list ``big``
        (host side; ``big`` must hold the pairs, e.g. built at ``pos`` with this spec)."""
        packed = jax.jit(_compact, static_argnames="spec")(big, pos, h, self.spec)
        grid_over = big.overflow(self.spec.grid)
        return self._packed(big, pos, h, pos, h, packed, big.stats, grid_over, None, 0, 0)

    def _build(self, pos, h, prev=None, n_rebuilds=0, n_compactions=0) -> Neighbours:
        spec = self.spec
        if not spec.two_level:  # one level: the lists are filled by the search itself
            lists, stats = fill_lists(
                pos, spec.radius(h), spec.keep_radii(h), spec.grid, spec.layouts(pos.shape[0])
            )
            packed = Packed(*(x for lst in lists for x in lst))
            over = fill_overflow(stats, spec.grid)
            return self._packed(
                None, None, None, pos, h, packed, stats, over, prev, n_rebuilds, n_compactions
            )
        big = search(pos, spec.radius(h), spec.grid)
        packed = _compact(big, pos, h, spec)
        over = big.overflow(spec.grid)
        return self._packed(
            big, pos, h, pos, h, packed, big.stats, over, prev, n_rebuilds, n_compactions
        )

    def rebuild(self, nbrs: Neighbours, pos, h) -> Neighbours:
        """Rebuild both lists at ``pos`` (jit-safe); statistics and trouble flags accumulate."""
        return self._build(pos, h, nbrs, nbrs.n_rebuilds + 1, nbrs.n_compactions)

    def recompact(self, nbrs: Neighbours, pos, h) -> Neighbours:
        """Re-compact at ``pos`` from the standing big list (jit-safe; valid only where
        :meth:`due` says the big list still holds every pair kept)."""
        packed = _compact(nbrs.big, pos, h, self.spec)
        return self._packed(
            nbrs.big,
            nbrs.big_pos,
            nbrs.h_big,
            pos,
            h,
            packed,
            nbrs.big.stats,
            nbrs.big.overflow(self.spec.grid),
            nbrs,
            nbrs.n_rebuilds,
            nbrs.n_compactions + 1,
        )

    def _packed(
        self,
        big,
        big_pos,
        h_big,
        pos,
        h,
        packed: Packed,
        stats,
        grid_over,
        prev,
        n_rebuilds,
        n_compactions,
    ) -> Neighbours:
        """The :class:`Neighbours` record of a compacted list, merged with the statistics and
        trouble flags of ``prev`` (None: a fresh list). ``stats``: the search's chunk counts;
        ``grid_over``: did they exceed its buffers?"""
        over = packed.over if packed.short is None else packed.over | packed.short_over
        counts, short_counts = packed.ranked, packed.short_ranked
        max_count = packed.ranked[-1]
        overflow = over | grid_over
        short = jnp.zeros((), bool)
        if prev is not None:
            counts = jnp.maximum(prev.counts, counts)
            if short_counts is not None:
                short_counts = jnp.maximum(prev.short_counts, short_counts)
            max_count = jnp.maximum(prev.max_count, max_count)
            stats = jnp.maximum(prev.search, stats)
            overflow = overflow | prev.overflow
            short = prev.cutoff_short
        keep_big = self.spec.two_level
        return Neighbours(
            pairs=packed.pairs,
            h_ref=h,
            ref_pos=pos,
            big=big if keep_big else None,
            big_pos=big_pos if keep_big else None,
            h_big=h_big if keep_big else None,
            n_rebuilds=jnp.asarray(n_rebuilds, jnp.int32),
            n_compactions=jnp.asarray(n_compactions, jnp.int32),
            max_count=max_count,
            overflow=overflow,
            cutoff_short=short,
            counts=counts,
            search=stats,
            short=packed.short,
            short_counts=short_counts,
        )

    def due(self, nbrs: Neighbours, pos, h):
        """(compact, rebuild): scalar bools, whether this step re-compacts from the standing
        big list or rebuilds both lists (never both; see the module docstring).

        ``h`` is the predicted smoothing length of this step."""
        spec = self.spec
        grew = jnp.any(h > nbrs.h_ref * (1.0 + 0.5 * spec.margin))
        if not spec.two_level:  # one level: every due compaction is a rebuild
            d = minimum_image(pos - nbrs.ref_pos, spec.box)
            moved = jnp.max(jnp.sum(d * d, axis=1)) > (0.5 * spec.skin) ** 2
            return jnp.zeros((), bool), moved | grew
        pos, h = jax.lax.stop_gradient(pos), jax.lax.stop_gradient(h)
        due = grew | (_travel(pos, nbrs.ref_pos, spec.box) > spec.compact_skin)
        rounding = 1e-5 * jnp.max(spec.radius(nbrs.h_big))
        holds = jnp.all(h <= nbrs.h_big * (1.0 + spec.margin)) & (
            _travel(pos, nbrs.big_pos, spec.box) + spec.compact_skin + rounding <= spec.skin
        )
        return due & holds, due & ~holds

    def update(self, nbrs: Neighbours, pos, h, *, batched: bool = False) -> Neighbours:
        """Keep, re-compact or rebuild, as :meth:`due` says (jit-safe).

        ``h`` is the predicted smoothing length of this step; ``batched``: the step runs under
        an ensemble ``vmap`` (rebuild or re-compact only when a member needs it, see
        :mod:`jaxsph.core.batching`)."""
        compact, rebuild = self.due(nbrs, pos, h)
        full = jax.jit(self.rebuild)  # named in the jaxpr: "rebuild"
        cond = member_cond if batched else jax.lax.cond
        if not self.spec.two_level:
            return cond(rebuild, lambda: full(nbrs, pos, h), lambda: nbrs)
        recompact = jax.jit(self.recompact)  # named in the jaxpr: "recompact"

        def keep_or_compact():
            return cond(compact, lambda: recompact(nbrs, pos, h), lambda: nbrs)

        return cond(rebuild, lambda: full(nbrs, pos, h), keep_or_compact)


def _travel(pos, ref, box):
    """d_1 + d_2: the two largest displacements since ``ref`` (minimum image). Two particles
    can approach each other by at most this much."""
    d = minimum_image(pos - ref, box)
    d2 = jax.lax.top_k(jnp.sum(d * d, axis=1), 2)[0]
    return jnp.sqrt(d2[0]) + jnp.sqrt(d2[1])


__all__ = [
    "MIN_BLOCK_GAIN",
    "Grid",
    "NeighbourBuilder",
    "NeighbourSpec",
    "Neighbours",
    "block_width",
    "minimum_image",
    "plan_blocks",
    "row_counts",
]
