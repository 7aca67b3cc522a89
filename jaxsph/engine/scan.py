"""The chunked ``lax.scan`` time loop over a step (docs/equations.md §7)."""

from __future__ import annotations

import jax

from jaxsph.config import Params
from jaxsph.core.batching import member_cond
from jaxsph.engine.step import Carry, neighbour_trouble


def make_chunk(step, n_steps: int, *, batched: bool = False):
    """``lax.scan`` of ``n_steps`` steps towards ``t_target``; finished or failed steps are
    skipped, as are steps after a neighbour problem (the driver then redoes the chunk)."""

    def chunk(carry: Carry, params: Params, t_target) -> Carry:
        cond = member_cond if batched else jax.lax.cond

        def body(c, _):
            active = (c.state.time < t_target) & (c.status.code == 0) & ~neighbour_trouble(c.nbrs)
            return cond(active, lambda x: step(x, params, t_target), lambda x: x, c), None

        out, _ = jax.lax.scan(body, carry, None, length=n_steps)
        return out

    return chunk
