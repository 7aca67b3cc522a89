"""The compact pair list and the loops over it: its row blocks, ``map_blocks`` (a pass over
every block, piece by piece for large blocks) and the pair separations under the minimum image.

Every pair pass of the physics (density, forces, cohesion, the interface measurements) works on
a :class:`PairList`; :mod:`jaxsph.neighbours.lists` builds and maintains it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsph.neighbours.cell_search import minimum_image


class Block(NamedTuple):
    """One block of rows of the compact list (a pytree).

    ``rows`` [N_b]: the particle of each row (None: all particles in order); ``idx`` [N_b, K_b]
    neighbour indices, the row's own particle for padding (no list holds a particle as its own
    neighbour), so the valid entries, :attr:`mask`, are computed rather than stored: 4 bytes a
    slot instead of 5, in the carry and in every copy of the lists a step makes.
    """

    rows: jnp.ndarray | None
    idx: jnp.ndarray

    @property
    def mask(self) -> jnp.ndarray:
        """[N_b, K_b] valid entries: those that are not the row's own particle."""
        own = self.rows
        if own is None:
            own = jnp.arange(self.idx.shape[-2], dtype=self.idx.dtype)
        return self.idx != own[..., None]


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


#: Rows per piece of a pair pass: larger blocks are swept piece by piece (``lax.map``), so a
#: pass's per-pair temporaries take ROW_CHUNK K_b entries, not N_b K_b.
ROW_CHUNK = 8192


def map_blocks(fn, pairs: PairList, *per_block):
    """``fn(block, *extras)`` for every block; its per-row outputs (a pytree of [N_b, ...]
    arrays) are concatenated and returned in particle order ([N, ...]).

    ``per_block``: sequences with one entry per block, passed as the extras (arrays with one
    row per block row). A block of more than :data:`ROW_CHUNK` rows is evaluated
    :data:`ROW_CHUNK` rows at a time; every row's arithmetic is the same either way.
    """
    outs = [_in_pieces(fn, b, extra) for b, *extra in zip(pairs.blocks, *per_block, strict=True)]
    if pairs.inverse is None:
        return outs[0]
    return jax.tree.map(lambda *xs: jnp.concatenate(xs)[pairs.inverse], *outs)


def _in_pieces(fn, block: Block, extra):
    """``fn`` on :data:`ROW_CHUNK` rows at a time, read in place (``dynamic_slice``): the
    last piece ends at the block's last row and overlaps the one before it, whose rows it
    recomputes identically; no padded copy of the block is made.

    In a sharded run (:func:`split_rows`) each device sweeps the pieces of its own rows: a
    slice across the devices' rows would make XLA gather the whole block on every device."""
    n_b = block.idx.shape[0]
    d = row_devices(n_b)
    if d > 1:
        rows = jnp.arange(n_b, dtype=block.idx.dtype) if block.rows is None else block.rows
        arrays = (rows, block.idx, *extra)
        local = split_rows(jax.tree.map(lambda x: x.reshape(d, n_b // d, *x.shape[1:]), arrays))

        def own(a):
            r, idx, *rest = a
            return _pieces(fn, Block(r, idx), rest)

        out = jax.vmap(own)(local)
        return jax.tree.map(lambda y: y.reshape(n_b, *y.shape[2:]), out)
    return _pieces(fn, block, extra)


def _pieces(fn, block: Block, extra):
    """:func:`_in_pieces` on one device's rows."""
    n_b = block.idx.shape[0]
    if n_b <= ROW_CHUNK:
        return fn(block, *extra)
    pieces = -(-n_b // ROW_CHUNK)
    rows = jnp.arange(n_b, dtype=block.idx.dtype) if block.rows is None else block.rows
    arrays = (rows, block.idx, *extra)

    def piece(p):
        start = jnp.minimum(p * ROW_CHUNK, n_b - ROW_CHUNK)
        r, idx, *rest = jax.tree.map(
            lambda x: jax.lax.dynamic_slice_in_dim(x, start, ROW_CHUNK), arrays
        )
        return fn(Block(r, idx), *rest)

    out = jax.lax.map(piece, jnp.arange(pieces))
    overlap = pieces * ROW_CHUNK - n_b

    def join(y):
        head = y[:-1].reshape((pieces - 1) * ROW_CHUNK, *y.shape[2:])
        return jnp.concatenate([head, y[-1, overlap:]])

    return jax.tree.map(join, out)


def row_devices(n_rows: int) -> int:
    """The devices of the current mesh's "particles" axis when they split ``n_rows`` evenly
    (a sharded run), else 1."""
    mesh = jax.sharding.get_abstract_mesh()
    if mesh.empty or "particles" not in mesh.axis_names:
        return 1
    d = mesh.shape["particles"]
    return d if n_rows >= d and n_rows % d == 0 else 1


def split_rows(tree):
    """Every array of ``tree`` whose first axis the device count divides (:func:`row_devices`),
    split along that axis over the "particles" axis of the current abstract mesh (a sharded
    run traces its chunk under ``jax.sharding.use_abstract_mesh``), so that XLA's partitioner
    keeps per-particle fields and list rows where they are owned; ``tree`` unchanged without
    such a mesh."""
    spec = jax.sharding.PartitionSpec("particles")

    def put(x):
        if getattr(x, "ndim", 0) >= 1 and row_devices(x.shape[0]) > 1:
            return jax.lax.with_sharding_constraint(x, spec)
        return x

    return jax.tree.map(put, tree)


def row_values(x, rows):
    """Row-side values of a block: ``x[rows]``, or ``x`` itself when ``rows`` is None."""
    return x if rows is None else x[rows]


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


__all__ = [
    "ROW_CHUNK",
    "Block",
    "PairList",
    "map_blocks",
    "pair_separations",
    "row_devices",
    "row_values",
    "split_rows",
]
