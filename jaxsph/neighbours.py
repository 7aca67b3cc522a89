"""Neighbour pairs for variable smoothing lengths, built on jax-md cell lists.

**Two levels.** A jax-md dense list ("big") holds every pair with r < R = r_list + skin at the
positions x0 of its build (global cutoff ``r_list`` >= max h (1 + margin), jax-md's skin
``skin``). It is compacted into a short list of row blocks holding only the pairs that can
interact, r < max(h_i, h_j)(1 + margin) + s_c (times ``reach`` = λ on the h part with the
cohesion option, whose pass needs support λ h), with the compact skin s_c = ``compact_skin``
(<= ``skin``). The jax-md build is the expensive part (~50 steps); a compaction is one gather
over the big list. Each step takes one of three outcomes (:meth:`NeighbourBuilder.update`),
with d_1 >= d_2 the two largest displacements of any particles (minimum image):

- *keep*: d_1 + d_2 <= s_c since the last compaction (positions x1, smoothing lengths h_ref)
  and no h grew by more than margin/2. A pair missing from the compact list had
  r(x1) >= max h_ref (1 + margin) + s_c, so now r > max h_ref (1 + margin) >= max(h_i, h_j)
  (the h solve caps h at h_ref (1 + margin) and flags a hit): it cannot interact.
- *re-compact* from the big list when the compact list is due and the big list still holds
  every pair the compaction keeps: with d_1 + d_2 now measured since x0,
  d_1 + d_2 + max h (1 + margin) + s_c <= R (1 - 1e-5); a kept pair then had
  r(x0) <= r + d_1 + d_2 < R (the 1e-5 covers the rounding of r^2 in both lists).
- *rebuild* both lists otherwise.

Without a compact skin (``compact_skin = None``) the list is one level, as before: every due
compaction is a rebuild, due when any particle moved more than skin/2 or any h grew by more
than margin/2. Guarantees, checked at run time:

- overflow of either list, a cutoff that became too short (max h (1 + margin) > r_list at a
  compaction), and an h cap hit are flagged in :class:`Neighbours` so the driver redoes the
  chunk with larger sizes: no pair within max(h_i, h_j) is ever dropped silently.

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
(the long-range cohesion pass, :mod:`jaxsph.cohesion`) and ``short`` reaching
max(h_i, h_j)(1 + margin) + s_c (the h solve and the hydro pass, :attr:`Neighbours.hydro`),
with its own row blocks (``short_k_max``, ``short_blocks``) and counts. The keep / re-compact /
rebuild rules above hold for both with the same d_1 + d_2, so the hydro passes sum over the
pairs of the paper's model, not λ^d times as many.

Padding entries point to the particle itself and carry ``mask = False``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax_md import partition, space

from .batching import member_cond
from .block_plan import MIN_BLOCK_GAIN, block_width, blocks_from_edges, plan_blocks


@dataclasses.dataclass(frozen=True)
class NeighbourSpec:
    """Static sizes of the neighbour machinery (changing one recompiles).

    ``blocks``: (rows, width) of the narrow row blocks, narrowest first; the remaining rows
    (the particles with the most neighbours) form the last block, ``k_max`` wide. Empty: one
    block of all particles. ``reach``: the list holds pairs within ``reach`` max(h_i, h_j)
    (1 + margin) + compact skin (1; λ = ``Config.cohesion_range`` for the cohesion pass, whose
    support is λ h; with λ > 1 a second, short list of reach 1 serves the hydro passes, its
    blocks ``short_blocks`` and widest width ``short_k_max``). ``skin``: jax-md's skin (the
    big list reaches r_list + skin);
    ``compact_skin``: the compact list's (<= ``skin``; None: ``skin``, one level, every
    compaction a jax-md rebuild; see the module docstring).
    """

    box: float
    r_list: float
    skin: float
    margin: float
    k_max: int
    capacity_multiplier: float = 1.3
    extra_capacity: int = 0
    blocks: tuple[tuple[int, int], ...] = ()
    reach: float = 1.0
    compact_skin: float | None = None
    short_k_max: int = 8
    short_blocks: tuple[tuple[int, int], ...] = ()

    def __post_init__(self):  # JSON gives lists; a static jit argument must be hashable
        for name in ("blocks", "short_blocks"):
            blocks = tuple((int(r), int(k)) for r, k in getattr(self, name))
            object.__setattr__(self, name, blocks)
        if self.compact_skin is not None and not 0 < self.compact_skin <= self.skin:
            raise ValueError(f"compact_skin {self.compact_skin} not in (0, skin = {self.skin}]")

    @property
    def two_level(self) -> bool:
        """Are compactions from the standing jax-md list allowed (``compact_skin`` set)?"""
        return self.compact_skin is not None

    @property
    def split(self) -> bool:
        """Is there a separate short list for the hydro passes (``reach`` > 1)?"""
        return self.reach != 1.0

    @property
    def pair_skin(self) -> float:
        """The compact list's skin (``compact_skin``, or ``skin`` with one level)."""
        return self.skin if self.compact_skin is None else self.compact_skin

    #: The fields :meth:`grown` may change.
    GROWABLE = ("r_list", "k_max", "margin", "extra_capacity", "blocks")
    GROWABLE += ("short_k_max", "short_blocks")

    def grown(self, **changes) -> NeighbourSpec:
        """A larger spec after an overflow: the :data:`GROWABLE` fields given (None keeps a
        field's value)."""
        unknown = set(changes) - set(self.GROWABLE)
        if unknown:
            raise TypeError(f"grown() cannot change {sorted(unknown)}")
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def layout(self, n: int) -> tuple[tuple[int, int], ...]:
        """(rows, width) of every block for ``n`` particles, the widest last."""
        return _layout(n, self.blocks, self.k_max)

    def short_layout(self, n: int) -> tuple[tuple[int, int], ...]:
        """The short list's (rows, width) per block (:attr:`split` specs only)."""
        return _layout(n, self.short_blocks, self.short_k_max)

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


