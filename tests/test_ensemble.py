"""vmap ensembles: every member equals its unbatched run; branches stay branches; overflow."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import Config, ConfigError
from jaxsph.engine import ensemble
from jaxsph.scenes.lattice import lattice

CFG = Config(dim=2, n_ngb=20, T0=0.8, thermostat=True, dt_max=1e-3)
T_END = 0.03


def _pos(seed):
    return lattice(12, 2, jitter=0.25, seed=seed)


def _single(cfg, pos, T, params=None):
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / len(pos), T=T, params=params)
    return jaxsph.advance(sim, carry, T_END, params=params)[1]


def _close(member, single):
    """Members and single runs agree to rounding: 1e-10 (float64 sums of ~20 terms in the same
    order, carried over 30 adaptive steps; we measure ~4e-15)."""
    for name in ("pos", "vel", "u", "rho", "h"):
        a, b = np.asarray(getattr(member.state, name)), np.asarray(getattr(single.state, name))
        assert np.max(np.abs(a - b)) <= 1e-10 * max(1.0, np.max(np.abs(b))), name
    assert int(member.state.step) == int(single.state.step)
    assert float(member.state.time) == pytest.approx(float(single.state.time), abs=1e-14)


def test_batch_over_alpha_and_T0_equals_its_members():
    """T0 given once: each member starts at its own T0 and is thermostatted to it. Each
    single run takes the member's values as ``params=`` on the one configuration, so the
    single and batched paths take their parameters the same way."""
    alphas, T0s = [0.5, 1.0, 2.0], [0.7, 0.8, 0.95]
    pos = _pos(3)
    params = ensemble.ensemble_params(CFG, 3, alpha=alphas, T0=T0s)
    ens, carry = ensemble.setup_ensemble(CFG, pos, 0.5 / len(pos), params=params)
    ens, out = ensemble.advance_ensemble(ens, carry, T_END)
    for b in range(3):
        single = _single(CFG, pos, T0s[b], ensemble.member(params, b))
        _close(ensemble.member(out, b), single)
        # a member rebuilds its list exactly when it alone would (no select-forced rebuilds)
        assert int(out.nbrs.n_rebuilds[b]) == int(single.nbrs.n_rebuilds)
        # and started at its own T0: u = k_B T0 - a rho with its SPH density (paper Eq. 12)
        s0 = ensemble.member(carry, b).state
        np.testing.assert_allclose(s0.u, T0s[b] - 2.0 * s0.rho, rtol=0, atol=1e-12)
    assert int(out.status.code.max()) == 0
    with pytest.raises(TypeError, match="params="):
        ensemble.advance_ensemble(ens, carry, params)  # parameters where the time goes


@pytest.mark.slow  # 40 s; the single-run redo is tests/test_overflow.py
def test_batch_over_initial_states_survives_an_overflow():
    """Members on different glasses (static conduction: the cheapest step to compile); a
    deliberately narrow common list overflows, the chunk is redone with a larger spec for all,
    and every member still equals its own run."""
    cfg = Config(dim=2, n_ngb=20, fixed_particles=True, dt_max=2e-3)
    pos = np.stack([_pos(s) for s in (1, 2)])
    u = 0.9 + 0.2 * (pos[:, :, 0] < 0.5)
    mass = 0.5 / pos.shape[1]
    ens, carry = ensemble.setup_ensemble(cfg, pos, mass, u=u)
    small = ensemble.Ensemble(cfg, ens.spec.grown(k_max=8, blocks=()), ens.n, 2)
    carry = carry._replace(nbrs=small.fresh_neighbours(carry))
    assert bool(np.any(np.asarray(jaxsph.engine.step.neighbour_trouble(carry.nbrs))))
    grown, out = ensemble.advance_ensemble(small, carry, 0.1)
    assert grown.spec.k_max > 8
    for b in range(2):
        sim, single = jaxsph.setup(cfg, pos[b], mass, u=u[b])
        _close(ensemble.member(out, b), jaxsph.advance(sim, single, 0.1)[1])


def test_batched_branches_are_conds_not_selects():
    """Under vmap the rebuild and the full h solve stay behind a cond on 'any member'."""
    pos = _pos(3)
    ens, carry = ensemble.setup_ensemble(CFG, pos, 0.5 / len(pos), size=2, T=0.8)
    params = ensemble.ensemble_params(CFG, 2)
    jaxpr = str(jax.make_jaxpr(lambda c, p: ens.run_steps(c, p, 1))(carry, params))
    assert "reduce_or" in jaxpr and "reduce_and" in jaxpr  # any/all-member predicates
    assert jaxpr.count("cond[") >= 6


def test_gradient_of_each_member_equals_the_single_gradient():
    """d/dκ of a batched static conduction run (the cheapest step to differentiate) equals
    each member's own reverse-mode gradient to 1e-10."""
    pos = _pos(3)
    u = 0.9 + 0.2 * (pos[:, 0] < 0.5)
    cfg = Config(dim=2, n_ngb=20, fixed_particles=True, fixed_dt=True, dt_max=1e-3)
    ens, carry = ensemble.setup_ensemble(cfg, pos, 0.5 / len(pos), size=2, u=u)
    kappas = jnp.asarray([0.005, 0.02])

    def batched(k):
        params = ensemble.ensemble_params(cfg, 2, kappa=k)
        return jnp.sum(jnp.var(ens.run_steps(carry, params, 20).state.T, axis=1))

    sim, single = jaxsph.setup(cfg, pos, 0.5 / len(pos), u=u)

    def alone(k):
        return jnp.var(sim.run_steps(single, cfg.params()._replace(kappa=k), 20).state.T)

    g = jax.grad(batched)(kappas)
    for b in range(2):
        assert float(g[b]) == pytest.approx(float(jax.grad(alone)(kappas[b])), rel=1e-10)
    assert float(g[0]) < 0  # conduction smooths T: a real, non-zero gradient


