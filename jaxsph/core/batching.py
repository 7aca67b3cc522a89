"""Branches that stay branches under an ensemble ``vmap``.

Under ``jax.vmap`` a ``lax.cond`` with a batched predicate becomes a select that runs both
sides for every member: a neighbour rebuild, or the full h solve, at every step of every member.
:func:`member_cond` keeps the branch: when all members agree only that side runs; when they
differ both run and each member takes its own side, so every member computes exactly what it
would alone. Outside ``vmap`` it is ``lax.cond``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import custom_batching


def _across_members(reduce, doc: str):
    """A function that returns its bool argument, and under ``vmap`` returns it reduced over
    the members with ``reduce`` (unbatched, so a ``lax.cond`` on it stays a branch)."""

    @custom_batching.custom_vmap
    def fn(pred):
        return pred

    @fn.def_vmap
    def _rule(axis_size, in_batched, pred):
        (batched,) = in_batched
        return (reduce(pred, axis=0) if batched else pred), False

    fn.__doc__ = doc
    return fn


any_member = _across_members(jnp.any, "``pred``; under ``vmap``: True when any member's is.")
all_members = _across_members(jnp.all, "``pred``; under ``vmap``: True when every member's is.")


def _select(pred, a, b):
    return jax.tree_util.tree_map(lambda x, y: jnp.where(pred, x, y), a, b)


def member_cond(pred, true_fn, false_fn, *operands):
    """``lax.cond(pred, true_fn, false_fn, *operands)`` for a scalar ``pred``, per member under
    ``vmap`` without running a side that no member takes (see the module docstring)."""

    def mixed(*ops):
        return _select(pred, true_fn(*ops), false_fn(*ops))

    def not_all(*ops):
        return jax.lax.cond(any_member(pred), mixed, false_fn, *ops)

    return jax.lax.cond(all_members(pred), true_fn, not_all, *operands)


def member(tree, b: int):
    """Member ``b`` of a batched pytree (every leaf indexed on its leading axis): one run of
    an ensemble's carry, to be run or checked on its own."""
    return jax.tree_util.tree_map(lambda x: x[b], tree)