def _layout(n: int, blocks, k_max: int) -> tuple[tuple[int, int], ...]:
    rest = n - sum(r for r, _ in blocks)
    if rest < 1 or any(r < 1 or k < 1 for r, k in blocks):
        raise ValueError(f"row blocks {blocks} do not fit {n} particles")
    return (*blocks, (rest, k_max))


def _widened(layout, factor: float, n: int):
    above = np.cumsum([r for r, _ in layout][::-1])[::-1]  # rows from each block up
    edges = [n] + [min(n, math.ceil(factor * int(a))) for a in above[1:]]
    return blocks_from_edges(edges, [math.ceil(factor * k) for _, k in layout])


class Block(NamedTuple):
    """One block of rows of the compact list (a pytree).

    ``rows`` [N_b]: the particle of each row (None: all particles in order); ``idx`` [N_b, K_b]
    neighbour indices (the row's own particle for padding); ``mask`` [N_b, K_b] valid entries.
    """

    rows: jnp.ndarray | None
    idx: jnp.ndarray
    mask: jnp.ndarray


class PairList(NamedTuple):
    """The compact list: its blocks and ``inverse`` [N], the row of particle i in the blocks
    concatenated (None with one block in particle order)."""

    blocks: tuple[Block, ...]
    inverse: jnp.ndarray | None

    def padded(self):
        """(idx, mask) [N, K_max] in particle order, every block padded to the widest width
        (for tests and diagnostics; the engine works on the blocks)."""
        if self.inverse is None:
            (b,) = self.blocks
            return b.idx, b.mask
        k = max(b.idx.shape[1] for b in self.blocks)

        def pad(b):
            extra = k - b.idx.shape[1]
            own = jnp.broadcast_to(b.rows[:, None], (b.rows.shape[0], extra))
            return jnp.concatenate([b.idx, own], 1), jnp.pad(b.mask, ((0, 0), (0, extra)))

        return map_blocks(pad, self)


