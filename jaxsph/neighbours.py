"""Neighbour pairs for variable smoothing lengths, built on jax-md cell lists.

A jax-md dense list with a global cutoff ``r_list`` (>= max h (1 + margin)) is compacted at
every rebuild into a short per-particle list holding only the pairs that can interact,
r < max(h_i, h_j)(1 + margin) + skin. Guarantees, checked at run time:

- a rebuild happens when any particle moved more than skin/2 since the last one, or when any
  h grew by more than margin/2; the h solve caps h at h_ref (1 + margin) and flags a hit;
- overflow of either list, a cutoff that became too short, and an h cap hit are flagged in
  :class:`Neighbours` so the driver redoes the chunk with larger sizes: no pair within
  max(h_i, h_j) is ever dropped silently.

Padding entries point to the particle itself and carry ``mask = False``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax_md import partition, space


@dataclasses.dataclass(frozen=True)
class NeighbourSpec:
    """Static sizes of the neighbour machinery (changing one recompiles)."""

    box: float
    r_list: float
    skin: float
    margin: float
    k_max: int
    capacity_multiplier: float = 1.3
    extra_capacity: int = 0

    def grown(self, *, r_list=None, k_max=None, margin=None, extra_capacity=None):
        """A larger spec after an overflow (fields left None keep their value)."""
        return dataclasses.replace(
            self,
            r_list=self.r_list if r_list is None else r_list,
            k_max=self.k_max if k_max is None else k_max,
            margin=self.margin if margin is None else margin,
            extra_capacity=self.extra_capacity if extra_capacity is None else extra_capacity,
        )


class Neighbours(NamedTuple):
    """Compact neighbour list and its bookkeeping (a pytree).

    - ``idx`` [N, K] neighbour indices (self for padding), ``mask`` [N, K] valid entries.
    - ``h_ref`` [N]: h at the last rebuild; ``ref_pos`` [N, d]: positions then.
    - ``big``: the jax-md list; ``n_rebuilds``, ``max_count`` statistics;
      ``overflow`` / ``cutoff_short``: problems that make the driver redo a chunk.
    """

    idx: jnp.ndarray
    mask: jnp.ndarray
    h_ref: jnp.ndarray
    ref_pos: jnp.ndarray
    big: partition.NeighborList
    n_rebuilds: jnp.ndarray
    max_count: jnp.ndarray
    overflow: jnp.ndarray
    cutoff_short: jnp.ndarray


def minimum_image(dx, box):
    """Periodic minimum image of a separation component (rounding form, fast on CPU)."""
    return dx - box * jnp.round(dx / box)


def pair_separations(pos, idx, box):
    """Per-component separations r_i - r_j for the listed pairs, and r^2.

    Components are gathered one at a time ([N, K] each), which is several times faster
    on CPU than gathering an [N, K, d] array.
    """
    dxs = []
    for k in range(pos.shape[1]):
        x = pos[:, k]
        dxs.append(minimum_image(x[:, None] - x[idx], box))
    r2 = sum(d * d for d in dxs)
    return dxs, r2


def _jaxmd_fn(spec: NeighbourSpec, n: int, dim: int):
    disp, _ = space.periodic(spec.box)
    cells = spec.box / (spec.r_list + spec.skin)
    return partition.neighbor_list(
        disp,
        spec.box,
        spec.r_list,
        dr_threshold=spec.skin,
        capacity_multiplier=spec.capacity_multiplier,
        format=partition.Dense,
        disable_cell_list=bool(cells < 3.0),
    )


def _compact(big_idx, pos, h, spec: NeighbourSpec):
    """Keep pairs with r < max(h_i, h_j)(1 + margin) + skin, packed into [N, k_max]."""
    n = pos.shape[0]
    valid = big_idx < n
    self_idx = jnp.arange(n, dtype=big_idx.dtype)
    j = jnp.where(valid, big_idx, self_idx[:, None])
    _, r2 = pair_separations(pos, j, spec.box)
    reach = jnp.maximum(h[:, None], h[j]) * (1.0 + spec.margin) + spec.skin
    keep = valid & (r2 < reach * reach)
    count = jnp.sum(keep, axis=1)
    slot = jnp.cumsum(keep, axis=1, dtype=big_idx.dtype) - 1
    slot = jnp.where(keep & (slot < spec.k_max), slot, spec.k_max)
    rows = jnp.broadcast_to(self_idx[:, None], j.shape)
    idx = jnp.broadcast_to(self_idx[:, None], (n, spec.k_max))
    idx = idx.at[rows, slot].set(j, mode="drop")
    mask = jnp.zeros((n, spec.k_max), bool).at[rows, slot].set(True, mode="drop")
    return idx, mask, jnp.max(count)


@functools.partial(jax.jit, static_argnames="spec")
def _compact_jit(big_idx, pos, h, spec):
    return _compact(big_idx, pos, h, spec)


class NeighbourBuilder:
    """Holds the static jax-md function for one :class:`NeighbourSpec`."""

    def __init__(self, spec: NeighbourSpec, n: int, dim: int):
        self.spec = spec
        self.fn = _jaxmd_fn(spec, n, dim)

    def allocate(self, pos, h) -> Neighbours:
        """Build on the host (outside jit), sizing the jax-md list for ``pos``."""
        big = self.fn.allocate(pos, extra_capacity=self.spec.extra_capacity)
        return self.compact(big, pos, h)

    def compact(self, big: partition.NeighborList, pos, h) -> Neighbours:
        """Neighbours from an existing jax-md list ``big`` built at ``pos`` (host side)."""
        zero = jnp.zeros((), jnp.int32)
        no = jnp.zeros((), bool)
        return self._packed(
            big, pos, h, _compact_jit(big.idx, pos, h, self.spec), zero, zero, no, no
        )

    def rebuild(self, nbrs: Neighbours, pos, h) -> Neighbours:
        """Rebuild both lists at ``pos`` (jit-safe); statistics and trouble flags accumulate."""
        forced = nbrs.big.set(reference_position=pos + 0.5 * self.spec.box)
        big = self.fn.update(pos, forced)
        packed = _compact(big.idx, pos, h, self.spec)
        return self._packed(
            big,
            pos,
            h,
            packed,
            nbrs.n_rebuilds + 1,
            nbrs.max_count,
            nbrs.overflow,
            nbrs.cutoff_short,
        )

    def _packed(self, big, pos, h, packed, n_rebuilds, max_count, overflow, short) -> Neighbours:
        """The :class:`Neighbours` record of a compacted list, merged with earlier flags."""
        spec = self.spec
        idx, mask, count = packed
        return Neighbours(
            idx=idx,
            mask=mask,
            h_ref=h,
            ref_pos=pos,
            big=big,
            n_rebuilds=n_rebuilds,
            max_count=jnp.maximum(max_count, count.astype(jnp.int32)),
            overflow=overflow | (count > spec.k_max) | big.did_buffer_overflow.astype(bool),
            cutoff_short=short | (jnp.max(h) * (1 + spec.margin) > spec.r_list),
        )

    def update(self, nbrs: Neighbours, pos, h) -> Neighbours:
        """Rebuild if any particle moved > skin/2 or any h grew by > margin/2 (jit-safe).

        ``h`` is the predicted smoothing length of this step."""
        spec = self.spec
        d = minimum_image(pos - nbrs.ref_pos, spec.box)
        moved = jnp.max(jnp.sum(d * d, axis=1)) > (0.5 * spec.skin) ** 2
        grew = jnp.any(h > nbrs.h_ref * (1.0 + 0.5 * spec.margin))
        rebuild = jax.jit(self.rebuild)  # named in the jaxpr: "rebuild"
        return jax.lax.cond(moved | grew, lambda: rebuild(nbrs, pos, h), lambda: nbrs)


def initial_spec(h, box, cfg, k_max=None) -> NeighbourSpec:
    """Sizes for a start with smoothing lengths ``h`` (host arrays)."""
    h = np.asarray(h)
    margin = cfg.h_margin
    r_list = float(h.max()) * (1.0 + margin) * 1.15
    skin = cfg.skin * float(h.mean())
    if k_max is None:
        k_max = 8
    return NeighbourSpec(
        box=float(box),
        r_list=r_list,
        skin=skin,
        margin=margin,
        k_max=int(k_max),
        capacity_multiplier=cfg.capacity_multiplier,
    )
