"""The cell search against an all-pairs search: not one pair missing or extra.

Every particle searches its own radius R_i; the union with the reverse pairs must be exactly
the set r_ij < max(R_i, R_j) that an O(N^2) search finds, in 1D, 2D and 3D, with radii that
differ by 3x between a dense and a dilute half (a liquid and its vapour), including stencils
wider than half the box. Then, through a run, the engine's lists hold every pair within
max(h_i, h_j) after rebuilds and re-compactions, with and without the cohesion option.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.config import Config
from jaxsph.neighbours import cell_search
from jaxsph.neighbours.lists import minimum_image

from ._systems import setup_system


def _all_pairs(pos, radius, box):
    d = np.asarray(minimum_image(pos[:, None, :] - pos[None, :, :], box))
    r2 = np.sum(d * d, axis=2)
    reach = np.maximum(radius[:, None], radius[None, :])
    return (r2 < reach * reach) & ~np.eye(len(pos), dtype=bool)


def _listed(res, n):
    rows = np.concatenate([np.asarray(res.own_row), np.asarray(res.rev_row)])
    cols = np.concatenate([np.asarray(res.own_col), np.asarray(res.rev_col)])
    ok = rows < n
    listed = np.zeros((n, n), int)
    np.add.at(listed, (rows[ok], cols[ok]), 1)
    return listed


@pytest.mark.parametrize(("dim", "n", "scale"), [(1, 300, 0.3), (2, 1500, 0.06), (3, 2000, 0.15)])
def test_search_finds_exactly_the_pairs_of_an_all_pairs_search(dim, n, scale):
    rng = np.random.default_rng(dim)
    pos = rng.uniform(0.0, 1.0, (n, dim))
    pos[: 3 * n // 4, 0] *= 0.5  # three quarters of the particles in half the box
    dense = pos[:, 0] < 0.5
    radius = scale * np.where(dense, 1.0, 3.0 ** (1 / dim)) * rng.uniform(0.8, 1.2, n)
    grid = cell_search.plan_grid(pos, radius, 1.0)
    res = jax.jit(cell_search.search, static_argnames="grid")(
        jnp.asarray(pos), jnp.asarray(radius), grid
    )
    assert not bool(res.overflow(grid))
    listed = _listed(res, n)
    want = _all_pairs(pos, radius, 1.0)
    assert want.sum() > 20 * n  # a real test: many pairs, many of them one-sided
    assert int(np.sum(listed > 1)) == 0  # no pair twice
    np.testing.assert_array_equal(listed.astype(bool), want)


@pytest.mark.parametrize("dim", [2, 3])
def test_trimmed_columns_keep_the_pairs_at_the_rim(dim):
    # a lattice with radii at lattice distances (many pairs at r = R_i up to rounding): the
    # per-column trimming of the scanned cells must keep every pair that the final test
    # r^2 < R_i^2 keeps, compared with an all-pairs search in the same arithmetic
    per_side = 12
    a = 1.0 / per_side
    axes = np.meshgrid(*[np.arange(per_side) * a] * dim, indexing="ij")
    pos = jnp.asarray(np.stack([x.ravel() for x in axes], 1), jnp.float32)
    n = pos.shape[0]
    shells = np.sqrt(np.array([2.0, 3.0, 4.0, 5.0]))
    radius = jnp.asarray(a * shells[np.arange(n) % len(shells)], jnp.float32)
    grid = cell_search.plan_grid(pos, radius, 1.0)
    res = jax.jit(cell_search.search, static_argnames="grid")(pos, radius, grid)
    assert not bool(res.overflow(grid))
    d = minimum_image(pos[:, None, :] - pos[None, :, :], 1.0)
    r2 = np.asarray(sum(d[..., k] ** 2 for k in range(dim)))
    own = (r2 < np.asarray(radius * radius)[:, None]) & ~np.eye(n, dtype=bool)
    listed = _listed(res, n)
    assert int(np.sum(listed > 1)) == 0
    np.testing.assert_array_equal(listed.astype(bool), own | own.T)


def test_overflow_of_each_buffer_is_reported():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0.0, 1.0, (800, 2))
    radius = 0.05 * rng.uniform(0.8, 1.2, 800)  # unequal: some pairs are one-sided
    grid = cell_search.plan_grid(pos, radius, 1.0)
    search = jax.jit(cell_search.search, static_argnames="grid")
    for field in ("cand_cap", "pair_cap", "extra_cap"):
        small = grid.__class__(**{**grid.__dict__, field: 1})
        assert bool(search(jnp.asarray(pos), jnp.asarray(radius), small).overflow(small))
    wider = jnp.asarray(radius).at[0].set(0.3)  # a stencil wider than the grid compiled
    assert bool(search(jnp.asarray(pos), wider, grid).overflow(grid))


def _missing(pairs, pos, support, box):
    """(pairs within max of the supports by all-pairs search, of them those not listed)."""
    real = _all_pairs(pos, support, box)
    idx, mask = (np.asarray(a) for a in pairs.padded())
    rows = np.broadcast_to(np.arange(len(pos))[:, None], idx.shape)
    listed = np.zeros_like(real)
    listed[rows[mask], idx[mask]] = True
    return int(real.sum()), int((real & ~listed).sum())


@pytest.mark.parametrize(
    ("dim", "per_side", "lam"),
    [
        (2, 20, 1.0),
        pytest.param(2, 20, 1.5, marks=pytest.mark.slow),
        pytest.param(3, 9, 1.0, marks=pytest.mark.slow),
    ],
    ids=["2d", "2d-coh", "3d"],
)
def test_run_lists_every_pair_after_rebuilds_and_re_compactions(dim, per_side, lam):
    cfg = Config(
        dim=dim,
        n_ngb=30 if dim == 2 else 40,
        T0=0.8,
        thermostat=True,
        dt_max=5e-4,
        cohesion_range=lam,
    )
    sim, carry = setup_system(cfg, per_side, T=0.8, vel_amp=0.4, jitter=0.3)
    chunk = jax.jit(lambda c, p: sim.run_steps(c, p, 10))
    seen = []
    for _ in range(4):
        carry = chunk(carry, cfg.params())
        pos, h = np.asarray(carry.state.pos), np.asarray(carry.state.h)
        seen.append(_missing(carry.nbrs.hydro, pos, h, cfg.box))  # the h solve and hydro pass
        seen.append(_missing(carry.nbrs.pairs, pos, lam * h, cfg.box))  # cohesion: support λ h
    assert int(carry.status.code) == 0 and not bool(carry.nbrs.overflow)
    # the lists really changed: cell searches (and in 2D re-compactions) along the way
    assert int(carry.nbrs.n_rebuilds) >= 1
    assert dim == 3 or int(carry.nbrs.n_compactions) >= 1
    assert all(real > 10 * sim.n and missing == 0 for real, missing in seen)