class Neighbours(NamedTuple):
    """Compact neighbour list and its bookkeeping (a pytree).

    - ``pairs``: the :class:`PairList`; ``h_ref`` [N]: h at the last compaction; ``ref_pos``
      [N, d]: positions then.
    - ``big``: the jax-md list; ``big_pos`` [N, d]: positions at its build.
    - ``n_rebuilds`` (jax-md builds), ``n_compactions`` (compactions from a standing jax-md
      list, not counting those of the rebuilds), ``max_count``: statistics;
      ``overflow`` / ``cutoff_short``: problems that make the driver redo a chunk.
    - ``counts`` [N]: the sorted per-particle neighbour counts, each rank's maximum over the
      compactions since allocation (``counts[-1] == max_count``); blocks are planned from it.
    - ``short`` / ``short_counts``: the short list of a :attr:`NeighbourSpec.split` spec and
      its counts (None otherwise); :attr:`hydro` is the list the h solve and hydro pass use.
    """

    pairs: PairList
    h_ref: jnp.ndarray
    ref_pos: jnp.ndarray
    big: partition.NeighborList
    big_pos: jnp.ndarray
    n_rebuilds: jnp.ndarray
    n_compactions: jnp.ndarray
    max_count: jnp.ndarray
    overflow: jnp.ndarray
    cutoff_short: jnp.ndarray
    counts: jnp.ndarray
    short: PairList | None = None
    short_counts: jnp.ndarray | None = None

    @property
    def hydro(self) -> PairList:
        """The pairs within max(h_i, h_j) (1 + margin) + compact skin: ``short`` with the
        cohesion option, else ``pairs``."""
        return self.pairs if self.short is None else self.short


def map_blocks(fn, pairs: PairList, *per_block):
    """``fn(block, *extras)`` for every block; its per-row outputs (a pytree of [N_b, ...]
    arrays) are concatenated and returned in particle order ([N, ...]).

    ``per_block``: sequences with one entry per block, passed as the extras.
    """
    outs = [fn(b, *extra) for b, *extra in zip(pairs.blocks, *per_block, strict=True)]
    if pairs.inverse is None:
        return outs[0]
    return jax.tree.map(lambda *xs: jnp.concatenate(xs)[pairs.inverse], *outs)


def row_values(x, rows):
    """Row-side values of a block: ``x[rows]``, or ``x`` itself when ``rows`` is None."""
    return x if rows is None else x[rows]


def minimum_image(dx, box):
    """Periodic minimum image of a separation component (rounding form, fast on CPU)."""
    return dx - box * jnp.round(dx / box)


def pair_separations(pos, idx, box, rows=None):
    """Per-component separations r_i - r_j for the listed pairs, and r^2.

    ``rows``: the particles of the rows of ``idx`` (None: all particles in order).
    Components are gathered one at a time ([N, K] each), which is several times faster
    on CPU than gathering an [N, K, d] array.
    """
    dxs = []
    for k in range(pos.shape[1]):
        x = pos[:, k]
        dxs.append(minimum_image(row_values(x, rows)[:, None] - x[idx], box))
    r2 = sum(d * d for d in dxs)
    return dxs, r2


#: All-pairs candidate search is used only up to this many particles (it holds [N, N] arrays).
BRUTE_FORCE_MAX_N = 8192


def use_cell_list(spec: NeighbourSpec, n: int, dim: int) -> bool:
    """Whether jax-md should search cells rather than all pairs.

    A particle's cell search covers (3 / cells per side)^d of the box, padded to the fullest
    cell; once that exceeds a quarter of the box the all-pairs search is faster (measured on a
    2D liquid slab in its vapour, N = 2028: 96 vs 130 ms at 4 cells per side, 80 vs 104 ms at
    6), so for N <= :data:`BRUTE_FORCE_MAX_N` the cell list is kept only below that coverage.
    """
    cells = math.floor(spec.box / (spec.r_list + spec.skin))
    if cells < 3 or dim == 1:  # jax-md cell lists are 2D/3D; a 1D run searches all pairs
        return False
    return n > BRUTE_FORCE_MAX_N or (3.0 / cells) ** dim <= 0.25


def _jaxmd_fn(spec: NeighbourSpec, n: int, dim: int):
    disp, _ = space.periodic(spec.box)
    return partition.neighbor_list(
        disp,
        spec.box,
        spec.r_list,
        dr_threshold=spec.skin,
        capacity_multiplier=spec.capacity_multiplier,
        format=partition.Dense,
        disable_cell_list=not use_cell_list(spec, n, dim),
    )


def _pack(j, keep, own, width):
    """Kept entries of each row of ``j`` packed left into [rows, width]; padding = ``own``."""
    slot = jnp.cumsum(keep, axis=1, dtype=j.dtype) - 1
    slot = jnp.where(keep & (slot < width), slot, width)
    rows = jnp.broadcast_to(jnp.arange(j.shape[0], dtype=j.dtype)[:, None], j.shape)
    idx = jnp.broadcast_to(own[:, None], (j.shape[0], width))
    idx = idx.at[rows, slot].set(j, mode="drop")
    mask = jnp.zeros((j.shape[0], width), bool).at[rows, slot].set(True, mode="drop")
    return idx, mask