def test_check_takes_a_batched_carry_and_names_the_failing_member():
    """``check`` of a batch: each member is checked in turn and the error names the member.
    Two unbatched runs of the same static conduction system are stacked as a batch: one
    healthy, one whose κ (1e4 times larger) puts the fixed Δt (1e-3) far above the explicit
    conduction limit, which stops it at step 1."""
    pos = _pos(3)
    u = 0.9 + 0.2 * (pos[:, 0] < 0.5)
    cfg = Config(dim=2, n_ngb=20, fixed_particles=True, fixed_dt=True, dt_max=1e-3, kappa=0.01)
    sim, start = jaxsph.setup(cfg, pos, 0.5 / len(pos), u=u)
    ok = sim.run_steps(start, cfg.params(), 5)
    bad = sim.run_steps(start, cfg.params()._replace(kappa=jnp.asarray(100.0)), 5)
    stack = functools.partial(jax.tree.map, lambda *xs: jnp.stack(xs))
    assert jaxsph.check(stack(ok, ok), 5, start=stack(start, start)) is not None
    with pytest.raises(jaxsph.SimulationError, match="^member 1: run stopped at step 1"):
        jaxsph.check(stack(ok, bad))
    with pytest.raises(jaxsph.SimulationError, match="^member 0: rollout took 5 of 6 steps"):
        jaxsph.check(stack(ok, ok), 6, start=stack(start, start))


def test_bad_ensembles_are_refused_in_one_line():
    pos = _pos(3)
    with pytest.raises(ConfigError, match="member count"):
        ensemble.setup_ensemble(CFG, pos, 0.5 / len(pos), T=0.8)
    with pytest.raises(ConfigError, match="3 values for an ensemble of 2"):
        ensemble.ensemble_params(CFG, 2, alpha=[1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="invalid ensemble parameter 'viscosity'"):
        ensemble.ensemble_params(CFG, 2, viscosity=[1.0, 2.0])


def test_own_dt_max_from_the_first_step_on_both_paths():
    """Δt_max has one source, ``params``: a member or a rollout with its own dt_max takes its
    first step at that value, not at the set-up's ``cfg.dt_max`` (static conduction, fixed
    steps: after 5 steps t = 5 dt_max to rounding), and each member equals the single run set
    up with that dt_max to 1e-12."""
    cfg = Config(dim=2, n_ngb=20, fixed_particles=True, fixed_dt=True, dt_max=1e-3)
    pos = _pos(3)
    u = 0.9 + 0.2 * (pos[:, 0] < 0.5)
    dts = [1e-3, 4e-4]
    ens, carry = ensemble.setup_ensemble(cfg, pos, 0.5 / len(pos), size=2, u=u)
    out = ens.run_steps(carry, ensemble.ensemble_params(cfg, 2, dt_max=dts), 5)
    assert np.asarray(out.state.time) == pytest.approx([5e-3, 2e-3], abs=1e-15)
    sim, single = jaxsph.setup(cfg, pos, 0.5 / len(pos), u=u)
    params = cfg.params()._replace(dt_max=jnp.asarray(dts[1]))
    rolled = jaxsph.rollout(sim, single, params, 5, levels=0)
    assert float(rolled.state.time) == pytest.approx(2e-3, abs=1e-15)
    own = cfg.replace(dt_max=dts[1])
    sim_own, start_own = jaxsph.setup(own, pos, 0.5 / len(pos), u=u)
    alone = sim_own.run_steps(start_own, own.params(), 5)
    leaves = jax.tree_util.tree_leaves
    for got in (ensemble.member(out, 1), rolled):
        for a, b in zip(leaves(got.state), leaves(alone.state), strict=True):
            assert np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))) <= 1e-12
