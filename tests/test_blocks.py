"""Count-sorted row blocks of the neighbour list: same physics as one padded block, fewer slots.

The configuration is a liquid slab (rho = 1.45) in its vapour (rho = 0.1) at T = 0.8, close to
coexistence: vapour particles next to the slab reach ~4x more neighbours than liquid ones.
"""

import dataclasses

import numpy as np
import pytest
from jax.tree_util import tree_leaves as leaves

import jaxsph
from jaxsph.config import Config
from jaxsph.drivers import run
from jaxsph.io import save_checkpoint
from jaxsph.neighbours.lists import NeighbourBuilder, NeighbourSpec, plan_blocks
from jaxsph.neighbours.pairs import Block, PairList
from jaxsph.physics import density, forces
from jaxsph.scenes.lattice import slab

CFG = Config(dim=2, n_ngb=30, T0=0.8, thermostat=True, dt_max=2e-3, neighbour_blocks=3)


def _fits(layout, counts):
    """Do sorted ``counts`` assigned by rank fit every block of ``layout``?"""
    c, start = np.sort(counts), 0
    for rows, width in layout:
        if c[start + rows - 1] > width:
            return False
        start += rows
    return True


def test_plan_of_a_liquid_and_its_vapour():
    counts = np.array([40] * 900 + [400] * 100)
    # widths ceil(1.15 c) + 4; ceil(1.15 * 100) + 4 = 119 rows above the boundary
    assert plan_blocks(counts, 1, 1.15) == (464, ())
    assert plan_blocks(counts, 3, 1.15) == (464, ((881, 50),))
    # a homogeneous spread saves < 10 % with a second block: one block
    homogeneous = np.random.default_rng(0).integers(60, 91, 1000)
    assert plan_blocks(homogeneous, 3, 1.15)[1] == ()
    # the driver's blind regrowth: 1.25x the widths and 1.25x the 119 rows above the boundary
    spec = NeighbourSpec(box=1.0, skin=0.01, margin=0.04, k_max=464, blocks=[[881, 50]])
    assert spec.widened(1.25, 1000).layout(1000) == ((851, 63), (149, 580))


def test_plan_headroom_in_counts_and_in_rows():
    rng = np.random.default_rng(1)
    counts = np.sort(np.concatenate([rng.integers(30, 60, 1500), rng.integers(300, 900, 500)]))
    k_max, blocks = plan_blocks(counts, 3, 1.15)
    layout = (*blocks, (counts.size - sum(r for r, _ in blocks), k_max))
    assert len(layout) == 3 and sum(r * k for r, k in layout) < 0.5 * counts.size * k_max
    # every count may grow by the multiplier: order statistics are monotone, so each rank stays
    # below its block width
    assert _fits(layout, np.floor(counts * 1.15).astype(int))
    # rows: above each boundary there is room for >= 15 % + 4 more particles wider than the
    # block below it; particles that turn wide take that room at every boundary they cross
    above = counts.size - np.cumsum([r for r, _ in layout])[:-1]
    n_wide = np.array([np.sum(counts > k) for _, k in layout[:-1]])
    spare = int(np.min(above - n_wide))
    assert np.all(above - n_wide >= 0.15 * n_wide + 4)
    shifted = counts.copy()
    shifted[:spare] = k_max  # that many liquid particles evaporating still fit ...
    assert _fits(layout, shifted)
    shifted[: spare + 1] = k_max  # ... one more spills into a narrower block, which overflows
    assert not _fits(layout, shifted)