class Packed(NamedTuple):
    """A compaction's lists, sorted counts and block overflows (short ones: None unless split)."""

    pairs: PairList
    ranked: jnp.ndarray
    over: jnp.ndarray
    short: PairList | None = None
    short_ranked: jnp.ndarray | None = None
    short_over: jnp.ndarray | None = None


def _pack_blocks(j, keep, layout, self_idx):
    """(PairList, sorted counts, overflow of a block) of the ``keep`` entries of ``j``."""
    count = jnp.sum(keep, axis=1).astype(jnp.int32)
    if len(layout) == 1:
        width = layout[0][1]
        idx, mask = _pack(j, keep, self_idx, width)
        return PairList((Block(None, idx, mask),), None), jnp.sort(count), count.max() > width
    order = jnp.argsort(count, stable=True).astype(j.dtype)
    ranked = count[order]
    blocks, over, start = [], jnp.zeros((), bool), 0
    for rows_b, width in layout:
        rows = order[start : start + rows_b]
        idx, mask = _pack(j[rows], keep[rows], rows, width)
        blocks.append(Block(rows, idx, mask))
        over = over | (ranked[start + rows_b - 1] > width)
        start += rows_b
    inverse = jnp.zeros(j.shape[0], j.dtype).at[order].set(self_idx)
    return PairList(tuple(blocks), inverse), ranked, over


def _compact(big_idx, pos, h, spec: NeighbourSpec) -> Packed:
    """Keep pairs with r < reach max(h_i, h_j)(1 + margin) + compact skin, packed into row
    blocks (and, for a split spec, those with r < max(h_i, h_j)(1 + margin) + compact skin
    into the short list's blocks)."""
    n = pos.shape[0]
    valid = big_idx < n
    self_idx = jnp.arange(n, dtype=big_idx.dtype)
    j = jnp.where(valid, big_idx, self_idx[:, None])
    _, r2 = pair_separations(pos, j, spec.box)
    base = jnp.maximum(h[:, None], h[j]) * (1.0 + spec.margin)
    reach = base
    if spec.split:  # static: the default list compiles as before
        reach = spec.reach * base
    reach = reach + spec.pair_skin
    keep = valid & (r2 < reach * reach)
    long = _pack_blocks(j, keep, spec.layout(n), self_idx)
    if not spec.split:
        return Packed(*long)
    short_reach = base + spec.pair_skin
    keep_short = valid & (r2 < short_reach * short_reach)
    return Packed(*long, *_pack_blocks(j, keep_short, spec.short_layout(n), self_idx))


@functools.partial(jax.jit, static_argnames="spec")
def _compact_jit(big_idx, pos, h, spec):
    return _compact(big_idx, pos, h, spec)


