"""The cohesion option (``Config.cohesion_range``, jaxsph.physics.cohesion; Nugent & Posch 2000).

The force of the option is -grad of the energy: tests/test_force_gradient.py
(``test_cohesive_force_is_minus_energy_gradient``). Here: energy conservation of a run, the
default (λ = 1) compiling no cohesion pass and keeping its pytree, the split reducing to the
paper's equations at λ = 1, rho_bar on a uniform lattice, float32, ensembles and gradients.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import Config, ConfigError
from jaxsph.core.state import internal_energy_total, kinetic_energy
from jaxsph.engine import sizing
from jaxsph.engine.ensemble import Ensemble, ensemble_params
from jaxsph.neighbours.lists import minimum_image
from jaxsph.physics import cohesion, eos, forces
from jaxsph.scenes.lattice import lattice

from ._systems import setup_system

#: a 2D one-phase fluid (T = 1.3 > T_c) of 400 particles, N_ngb = 20: λ h = 0.25 < L / 2
N_SIDE, N_NGB, T_HOT, DT = 20, 20, 1.3, 5e-4

_SYSTEMS = {}


def _system(lam):
    """(sim, carry) of the jittered, moving one-phase fluid with cohesion_range ``lam``, set up
    once per module (λ = 1: a smaller copy for the structural checks)."""
    if lam not in _SYSTEMS:
        cfg = Config(dim=2, n_ngb=N_NGB, T0=T_HOT, cohesion_range=lam, fixed_dt=True, dt_max=DT)
        n_side = N_SIDE if lam != 1.0 else 12
        _SYSTEMS[lam] = setup_system(cfg, n_side, T=T_HOT, vel_amp=0.1, jitter=0.2)
    return _SYSTEMS[lam]


def _energy_error(sim, carry, dt, t_end=0.1, chunk=50):
    """Max relative error of sum m (v^2/2 + u) over a run to ``t_end`` at fixed ``dt`` (one
    compiled chunk for every dt), and the relative momentum error at the end."""
    params = sim.cfg.params()._replace(dt_max=jnp.asarray(dt))  # the first step's too
    s0 = carry.state
    E0 = float(kinetic_energy(s0) + internal_energy_total(s0))
    p0 = np.asarray(jnp.sum(s0.mass[:, None] * s0.vel, axis=0))
    err, target = 0.0, jnp.asarray(t_end)
    for _ in range(round(t_end / dt / chunk)):
        carry = sim.chunk_fn(chunk)(carry, params, target)
        assert int(carry.status.code) == 0 and not bool(
            jaxsph.engine.step.neighbour_trouble(carry.nbrs)
        )
        s = carry.state
        err = max(err, abs(float(kinetic_energy(s) + internal_energy_total(s)) - E0) / abs(E0))
    assert abs(float(s.time) - t_end) < 1e-12
    dp = np.abs(np.asarray(jnp.sum(s.mass[:, None] * s.vel, axis=0)) - p0)
    return err, float(dp.max()) / float(jnp.sum(s.mass * jnp.linalg.norm(s.vel, axis=1)))


@pytest.mark.slow  # ~57 s; the cohesive force = -grad E check (test_force_gradient.py) stays
def test_energy_is_conserved_to_second_order_with_cohesion():
    """λ = 2, viscosity and conduction on, no thermostat. tests/test_energy.py asks 1e-4 over
    500 steps and an error ratio 3..5 on halving Δt for λ = 1; measured here: 1.56e-4 at
    Δt = 5e-4 (200 steps) and 4.08e-5 at 2.5e-4 (400 steps), ratio 3.82 (λ = 1 on the same
    system: 3.04e-5, 7.84e-6, ratio 3.88)."""
    sim, carry = _system(2.0)
    err1, dp1 = _energy_error(sim, carry, DT)
    err2, dp2 = _energy_error(sim, carry, DT / 2)
    print(f"cohesion energy error {err1:.3g} (dt 5e-4), {err2:.3g} (2.5e-4), {err1 / err2:.3g}")
    assert err2 < 1e-4
    assert 3.0 < err1 / err2 < 5.0  # second order: the continuous equations conserve E
    assert max(dp1, dp2) < 1e-12  # pairwise antisymmetric, the long-range terms included


def test_default_compiles_no_cohesion_pass_and_keeps_its_pytree():
    """λ = 1 (the default) traces no long-range density pass (the jaxpr names the jitted
    ``_cohesive_sums`` when λ = 2, so the check cannot pass silently), holds no rho_coh leaf
    (its checkpoints are unchanged) and keeps the neighbour reach; an explicit 1.0 is the
    default configuration (the same compiled step)."""
    jaxprs = {}
    for lam in (1.0, 2.0):
        sim, carry = _system(lam)
        t = jnp.asarray(1.0, carry.state.time.dtype)
        jaxprs[lam] = str(jax.make_jaxpr(sim.step)(carry, sim.cfg.params(), t))
    assert "_cohesive_sums" in jaxprs[2.0]
    assert "_cohesive_sums" not in jaxprs[1.0]
    (sim1, carry1), (sim2, carry2) = _system(1.0), _system(2.0)
    assert carry1.state.rho_coh is None and carry2.state.rho_coh is not None
    assert len(jax.tree_util.tree_leaves(carry1.state)) == 19
    assert len(jax.tree_util.tree_leaves(carry2.state)) == 20
    assert sim1.spec.reach == 1.0 and sim2.spec.reach == 2.0
    assert Config(dim=2) == Config(dim=2, cohesion_range=1.0)
    assert hash(Config(dim=2)) == hash(Config(dim=2, cohesion_range=1.0))


def _listed(pairs, n):
    """[N, N] bool: the pairs (i, j) a PairList holds."""
    idx, mask = (np.asarray(a) for a in pairs.padded())
    out = np.zeros((n, n), bool)
    rows = np.broadcast_to(np.arange(n)[:, None], idx.shape)
    out[rows[mask], idx[mask]] = True
    return out


def test_short_list_for_the_hydro_passes():
    """With λ = 2 the h solve and the hydro pass use a short list of support h, the long-range
    pass the long one: after 100 steps with re-compactions each list holds every pair within
    its support (all-pairs search), the short one about 1/λ^d as many pairs (measured 0.237
    of the long list's in 2D, against (1.1 h + s_c)^2 / (2.2 h + s_c)^2 ~ 0.26), and the rates
    on it equal those of a hydro pass over the long list to rounding (pairs beyond h add
    exactly zero)."""
    sim, carry = _system(2.0)
    assert sim.spec.split
    carry = jax.jit(lambda c: sim.run_steps(c, sim.cfg.params(), 100))(carry)
    nbrs, s = carry.nbrs, carry.state
    assert int(nbrs.n_compactions) + int(nbrs.n_rebuilds) >= 2
    assert not bool(jaxsph.engine.step.neighbour_trouble(nbrs))
    pos, h, n = np.asarray(s.pos), np.asarray(s.h), sim.n
    d = np.asarray(minimum_image(pos[:, None, :] - pos[None, :, :], sim.cfg.box))
    r = np.sqrt(np.sum(d**2, axis=2))
    hij = np.maximum(h[:, None], h[None, :])
    other = ~np.eye(n, dtype=bool)
    short, long = _listed(nbrs.short, n), _listed(nbrs.pairs, n)
    assert not np.any((r < hij) & other & ~short)  # no pair within h missing
    assert not np.any((r < 2.0 * hij) & other & ~long)  # nor within λ h
    assert not np.any(short & ~long)
    ratio = short.sum() / long.sum()
    print(f"short/long listed pairs {ratio:.3f}, steps {int(s.step)}")
    assert ratio < 0.4
    # the rates: short list (the engine) against one long list for every pass
    p = sim.cfg.params()
    a = jaxsph.engine.step.initial_rates(sim.cfg, s, nbrs, p)
    b = jaxsph.engine.step.initial_rates(
        sim.cfg, s, nbrs._replace(short=None, short_counts=None), p
    )
    for x, y in ((a.acc, b.acc), (a.dudt, b.dudt), (a.drho_dt, b.drho_dt), (a.vsig, b.vsig)):
        assert float(jnp.max(jnp.abs(x - y))) < 1e-12 * float(jnp.max(jnp.abs(y)))


def test_split_at_lambda_one_is_the_papers_model():
    """The cohesion terms with H = h (λ = 1: rho_bar = rho, zeta = f - 1) and the thermal
    pressure give the accelerations and du/dt of the paper's P = P_th - a rho^2 (Eqs. 6, 8,
    11) to rounding, with viscosity and conduction on."""
    sim, carry = _system(1.0)
    cfg, s = sim.cfg, carry.state
    p = cfg.params()
    coh = cohesion.cohesive_density(
        s.pos, s.mass, s.h, s.rho, s.f, carry.nbrs.pairs, cfg.box, p.n_ngb, cfg,
        vel=s.vel, a=p.a,
    )  # fmt: skip
    np.testing.assert_allclose(coh.rho, s.rho, rtol=1e-14)
    np.testing.assert_allclose(coh.zeta, s.f - 1.0, rtol=1e-12, atol=1e-14)
    T = s.T * (1.0 + 0.2 * jnp.sin(20.0 * s.pos[:, 0]))  # conduction works too
    P = eos.pressure(s.rho, T, p.a, p.b, p.k_B)
    P_th, c = cohesion.force_eos(s.rho, T, p)
    args = (carry.nbrs.pairs, s.pos, s.vel, s.mass, s.h, s.rho, s.f, T)
    terms = {"use_viscosity": True, "use_conduction": True}
    split = forces.all_rates(*args, P_th, c, cfg.box, p, **terms, cohesion_zeta=coh.zeta)
    split = cohesion.add_long_range(split, coh)
    paper = forces.all_rates(*args, P, c, cfg.box, p, **terms)
    for x, y in ((split.acc, paper.acc), (split.dudt, paper.dudt)):
        assert float(jnp.max(jnp.abs(x - y))) < 1e-12 * float(jnp.max(jnp.abs(y)))


@pytest.mark.parametrize(
    "dim,n_side,n_ngb", [(2, 30, 20), pytest.param(3, 10, 40, marks=pytest.mark.slow)]
)
def test_long_range_density_on_a_lattice(dim, n_side, n_ngb):
    """On a uniform lattice rho_bar is the SPH density at the neighbour number λ^d N_ngb: its
    error is far below that of rho (measured 8.5e-5 against 1.0e-2 in 2D at N_ngb = 20; in
    3D, bias correction on, ~3e-5 against ~1e-2 at 40), so rho_bar = rho to the error of rho
    (bounded by 2e-2), every particle alike."""
    cfg = Config(dim=dim, n_ngb=n_ngb, cohesion_range=2.0)
    pos = jnp.asarray(lattice(n_side, dim))
    mass = jnp.full(len(pos), 0.5 / len(pos))
    _, nbrs, dens = sizing.initial_density(cfg, pos, mass, cfg.params())
    coh = cohesion.cohesive_density(
        pos, mass, dens.h, dens.rho, dens.f, nbrs.pairs, cfg.box, cfg.params().n_ngb, cfg
    )
    err_rho = float(jnp.max(jnp.abs(dens.rho / 0.5 - 1.0)))
    err_bar = float(jnp.max(jnp.abs(coh.rho / 0.5 - 1.0)))
    print(f"dim={dim}: |rho/rho0 - 1| = {err_rho:.3g}, |rho_bar/rho0 - 1| = {err_bar:.3g}")
    assert err_rho < 2e-2 and err_bar < 1e-3 and err_bar < 0.1 * err_rho
    assert float(jnp.max(jnp.abs(coh.rho / dens.rho - 1.0))) < 2e-2
    assert float(jnp.std(coh.rho)) < 1e-13


def test_start_keeps_T_and_reports_the_split_pressure():
    """A run set up with T starts at that T (u = k T - a rho_bar); the reported P is
    rho k T / (1 - b rho) - a rho_bar^2 and c the thermal part's sound speed."""
    sim, carry = _system(2.0)
    s, cfg = carry.state, sim.cfg
    np.testing.assert_allclose(s.T, T_HOT, rtol=1e-13)
    np.testing.assert_allclose(s.u, cfg.k_B * T_HOT - cfg.a * s.rho_coh, rtol=1e-13)
    # the van der Waals pressure (paper Eq. 11) written out, its cohesive part from rho_bar,
    # at the T the run was given. rtol 1e-13: float64 rounding of a few terms of order 1
    # (P from 0.15 to 2.5 here). a rho^2 in place of a rho_bar^2 would be off by
    # a |rho^2 - rho_bar^2|, up to P itself here: the jittered start has rho and rho_bar
    # apart by up to 0.51 (measured), which the assert after it keeps above 0.1
    rho, rho_coh = np.asarray(s.rho), np.asarray(s.rho_coh)
    P = rho * cfg.k_B * T_HOT / (1.0 - cfg.b * rho) - cfg.a * rho_coh**2
    np.testing.assert_allclose(s.P, P, rtol=1e-13)
    assert np.max(np.abs(rho - rho_coh)) > 0.1
    np.testing.assert_allclose(s.c, np.sqrt(2 * cfg.k_B * T_HOT) / (1 - cfg.b * rho), rtol=1e-13)