def test_row_quantum_splits_every_block_evenly_and_keeps_every_fit():
    # A run sharded over D devices needs block row counts that D divides: the narrow blocks
    # give their remainder rows to the next, wider block, so every rank keeps a width at least
    # its own and any counts that fit the plain layout fit the rounded one.
    rng = np.random.default_rng(2)
    counts = np.sort(np.concatenate([rng.integers(30, 60, 1500), rng.integers(300, 900, 500)]))
    k_max, blocks = plan_blocks(counts, 3, 1.15)
    spec = NeighbourSpec(box=1.0, skin=0.01, margin=0.04, k_max=k_max, blocks=blocks)
    plain = spec.layout(counts.size)
    for d in (2, 4, 5, 8):
        rounded = dataclasses.replace(spec, row_quantum=d).layout(counts.size)
        assert [k for _, k in rounded] == [k for _, k in plain]
        assert sum(r for r, _ in rounded) == counts.size
        assert all(r % d == 0 for r, _ in rounded)  # 2000 is a multiple of each d
        assert _fits(rounded, np.floor(counts * 1.15).astype(int))
        width = np.repeat([k for _, k in plain], [r for r, _ in plain])
        width_d = np.repeat([k for _, k in rounded], [r for r, _ in rounded])
        assert np.all(width_d >= width) and np.sum(width_d - width) > 0
    assert dataclasses.replace(spec, row_quantum=1).layout(counts.size) == plain


@pytest.fixture(scope="module")
def two_phase():
    pos = slab(1000, 2)
    sim, carry = jaxsph.setup(CFG, pos, 0.5 / len(pos), T=0.8)
    return sim, carry


def test_blocks_partition_the_single_padded_list(two_phase):
    sim, carry = two_phase
    n, nbrs = sim.n, carry.nbrs
    blocks = nbrs.pairs.blocks
    assert len(blocks) >= 2  # the slab really is planned into blocks
    rows = np.concatenate([np.asarray(b.rows) for b in blocks])
    np.testing.assert_array_equal(np.sort(rows), np.arange(n))
    # listed slots: the liquid rows are ~3x narrower than the vapour rows next to the slab
    assert sim.spec.slots(n) < 0.6 * n * sim.spec.k_max
    # the one-block list of the same big list holds exactly the same pairs in the same order
    single = NeighbourBuilder(sim.spec.grown(blocks=()), n, 2)
    one = single.compact(nbrs.big, carry.state.pos, nbrs.h_ref).pairs.blocks[0]
    idx, mask = nbrs.pairs.padded()
    np.testing.assert_array_equal(np.asarray(idx), np.asarray(one.idx))
    np.testing.assert_array_equal(np.asarray(mask), np.asarray(one.mask))


def _close(a, b):
    # same pair terms summed in the same order, only the padding length differs: roundoff of
    # O(K) float64 terms ~ 1e-16 sqrt(K), relative to the field's scale
    a, b = np.asarray(a), np.asarray(b)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.max(np.abs(a)))


def test_blocked_passes_equal_one_padded_block(two_phase):
    sim, carry = two_phase
    s, pairs = carry.state, carry.nbrs.pairs
    one = PairList((Block(None, pairs.padded()[0]),), None)
    rng = np.random.default_rng(4)
    # h solve from a perturbed start: 60 Newton iterations over every block
    h0 = s.h * (1 + 0.05 * rng.uniform(-1, 1, sim.n))
    cap = carry.nbrs.h_ref * (1 + sim.spec.margin)
    solved = [
        density.solve_h(s.pos, s.mass, h0, p, CFG.box, CFG.n_ngb, CFG, cap, 60, 20)
        for p in (one, pairs)
    ]
    assert float(np.max(solved[1].residual)) < 1e-6  # converged
    for a, b in zip(*solved, strict=True):
        _close(a, b)
    # hydro pass with viscosity and conduction, random velocities, a rough temperature
    vel = rng.normal(0, 0.3, s.vel.shape)
    T = s.T * (1 + 0.2 * rng.uniform(-1, 1, sim.n))
    args = (s.pos, vel, s.mass, s.h, s.rho, s.f, T, s.P, s.c, CFG.box, CFG.params())
    terms = {"use_viscosity": True, "use_conduction": True}
    rates = [forces.all_rates(p, *args, **terms) for p in (one, pairs)]
    for a, b in zip(*rates, strict=True):
        _close(a, b)
    assert float(np.max(np.abs(rates[1].dudt_cond))) > 0
    cond = [forces.all_conduction(p, s.pos, s.mass, s.h, T, s.rho, 1.0, 0.01) for p in (one, pairs)]
    _close(*cond)
    _close(cond[0], rates[0].dudt_cond)