@contextlib.contextmanager
def quiet_jaxmd():
    """jax-md's list scatters int64 counts into int32 buffers under x64 (harmless): keep its
    FutureWarning from the user's notebook, only around jax-md's own calls."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "scatter inputs have incompatible types", FutureWarning)
        yield


class NeighbourBuilder:
    """Holds the static jax-md function for one :class:`NeighbourSpec`."""

    def __init__(self, spec: NeighbourSpec, n: int, dim: int):
        spec.layout(n)  # the blocks fit n particles
        self.spec = spec
        self.fn = _jaxmd_fn(spec, n, dim)

    def allocate(self, pos, h) -> Neighbours:
        """Build on the host (outside jit), sizing the jax-md list for ``pos``."""
        with quiet_jaxmd():
            big = self.fn.allocate(pos, extra_capacity=self.spec.extra_capacity)
        return self.compact(big, pos, h)

    def compact(self, big: partition.NeighborList, pos, h) -> Neighbours:
        """Neighbours from an existing jax-md list ``big`` built at ``pos`` (host side)."""
        packed = _compact_jit(big.idx, pos, h, self.spec)
        return self._packed(big, pos, pos, h, packed, None, 0, 0)

    def rebuild(self, nbrs: Neighbours, pos, h) -> Neighbours:
        """Rebuild both lists at ``pos`` (jit-safe); statistics and trouble flags accumulate."""
        forced = nbrs.big.set(reference_position=pos + 0.5 * self.spec.box)
        with quiet_jaxmd():  # traced once per compiled step
            big = self.fn.update(pos, forced)
        packed = _compact(big.idx, pos, h, self.spec)
        return self._packed(big, pos, pos, h, packed, nbrs, nbrs.n_rebuilds + 1, nbrs.n_compactions)

    def recompact(self, nbrs: Neighbours, pos, h) -> Neighbours:
        """Re-compact at ``pos`` from the standing jax-md list (jit-safe; valid only where
        :meth:`due` says the big list still holds every pair kept)."""
        packed = _compact(nbrs.big.idx, pos, h, self.spec)
        return self._packed(
            nbrs.big, nbrs.big_pos, pos, h, packed, nbrs, nbrs.n_rebuilds, nbrs.n_compactions + 1
        )

    def _packed(
        self, big, big_pos, pos, h, packed: Packed, prev, n_rebuilds, n_compactions
    ) -> Neighbours:
        """The :class:`Neighbours` record of a compacted list, merged with the statistics and
        trouble flags of ``prev`` (None: a fresh list)."""
        spec = self.spec
        over = packed.over if packed.short is None else packed.over | packed.short_over
        counts, short_counts = packed.ranked, packed.short_ranked
        max_count = packed.ranked[-1]
        overflow = over | big.did_buffer_overflow.astype(bool)
        short = jnp.max(h) * (1 + spec.margin) * spec.reach > spec.r_list
        if prev is not None:
            counts = jnp.maximum(prev.counts, counts)
            if short_counts is not None:
                short_counts = jnp.maximum(prev.short_counts, short_counts)
            max_count = jnp.maximum(prev.max_count, max_count)
            overflow = overflow | prev.overflow
            short = short | prev.cutoff_short
        return Neighbours(
            pairs=packed.pairs,
            h_ref=h,
            ref_pos=pos,
            big=big,
            big_pos=big_pos,
            n_rebuilds=jnp.asarray(n_rebuilds, jnp.int32),
            n_compactions=jnp.asarray(n_compactions, jnp.int32),
            max_count=max_count,
            overflow=overflow,
            cutoff_short=short,
            counts=counts,
            short=packed.short,
            short_counts=short_counts,
        )

    def due(self, nbrs: Neighbours, pos, h):
        """(compact, rebuild): scalar bools, whether this step re-compacts from the standing
        jax-md list or rebuilds both lists (never both; see the module docstring).

        ``h`` is the predicted smoothing length of this step."""
        spec = self.spec
        grew = jnp.any(h > nbrs.h_ref * (1.0 + 0.5 * spec.margin))
        if not spec.two_level:  # one level: every due compaction is a rebuild
            d = minimum_image(pos - nbrs.ref_pos, spec.box)
            moved = jnp.max(jnp.sum(d * d, axis=1)) > (0.5 * spec.skin) ** 2
            return jnp.zeros((), bool), moved | grew
        pos, h = jax.lax.stop_gradient(pos), jax.lax.stop_gradient(h)
        due = grew | (_travel(pos, nbrs.ref_pos, spec.box) > spec.compact_skin)
        need = jnp.max(h) * (1.0 + spec.margin) * spec.reach + spec.compact_skin
        holds = _travel(pos, nbrs.big_pos, spec.box) + need <= (1.0 - 1e-5) * (
            spec.r_list + spec.skin
        )
        return due & holds, due & ~holds

    def update(self, nbrs: Neighbours, pos, h, *, batched: bool = False) -> Neighbours:
        """Keep, re-compact or rebuild, as :meth:`due` says (jit-safe).

        ``h`` is the predicted smoothing length of this step; ``batched``: the step runs under
        an ensemble ``vmap`` (rebuild or re-compact only when a member needs it, see
        :mod:`jaxsph.batching`)."""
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
    "Block",
    "NeighbourBuilder",
    "NeighbourSpec",
    "Neighbours",
    "PairList",
    "block_width",
    "map_blocks",
    "minimum_image",
    "pair_separations",
    "plan_blocks",
    "quiet_jaxmd",
    "row_values",
]
