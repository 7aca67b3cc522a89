"""Two-level neighbour lists: the row-block list re-compacted from a standing big list.

Same physics as the one-level list (only the order of summation changes), re-compactions
between the cell searches, and never a pair within max(h_i, h_j) missing from the list.
"""

import jax
import numpy as np
import pytest
from jax.tree_util import tree_leaves as leaves

from jaxsph.config import Config, ConfigError
from jaxsph.neighbours.lists import minimum_image

from ._systems import setup_system

CFG = Config(dim=2, n_ngb=30, T0=0.8, thermostat=True, dt_max=5e-4)
STEPS, CHUNKS = 8, 5  # 40 steps, the list checked after every chunk of 8


def _system(compact_skin):
    return setup_system(CFG.replace(compact_skin=compact_skin), 20, T=0.8, vel_amp=0.2, jitter=0.3)


def _missing_pairs(carry, box):
    """(pairs i != j within max(h_i, h_j) by all-pairs search, of them those not listed)."""
    s = carry.state
    pos, h = np.asarray(s.pos), np.asarray(s.h)
    d = minimum_image(pos[:, None, :] - pos[None, :, :], box)
    r = np.sqrt(np.sum(np.asarray(d) ** 2, axis=2))
    real = (r < np.maximum(h[:, None], h[None, :])) & ~np.eye(len(pos), dtype=bool)
    idx, mask = (np.asarray(a) for a in carry.nbrs.pairs.padded())
    listed = np.zeros_like(real)
    rows = np.broadcast_to(np.arange(len(pos))[:, None], idx.shape)
    listed[rows[mask], idx[mask]] = True
    return int(real.sum()), int((real & ~listed).sum())


@pytest.fixture(scope="module")
def runs():
    """{compact_skin: (sim, [carry after each chunk])}: one level, and two with the default."""
    out = {}
    for skin in (None, 0.03):
        sim, carry = _system(skin)
        chunk = jax.jit(lambda c, p, sim=sim: sim.run_steps(c, p, STEPS))
        carries = [carry]
        for _ in range(CHUNKS):
            carries.append(chunk(carries[-1], CFG.params()))
        out[skin] = (sim, carries)
    return out


@pytest.mark.slow  # ~37 s with its runs; the lists themselves are checked in test_cell_search.py
def test_two_level_list_gives_the_one_level_physics(runs):
    # the pairs beyond the support add exactly zero: only the order of summation differs
    _, one = runs[None]
    sim, two = runs[0.03]
    assert sim.spec.compact_skin < sim.spec.skin
    assert int(two[-1].nbrs.n_compactions) > 0  # the lists really differed along the way
    for a, b in zip(leaves(one[-1].state), leaves(two[-1].state), strict=True):
        a, b = np.asarray(a), np.asarray(b)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * max(np.max(np.abs(a)), 1e-300))
    assert int(one[-1].nbrs.n_compactions) == 0  # one level: only rebuilds
    assert int(one[-1].nbrs.n_rebuilds) >= 1


def test_re_compactions_without_rebuilds_keep_every_real_pair(runs):
    sim, carries = runs[0.03]
    end = carries[-1].nbrs
    # the big list's skin (0.1 h) less the compact one (0.03 h) lasts most of the 40 steps
    assert int(end.n_rebuilds) <= 1 and int(end.n_compactions) >= 3
    assert not bool(end.overflow) and not bool(end.cutoff_short)
    for carry in carries:  # the start and after every chunk: exactly every pair is listed
        real, missing = _missing_pairs(carry, CFG.box)
        assert real > 10 * sim.n and missing == 0
    # the tight list is shorter than the one-level one
    assert sim.spec.slots(sim.n) < runs[None][0].spec.slots(sim.n)


def test_decision_between_keep_re_compact_and_rebuild(runs):
    sim, carries = runs[0.03]
    spec, nbrs = sim.spec, carries[0].nbrs
    pos, h = nbrs.ref_pos, nbrs.h_ref
    due = jax.jit(sim.builder.due)

    def moved(d):  # particles 0 and 1 moved by d in x (a pair may close by 2 d)
        return pos.at[:2, 0].add(d) % CFG.box

    room = spec.skin - spec.compact_skin  # travel the big list allows (less 1e-5 R)
    assert room > spec.compact_skin
    cases = {
        0.4 * spec.compact_skin: (False, False),  # 2 d <= compact skin: keep
        0.6 * spec.compact_skin: (True, False),  # re-compact from the standing list
        0.51 * room: (False, True),  # the big list may miss a pair: rebuild
    }
    for d, want in cases.items():
        assert tuple(bool(x) for x in due(nbrs, moved(d), h)) == want
    grown = h.at[3].multiply(1 + 0.6 * spec.margin)  # an h grew by more than margin/2
    assert tuple(bool(x) for x in due(nbrs, pos, grown)) == (True, False)
    grown = h.at[3].multiply(1 + 1.01 * spec.margin)  # beyond what the big list was built for
    assert tuple(bool(x) for x in due(nbrs, pos, grown)) == (False, True)


def test_compact_skin_is_validated():
    with pytest.raises(ConfigError, match="compact_skin"):
        Config(skin=0.1, compact_skin=0.2).validate()
    with pytest.raises(ConfigError, match="compact_skin"):
        Config(compact_skin=0.0).validate()
    Config(compact_skin=None).validate()