def test_passes_swept_in_pieces_equal_whole_blocks(two_phase, monkeypatch):
    """Blocks of more than ROW_CHUNK rows are swept ROW_CHUNK rows at a time, the last piece
    overlapping the one before it: the same per-row arithmetic, and the same gradient."""
    import jax

    from jaxsph.neighbours import pairs as pair_loops

    sim, carry = two_phase
    s, pairs = carry.state, carry.nbrs.pairs
    cap = carry.nbrs.h_ref * (1 + sim.spec.margin)
    args = (s.pos, s.vel, s.mass, s.h, s.rho, s.f, s.T, s.P, s.c, CFG.box, CFG.params())
    n_ngb = jax.numpy.asarray(float(CFG.n_ngb))  # a float: differentiable like the engine's

    def evaluate(pos):
        d = density.solve_h(pos, s.mass, s.h, pairs, CFG.box, n_ngb, CFG, cap, 4, 0)
        rates = forces.all_rates(pairs, pos, *args[1:], use_viscosity=True, use_conduction=True)
        return d, rates

    def observable(pos):
        d, rates = evaluate(pos)
        return jax.numpy.sum(d.rho**2) + jax.numpy.sum(rates.dudt)

    whole = evaluate(s.pos), jax.grad(observable)(s.pos)
    rows = max(b.idx.shape[0] for b in pairs.blocks)
    monkeypatch.setattr(pair_loops, "ROW_CHUNK", 96)  # 96 does not divide the block sizes
    assert rows > 96 and any(b.idx.shape[0] % 96 for b in pairs.blocks)
    pieces = evaluate(s.pos), jax.grad(observable)(s.pos)
    for a, b in zip(leaves(whole), leaves(pieces), strict=True):
        _close(a, b)


@pytest.mark.parametrize(
    "trouble",
    [
        pytest.param("narrow", marks=pytest.mark.slow),
        pytest.param("few-wide-rows", marks=pytest.mark.slow),
    ],
)
def test_too_small_blocks_are_redone_to_the_ample_run(trouble, two_phase):
    sim, carry = two_phase
    (rows, width), *rest = sim.spec.blocks
    if trouble == "narrow":  # the liquid rows cannot hold their neighbours
        blocks = ((rows, 12), *rest)
    else:  # too few wide rows: vapour particles spill into the narrow block
        blocks = ((sim.n - sum(r for r, _ in rest) - 4, width), *rest)
    small = jaxsph.Simulation(CFG, sim.spec.grown(blocks=blocks), sim.n)
    small_carry = carry._replace(nbrs=small.fresh_neighbours(carry.state))
    assert bool(small_carry.nbrs.overflow)  # really too small
    sim_a, ample = jaxsph.advance(sim, carry, 0.01)
    sim_s, redone = jaxsph.advance(small, small_carry, 0.01)
    assert int(redone.state.step) == int(ample.state.step) > 10
    assert sim_s.spec.slots(sim.n) < 0.6 * sim.n * sim_s.spec.k_max  # re-planned, not padded
    # the redo loses no pair: equal to the ample run up to roundoff (1e-12 on O(1) fields)
    for a, b in zip(leaves(ample.state), leaves(redone.state), strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=0, atol=1e-12)


def test_blocked_list_survives_a_checkpoint(two_phase, tmp_path):
    sim, carry = two_phase
    path = save_checkpoint(
        tmp_path / "checkpoint.hdf5",
        state=carry,
        step=0,
        key=np.zeros(2, np.uint32),
        capacity=run.capacity(sim, carry),
        config={"scene": "slab", "parameters": {"dtype": "float64"}},
        extra={"output_index": 0},
    )
    meta = run.read_checkpoint_meta(path)
    new_sim, new_carry, _ = run.restore(path, meta, CFG, np.float64)
    assert new_sim.spec == sim.spec and hash(new_sim.spec) == hash(sim.spec)
    for a, b in zip(carry.nbrs.pairs.blocks, new_carry.nbrs.pairs.blocks, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
