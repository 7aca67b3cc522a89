"""A run started with too small a neighbour capacity is redone, losing nothing."""

import numpy as np
from jax.tree_util import tree_leaves as leaves

from jaxsph import integrate
from jaxsph.config import Config

from ._systems import setup_system


def test_small_capacity_run_equals_ample_capacity_run():
    cfg = Config(dim=2, n_ngb=30, T0=0.8, thermostat=True, dt_max=5e-4)
    sim, carry = setup_system(cfg, 20, T=0.8, vel_amp=0.2, jitter=0.3)
    small = integrate.Simulation(cfg, sim.spec.grown(k_max=12), sim.n)
    small_carry = carry._replace(nbrs=small.fresh_neighbours(carry.state))
    assert bool(small_carry.nbrs.overflow)  # really too small
    sim_a, ample = integrate.advance(sim, carry, 0.02)
    sim_s, redone = integrate.advance(small, small_carry, 0.02)
    assert sim_s.spec.k_max >= sim.spec.k_max - 4  # it grew
    for a, b in zip(leaves(ample.state), leaves(redone.state), strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=0, atol=1e-12)