@pytest.mark.slow
def test_ensemble_and_gradient_with_cohesion():
    """λ = 2 as a vmapped ensemble of two α (each member equal to its own run to rounding),
    and jax.grad of a rollout's kinetic energy with respect to α (against a difference).
    Slow: ~90 s of compilation on 2 cores with a cold cache (the gradient alone ~50 s, as
    long as the same gradient at λ = 1, 40 s)."""
    sim, carry = _system(2.0)
    alphas = jnp.asarray([1.0, 0.5])
    ens = Ensemble(sim.cfg, sim.spec, sim.n, 2)
    both = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), carry)
    params = ensemble_params(sim.cfg, 2, alpha=alphas)
    out = jax.jit(ens.run_steps, static_argnums=2)(both, params, 2)

    def kinetic(alpha):
        run = sim.run_steps(carry, sim.cfg.params()._replace(alpha=alpha), 2)
        return kinetic_energy(run.state), run

    (ke, run), g = jax.jit(jax.value_and_grad(kinetic, has_aux=True))(alphas[1])
    np.testing.assert_allclose(out.state.rho_coh[1], run.state.rho_coh, rtol=1e-10)
    np.testing.assert_allclose(out.state.vel[1], run.state.vel, rtol=1e-8, atol=1e-12)
    energy, eps = jax.jit(lambda a: kinetic(a)[0]), 1e-4
    fd = (energy(alphas[1] + eps) - energy(alphas[1] - eps)) / (2 * eps)
    print(f"dKE/dalpha {float(g):.6g}, difference {float(fd):.6g}")
    assert np.isfinite(float(g)) and abs(float(g) - float(fd)) < 1e-5 * abs(float(fd))


