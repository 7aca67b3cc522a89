"""One-level neighbour lists written straight from the cell search, chunk by chunk.

The two-level scheme (:mod:`jaxsph.neighbours.lists`) keeps the search's pairs as a flat list of
(row, column) entries and packs the compact row blocks from it: 8 bytes per entry held
between rebuilds, and a packing whose temporaries are several times that. Here nothing flat
is ever held. A rebuild sweeps the chunks of rows of :mod:`jaxsph.neighbours.cell_search` twice
(``lax.scan``), recomputing each chunk's candidates:

1. **count**: every row's own pairs (r_ij < R_i, found by its own search) and, scattered to
   the other particle, the reverse pairs its own search misses (R_j <= r_ij < R_i);
2. **fill**: with the counts known the rows are ranked and assigned to the row blocks of the
   layout (:func:`jaxsph.neighbours.lists.plan_blocks`); each kept pair is written at (row, slot)
   of a flat buffer of sum_b N_b K_b entries (one buffer per block in a sharded run, each
   split over the devices): own pairs at their rank within the row, reverse pairs after the
   row's own ones, in the order the chunks find them.

The largest buffers are the lists themselves (4 bytes a slot) and one chunk's candidates;
every list is exactly the set the two-level packing gives from a one-level search (the same
entries in the same order), which the tests check.

Several lists come from one sweep: list l keeps the pairs with r_ij < max(K_i, K_j) for its
own keep radius K (the first list's is the search radius R itself; the cohesion option's
short hydro list has a smaller one).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsph.neighbours.cell_search import Grid, _pack_left, _prepare, chunk_candidates
from jaxsph.neighbours.pairs import Block, PairList, row_devices, split_rows


def _keeps(own, i, j, r2, keep_radii):
    """Per list, the own hits it keeps: r < max(K_i, K_j) (the first list keeps them all)."""
    out = [own]
    for k in keep_radii:
        reach = jnp.maximum(k[i], k[j])
        out.append(own & (r2 < reach * reach))
    return out


def _sweep(body, init, pos, radius, grid: Grid):
    """``lax.scan`` of ``body(carry, chunk_candidates)`` over the chunks of rows."""
    order, cell_start, coords, w, rows = _prepare(pos, radius, grid)

    def step(carry, chunk_rows):
        return body(
            carry, chunk_candidates(chunk_rows, pos, radius, order, cell_start, coords, w, grid)
        )

    return jax.lax.scan(step, init, rows), rows


def list_counts(pos, radius, keep_radii, grid: Grid):
    """Per list (the search's, then one per entry of ``keep_radii``): the own-pair count of
    every particle, its total count (own plus reverse) [L, N] each, and the largest chunk
    statistics [4] (candidates, own pairs, reverse pairs, cell columns). jit-safe."""
    n = pos.shape[0]
    n_lists = 1 + len(keep_radii)

    def body(rev_count, cand):
        local, i, j, r2, own, rev, stats = cand
        keeps = _keeps(own, i, j, r2, keep_radii)
        own_c = jnp.stack(
            [
                jax.ops.segment_sum(k.astype(jnp.int32), local, num_segments=grid.chunk)
                for k in keeps
            ]
        )
        rev_count = jnp.stack(
            [rc.at[jnp.where(k & rev, j, n)].add(1) for rc, k in zip(rev_count, keeps, strict=True)]
        )
        return rev_count, (own_c, stats)

    init = jnp.zeros((n_lists, n + 1), jnp.int32)
    (rev_count, (own_c, stats)), rows = _sweep(body, init, pos, radius, grid)
    own_sorted = jnp.moveaxis(own_c, 1, 0).reshape(n_lists, -1)  # [L, chunks * chunk]
    own = jnp.zeros((n_lists, n + 1), jnp.int32).at[:, rows.reshape(-1)].set(own_sorted)
    return own[:, :n], own[:, :n] + rev_count[:, :n], jnp.max(stats, axis=0)


class Layout:
    """Where each particle's row lies in a list's flat buffer (traced arrays, static sizes)."""

    def __init__(self, count, layout):
        n = count.shape[0]
        self.layout = layout
        self.total = sum(r * k for r, k in layout)
        if len(layout) == 1:
            self.order = jnp.arange(n, dtype=jnp.int32)
            self.ranked = jnp.sort(count)
            rank = self.order
        else:
            self.order = jnp.argsort(count, stable=True).astype(jnp.int32)
            self.ranked = count[self.order]
            rank = jnp.zeros((n,), jnp.int32).at[self.order].set(jnp.arange(n, dtype=jnp.int32))
        self.rank = rank
        starts, offsets, widths, s, o = [], [], [], 0, 0
        for r, k in layout:
            starts.append(s)
            offsets.append(o)
            widths.append(k)
            s, o = s + r, o + r * k
        starts_a = jnp.asarray(starts, jnp.int32)
        block = jnp.searchsorted(starts_a, rank, side="right") - 1
        width = jnp.asarray(widths, jnp.int32)[block]
        base = jnp.asarray(offsets, jnp.int32)[block] + (rank - starts_a[block]) * width
        # index n: the unused row (padding); it writes out of range and is dropped
        self.width = jnp.concatenate([width, jnp.zeros((1,), jnp.int32)])
        self.base = jnp.concatenate([base, jnp.full((1,), self.total, jnp.int32)])
        self.starts = starts

    def empty(self):
        """The buffers with every slot pointing at its row's own particle (padding): one
        flat buffer of all the slots, or in a sharded run (every block's rows split over
        the devices, :func:`~jaxsph.neighbours.pairs.split_rows`) one per block, so that
        each device fills its own rows."""
        parts = [
            jnp.broadcast_to(self.order[s : s + r, None], (r, k)).reshape(-1)
            for s, (r, k) in zip(self.starts, self.layout, strict=True)
        ]
        if self.split:
            return tuple(split_rows(p) for p in parts)
        return (jnp.concatenate(parts) if len(parts) > 1 else parts[0],)

    @property
    def split(self) -> bool:
        """Is every block's row count split over the devices of a sharded run?"""
        return all(row_devices(r) > 1 for r, _ in self.layout)

    def write(self, bufs, slot, values):
        """``bufs`` with ``values`` written at the slots ``slot`` (0 .. :attr:`total`;
        :attr:`total` itself is dropped); per-block buffers take the slots in their range."""
        if not self.split:
            return (bufs[0].at[slot].set(values, mode="drop"),)
        out, o = [], 0
        for buf, (r, k) in zip(bufs, self.layout, strict=True):
            local = slot - o
            inside = (local >= 0) & (local < r * k)
            out.append(split_rows(buf.at[jnp.where(inside, local, r * k)].set(values, mode="drop")))
            o += r * k
        return tuple(out)

    def blocks(self, bufs):
        """(blocks, inverse, overflow of a block) of the filled buffers."""
        out, over, o = [], jnp.zeros((), bool), 0
        one = len(self.layout) == 1
        for b, (s, (r, k)) in enumerate(zip(self.starts, self.layout, strict=True)):
            rows = self.order[s : s + r]
            if self.split:
                idx = split_rows(bufs[b].reshape(r, k))
            else:
                idx = bufs[0][o : o + r * k].reshape(r, k)
            out.append(Block(None if one else rows, idx))
            over = over | (self.ranked[s + r - 1] > k)
            o += r * k
        return PairList(tuple(out), None if one else self.rank), over


def _group_rank(key):
    """Rank of every entry among the entries of equal ``key`` before it (``key`` sorted)."""
    m = key.shape[0]
    pos = jnp.arange(m, dtype=jnp.int32)
    head = jnp.concatenate([jnp.ones((1,), bool), key[1:] != key[:-1]])
    return pos - jax.lax.cummax(jnp.where(head, pos, 0))


def fill_lists(pos, radius, keep_radii, grid: Grid, layouts):
    """The lists of :func:`list_counts`, packed into the row blocks of ``layouts`` (one
    ``((rows, width), ...)`` per list). Returns (per list: (PairList, sorted counts,
    overflow of a block)), and the chunk statistics [4]. jit-safe (``grid``, ``layouts``
    static)."""
    n = pos.shape[0]
    own_count, count, _ = list_counts(pos, radius, keep_radii, grid)
    places = [Layout(c, lay) for c, lay in zip(count, layouts, strict=True)]
    own_pad = jnp.concatenate([own_count, jnp.zeros((own_count.shape[0], 1), jnp.int32)], 1)

    def body(carry, cand):
        bufs_all, filled = carry
        local, i, j, r2, own, rev, stats = cand
        keeps = _keeps(own, i, j, r2, keep_radii)
        new_bufs, new_filled = [], []
        for l, (bufs, keep, place) in enumerate(zip(bufs_all, keeps, places, strict=True)):
            k32 = keep.astype(jnp.int32)
            before = jnp.cumsum(k32, dtype=jnp.int32) - k32
            first = jax.ops.segment_min(before, local, num_segments=grid.chunk)
            slot = before - first[local]
            ok = keep & (slot < place.width[i])
            bufs = place.write(bufs, jnp.where(ok, place.base[i] + slot, place.total), j)
            # the pairs j's own search misses go to row j, after its own ones
            jj, ii = _pack_left(keep & rev, (j, i), grid.extra_cap, n)
            jj, ii = jax.lax.sort((jj, ii), num_keys=1)
            valid = jj < n
            slot = own_pad[l][jj] + filled[l][jj] + _group_rank(jj)
            ok = valid & (slot < place.width[jj])
            bufs = place.write(bufs, jnp.where(ok, place.base[jj] + slot, place.total), ii)
            new_bufs.append(bufs)
            new_filled.append(filled[l].at[jj].add(valid.astype(jnp.int32)))
        return (tuple(new_bufs), jnp.stack(new_filled)), stats

    init = (tuple(p.empty() for p in places), jnp.zeros((len(places), n + 1), jnp.int32))
    ((bufs_all, _), stats), _ = _sweep(body, init, pos, radius, grid)
    out = []
    for bufs, place in zip(bufs_all, places, strict=True):
        pairs, over = place.blocks(bufs)
        out.append((pairs, place.ranked, over))
    return tuple(out), jnp.max(stats, axis=0)


def fill_overflow(stats, grid: Grid):
    """Did a chunk exceed the buffers a fill uses (candidates, reverse pairs, cell columns)?
    (Own pairs are written straight into the lists: the grid's ``pair_cap`` is not used.)"""
    caps = jnp.array([grid.cand_cap, grid.extra_cap, grid.col_cap], jnp.int32)
    return jnp.any(jnp.stack([stats[0], stats[2], stats[3]]) > caps)


def fill_bytes(grid: Grid, n: int, slots: int, n_lists: int = 1) -> int:
    """Peak bytes of one fill (XLA's temporaries) besides the lists it returns: one chunk's
    candidates (about 14 values of 4 bytes each: indices, masks, r^2), its cell columns and
    reverse pairs, the per-particle counts and placements, and the flat buffer that the
    blocks are cut from (``slots`` entries of 4 bytes). A fit to XLA's buffer assignment on
    the CPU: 48 to 67 bytes per candidate (2D slabs of 2e3 and 1e5 particles, float32 and
    float64), so within 15 %."""
    candidates = grid.cand_cap * 56
    columns = grid.col_cap * 40
    reverse = grid.extra_cap * 24 * n_lists
    per_particle = n * (24 + 16 * n_lists)
    return int(candidates + columns + reverse + per_particle + 4 * slots)


__all__ = ["fill_bytes", "fill_lists", "fill_overflow", "list_counts"]
