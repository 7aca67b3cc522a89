"""One-level lists filled straight from the cell search (jaxsph/neighbours/cell_fill.py).

Checked against a brute-force all-pairs search: every row holds exactly the particles with
r_ij < max(K_i, K_j) (K: the list's keep radius), in two phases whose radii differ by 2.7x, in
2D and 3D, with one or several row blocks and with the cohesion option's second (short) list.
Then a whole run: one level equals the two-level scheme (the same pairs interact).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.neighbours.cell_fill import fill_lists, list_counts
from jaxsph.neighbours.cell_search import plan_grid
from jaxsph.neighbours.lists import NeighbourSpec, plan_blocks


def _brute(pos, radius, box):
    """Per row, the sorted particles with r_ij < max(R_i, R_j) (minimum image), j != i."""
    d = pos[:, None, :] - pos[None, :, :]
    d -= box * np.round(d / box)
    r = np.sqrt((d * d).sum(-1))
    reach = np.maximum(radius[:, None], radius[None, :])
    hit = (r < reach) & ~np.eye(len(pos), dtype=bool)
    return [np.flatnonzero(row) for row in hit]


def _rows(pairs, n):
    """Per particle, the sorted neighbour indices of a PairList."""
    out = [None] * n
    for b in pairs.blocks:
        rows = np.arange(n) if b.rows is None else np.asarray(b.rows)
        idx, mask = np.asarray(b.idx), np.asarray(b.mask)
        for r, i, m in zip(rows, idx, mask, strict=True):
            out[r] = np.sort(i[m])
    return out


@pytest.mark.parametrize("dim, reach", [(2, 1.0), (3, 1.5)])
def test_fill_holds_exactly_the_pairs_within_the_larger_radius(dim, reach):
    rng = np.random.default_rng(dim)
    n, box = 1200, 1.0
    pos = jnp.asarray(rng.random((n, dim)))
    # a "liquid" half with small h, a "vapour" half with h 2.7 times larger
    h = jnp.where(pos[:, 0] < 0.5, 0.05, 0.135) * (1.0 + 0.2 * jnp.asarray(rng.random(n)))
    if dim == 2:
        h = 0.6 * h
    spec = NeighbourSpec(box=box, skin=0.01, margin=0.1, k_max=8, reach=reach)
    radius = spec.radius(h)
    grid = plan_grid(pos, radius, box)
    keep = spec.keep_radii(h)
    _, counts, stats = jax.jit(list_counts, static_argnames="grid")(pos, radius, keep, grid)
    counts = np.sort(np.asarray(counts), axis=1)
    layouts = tuple(plan_blocks(c, 4, 1.15) for c in counts)
    layouts = tuple(((*blocks, (n - sum(r for r, _ in blocks), k)) for k, blocks in layouts))
    assert len(layouts[0]) > 1  # several row blocks are exercised
    lists, _ = jax.jit(fill_lists, static_argnums=(3, 4))(pos, radius, keep, grid, layouts)
    want = [_brute(np.asarray(pos), np.asarray(radius), box)]
    if spec.split:
        want.append(_brute(np.asarray(pos), np.asarray(keep[0]), box))
    assert len(lists) == len(want) == (2 if reach > 1 else 1)
    for (pairs, ranked, over), rows in zip(lists, want, strict=True):
        assert not bool(over)
        got = _rows(pairs, n)
        assert all(np.array_equal(g, w) for g, w in zip(got, rows, strict=True))
        np.testing.assert_array_equal(ranked, np.sort([len(w) for w in rows]))


def test_a_too_narrow_block_is_flagged():
    rng = np.random.default_rng(0)
    n, box = 600, 1.0
    pos = jnp.asarray(rng.random((n, 2)))
    radius = jnp.full((n,), 0.05)
    grid = plan_grid(pos, radius, box)
    _, counts, _ = list_counts(pos, radius, (), grid)
    width = int(np.max(counts)) - 1  # one slot short for the fullest row
    (entry,), _ = fill_lists(pos, radius, (), grid, (((n, width),),))
    assert bool(entry[2])


@pytest.fixture(scope="module")
def slab_runs():
    out = {}
    for skin in (0.03, None):
        sim, carry = jaxsph.setup_scene("slab", dim=2, n=800, n_ngb=30, compact_skin=skin)
        sim, carry = jaxsph.advance(sim, carry, 0.1)
        out[skin] = (sim, carry)
    return out


@pytest.mark.slow  # two slab runs, ~2 min
def test_one_level_run_equals_the_two_level_run(slab_runs):
    (sim2, two), (sim1, one) = slab_runs[0.03], slab_runs[None]
    assert sim2.spec.two_level and not sim1.spec.two_level
    assert int(one.nbrs.n_compactions) == 0 and int(one.nbrs.n_rebuilds) > 0
    assert int(one.state.step) == int(two.state.step)
    # the lists differ only by pairs beyond every support (zero kernel weight), so the runs
    # differ by the order of summation: 2e-13 relative was measured after 469 steps
    for field in ("pos", "vel", "h", "rho", "u"):
        a, b = np.asarray(getattr(one.state, field)), np.asarray(getattr(two.state, field))
        assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(b)), field
