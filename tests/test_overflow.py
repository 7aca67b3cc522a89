"""A run started with too small a neighbour capacity is redone, losing nothing; the host
loop's growth limit and memory guard hold for single runs and ensembles alike."""

import numpy as np
import pytest
from jax.tree_util import tree_leaves as leaves

import jaxsph
from jaxsph.config import Config
from jaxsph.engine import errors
from jaxsph.scenes.lattice import lattice

from ._systems import setup_system


def test_small_capacity_run_equals_ample_capacity_run():
    cfg = Config(dim=2, n_ngb=30, T0=0.8, thermostat=True, dt_max=5e-4)
    sim, carry = setup_system(cfg, 20, T=0.8, vel_amp=0.2, jitter=0.3)
    small = jaxsph.Simulation(cfg, sim.spec.grown(k_max=12), sim.n)
    small_carry = carry._replace(nbrs=small.fresh_neighbours(carry.state))
    assert bool(small_carry.nbrs.overflow)  # really too small
    sim_a, ample = jaxsph.advance(sim, carry, 0.02)
    sim_s, redone = jaxsph.advance(small, small_carry, 0.02)
    assert sim_s.spec.k_max >= sim.spec.k_max - 4  # it grew
    for a, b in zip(leaves(ample.state), leaves(redone.state), strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=0, atol=1e-12)


def test_a_donating_run_equals_the_plain_run_through_a_redo():
    """``advance(..., donate=True)`` writes its lists over those of the carry it is given: it
    ends bitwise where the plain run ends (the same arithmetic, other buffers), through an
    overflow redo that rebuilds the lists from the chunk's start, and the given lists are
    gone while the given state stays readable."""
    cfg = Config(dim=2, n_ngb=30, T0=0.8, thermostat=True, dt_max=5e-4)
    sim, carry = setup_system(cfg, 20, T=0.8, vel_amp=0.2, jitter=0.3)
    small = jaxsph.Simulation(cfg, sim.spec.grown(k_max=12), sim.n)

    def start():
        return carry._replace(nbrs=small.fresh_neighbours(carry.state))

    sim_p, plain = jaxsph.advance(small, start(), 0.02)
    given = start()
    sim_d, donated = jaxsph.advance(small, given, 0.02, donate=True)
    assert sim_d.spec == sim_p.spec != small.spec  # both grew, alike
    assert all(x.is_deleted() for x in leaves(given.nbrs))
    assert not any(x.is_deleted() for x in leaves(given.state))
    for a, b in zip(leaves(plain), leaves(donated), strict=True):
        np.testing.assert_array_equal(np.asarray(b), np.asarray(a))
    # the set-up's own carry, whose lists share arrays with each other and with its state
    # (positions and h of reference): each shared array is passed once, copied
    _, plain = jaxsph.advance(sim, carry, 0.01)
    _, donated = jaxsph.advance(sim, carry, 0.01, donate=True)
    for a, b in zip(leaves(plain), leaves(donated), strict=True):
        np.testing.assert_array_equal(np.asarray(b), np.asarray(a))


# --- the host loop's guarantees, on the single-run and the ensemble path --------------------

STATIC = Config(dim=2, n_ngb=20, fixed_particles=True, dt_max=2e-3)


def _static_starts():
    """Two members on different glasses (static conduction: the cheapest step to compile),
    their single-run set-ups, and a deliberately narrow list (k_max = 8) for each path."""
    pos = np.stack([lattice(12, 2, jitter=0.25, seed=s) for s in (1, 2)])
    u = 0.9 + 0.2 * (pos[:, :, 0] < 0.5)
    mass = 0.5 / pos.shape[1]
    ens, carry = jaxsph.setup_ensemble(STATIC, pos, mass, u=u)
    narrow_ens = jaxsph.Ensemble(STATIC, ens.spec.grown(k_max=8, blocks=()), ens.n, 2)
    sim, single = jaxsph.setup(STATIC, pos[0], mass, u=u[0])
    narrow_sim = jaxsph.Simulation(STATIC, sim.spec.grown(k_max=8, blocks=()), sim.n)
    return (
        (narrow_sim, single._replace(nbrs=narrow_sim.fresh_neighbours(single.state))),
        (narrow_ens, carry._replace(nbrs=narrow_ens.fresh_neighbours(carry))),
    )