@pytest.mark.slow  # the float64 tests above cover the physics; 11 s
def test_float32_run_with_cohesion():
    """λ = 2 in float32: set-up and a few steps, healthy and finite."""
    cfg = Config(dim=2, n_ngb=N_NGB, cohesion_range=2.0, thermostat=True, T0=1.2, dt_max=1e-3)
    pos = lattice(16, 2, jitter=0.2, seed=1)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / len(pos), T=1.2, dtype=jnp.float32)
    sim, carry = jaxsph.advance(sim, carry, 3e-3)
    s = carry.state
    assert s.rho_coh.dtype == jnp.float32 and int(s.step) == 3
    assert bool(jnp.all(jnp.isfinite(s.acc))) and abs(float(jnp.mean(s.T)) - 1.2) < 1e-5


def test_validate_refuses_a_short_range_or_too_long_a_support():
    with pytest.raises(ConfigError, match="cohesion_range"):
        Config(cohesion_range=0.5).validate()
    with pytest.raises(ConfigError, match="cohesion_range"):
        Config(dim=2, n_ngb=30, cohesion_range=4.0).validate(400)
    Config(dim=2, n_ngb=30, cohesion_range=2.0).validate(3000)


@pytest.mark.slow  # two slab set-ups with the cohesion option, ~2.5 min
def test_a_support_beyond_half_the_box_is_refused_and_flagged_by_the_step_check():
    """The minimum image sees one image of a pair: a support λ h >= L/2 would drop pairs.

    A 2D liquid slab in its vapour at T0 = 0.8 (N = 1000, N_ngb = 30): the widest vapour h
    is 0.271 L (measured), so λ = 1.5 passes (0.407 L < L/2) and λ = 2 is refused at set-up
    with one line. The step's own check (``step.failure_checks``, run after every step)
    passes the start and flags (errors.SUPPORT) exactly the particle whose h is raised to
    0.34 L. A run driven to that point is in tests/test_run_stops.py."""
    from jaxsph.engine import errors, step
    from jaxsph.scenes.start import setup_scene

    kw = dict(dim=2, n=1000, rho_liq=1.4573, rho_vap=0.0717)
    with pytest.raises(ConfigError, match="reaches half the box") as err:
        setup_scene("slab", cohesion_range=2.0, **kw)
    assert "\n" not in str(err.value)
    sim, carry = setup_scene("slab", cohesion_range=1.5, **kw)
    s, p = carry.state, sim.cfg.params()
    widest = 1.5 * float(jnp.max(s.h))
    print(f"widest support 1.5 h = {widest:.3f} L")
    assert 0.3 < widest < 0.5
    zero = jnp.zeros_like(s.u)
    code, bad = step.failure_checks(s, zero, jnp.ones_like(s.u), p, sim.cfg)
    assert int(code) == 0
    grown = s._replace(h=s.h.at[7].set(0.34 * sim.cfg.box))
    code, bad = step.failure_checks(grown, zero, jnp.ones_like(s.u), p, sim.cfg)
    assert int(code) == errors.SUPPORT and np.flatnonzero(np.asarray(bad)).tolist() == [7]