@pytest.mark.slow  # ~55 s: two growth loops to their limit
def test_max_grows_stops_both_paths_with_the_same_error():
    """``max_grows = 0``: the first overflow (at step 0, before any step is taken) stops the
    single run and the ensemble with NeighbourListError; one enlargement allowed, both finish
    (the narrow list needs exactly one)."""
    (sim, single), (ens, carry) = _static_starts()
    params = jaxsph.ensemble_params(STATIC, 2)
    with pytest.raises(jaxsph.NeighbourListError, match="after 0 enlargements") as one:
        jaxsph.advance(sim, single, 0.01, max_grows=0)
    with pytest.raises(jaxsph.NeighbourListError, match="ensemble member 0: .* after 0") as many:
        jaxsph.advance_ensemble(ens, carry, 0.01, params=params, max_grows=0)
    assert (one.value.step, many.value.step, many.value.member) == (0, 0, 0)
    grown, out = jaxsph.advance(sim, single, 0.01, max_grows=1)
    assert grown.spec.k_max > 8 and float(out.state.time) == pytest.approx(0.01, abs=1e-15)
    grown, out = jaxsph.advance_ensemble(ens, carry, 0.01, params=params, max_grows=1)
    assert grown.spec.k_max > 8 and np.allclose(np.asarray(out.state.time), 0.01, atol=1e-15)


@pytest.mark.slow  # two engines set up and grown: ~44 s on 2 loaded cores
def test_memory_guard_refuses_the_regrowth_on_both_paths():
    """The regrown lists are a fresh jax-md allocation: with a 1 kB limit the guard refuses
    it in one line on both paths (the start was allocated before the limit applied)."""
    (sim, single), (ens, carry) = _static_starts()
    tight = STATIC.replace(memory_limit_gb=1e-6)
    sim = jaxsph.Simulation(tight, sim.spec, sim.n)
    ens = jaxsph.Ensemble(tight, ens.spec, ens.n, 2)
    with pytest.raises(jaxsph.ConfigError, match="N = 144 needs about .*neighbour search"):
        jaxsph.advance(sim, single, 0.01)
    with pytest.raises(jaxsph.ConfigError, match="N = 144 needs about .*neighbour search"):
        jaxsph.advance_ensemble(ens, carry, 0.01, params=jaxsph.ensemble_params(tight, 2))


def test_a_failing_member_stops_both_paths_naming_it():
    """A forced step above the conduction limit (κ = 1: Δt_c = η_c ρ k_B h² / κ ~ 1e-3 here) is
    a real failure at step 1 on both paths: the single run raises SimulationError, the
    ensemble the same error naming member 1, whose own dt_max (5e-3) is the one that fails;
    member 0 (2e-4) alone runs through."""
    cfg = STATIC.replace(kappa=1.0, fixed_dt=True, dt_max=2e-4)
    pos = lattice(12, 2, jitter=0.25, seed=1)
    u = 0.9 + 0.2 * (pos[:, 0] < 0.5)
    mass = 0.5 / len(pos)
    sim, single = jaxsph.setup(cfg.replace(dt_max=5e-3), pos, mass, u=u)
    with pytest.raises(jaxsph.SimulationError, match="run stopped at step 1") as one:
        jaxsph.advance(sim, single, 0.01)
    ens, carry = jaxsph.setup_ensemble(cfg, pos, mass, size=2, u=u)
    params = jaxsph.ensemble_params(cfg, 2, dt_max=[2e-4, 5e-3])
    with pytest.raises(jaxsph.SimulationError, match="ensemble member 1: run stopped") as many:
        jaxsph.advance_ensemble(ens, carry, 0.01, params=params)
    # the same failure record on both paths (the overshoot, and what the step did with it)
    assert one.value.code == many.value.code and one.value.code & errors.DT_FORCED
    assert one.value.particles == many.value.particles
    assert (one.value.step, many.value.step, many.value.member) == (1, 1, 1)
    _, out = jaxsph.advance_ensemble(ens, carry, 0.01)
    assert np.asarray(out.state.step).tolist() == [50, 50]
