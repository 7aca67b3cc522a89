"""Gradients of whole runs (jaxsph.rollout): forward mode, reverse mode and central differences
agree on a real configuration; checkpointing changes neither the run nor its gradient;
compiled-out parameters refuse to be differentiated; failures are reported, not truncated."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import Config, ConfigError
from jaxsph.core.state import kinetic_energy
from jaxsph.engine import errors
from jaxsph.engine.differentiable import check, healthy, rollout, trajectory, trouble

from ._systems import jittered, setup_system

N_STEPS = 25
RHO0 = 0.5
T0 = 0.9  # inside the van der Waals coexistence region (T_c = 1.185): the fluid demixes
DT_AMP = 0.1
NAMES = ("kappa", "alpha", "T0", "a", "b")
OBS = ("profile error", "E_kin", "T_liq", "T_vap", "int var rho dt")


def _cfg(**changes):
    # thermostat on, adaptive dt (dt_max far above the Eq. 13 criteria), conduction and
    # viscosity on
    # (one row block of neighbours keeps the compiled programs, and the test, small)
    base = dict(
        dim=2,
        n_ngb=24,
        T0=T0,
        thermostat=True,
        dt_max=1e-2,
        kappa=0.01,
        alpha=1.0,
        neighbour_blocks=1,
    )
    return Config(**{**base, **changes})


@functools.cache
def _problem():
    """A density wave along x (rho 0.36 ... 0.83, both sides of rho_c = 2/3) and a
    temperature wave along y for conduction to smooth; 256 particles."""
    cfg = _cfg()
    pos = jittered(16, 2, jitter=0.1, seed=4)
    x = pos[:, 0]
    pos[:, 0] = np.mod(x + 0.4 * np.sin(2 * np.pi * x) / (2 * np.pi), 1.0)
    T = T0 + DT_AMP * np.sin(2 * np.pi * pos[:, 1])
    vel = np.random.default_rng(5).normal(0.0, 0.05, pos.shape)
    vel -= vel.mean(axis=0)
    sim, carry = jaxsph.setup(cfg, pos, RHO0 / len(pos), vel=vel, T=T)
    return cfg, sim, carry


def _theta(p):
    return jnp.array([getattr(p, k) for k in NAMES])


def _params(p0, th):
    return p0._replace(**{k: th[i] for i, k in enumerate(NAMES)})


def _observables(out, integral, params):
    s = out.state
    D = params.kappa / (RHO0 * params.k_B)
    k2 = (2 * np.pi) ** 2
    T_ref = params.T0 + DT_AMP * jnp.exp(-D * k2 * s.time) * jnp.sin(2 * np.pi * s.pos[:, 1])
    w = jax.nn.sigmoid((s.rho - 2.0 / 3.0) / 0.05)  # smooth "liquid" weight, rho_c = 2/3
    return jnp.stack(
        [
            jnp.mean((s.T - T_ref) ** 2),
            kinetic_energy(s),
            jnp.sum(w * s.T) / jnp.sum(w),
            jnp.sum((1 - w) * s.T) / jnp.sum(1 - w),
            integral,
        ]
    )


def _make_obs(levels):
    cfg, sim, carry = _problem()
    p0 = cfg.params()

    def obs(th):
        p = _params(p0, th)
        out, integral = trajectory(
            sim, carry, p, N_STEPS, levels=levels, integrand=lambda s, _: jnp.var(s.rho)
        )[:2]
        return _observables(out, integral, p), (healthy(out), out.state.dt)

    return obs


@functools.cache
def _derivatives():
    cfg, _, _ = _problem()
    th = _theta(cfg.params())
    obs = _make_obs(2)
    f = jax.jit(lambda t: obs(t)[0])
    jf = jax.jit(jax.jacfwd(obs, has_aux=True))(th)[0]
    jr, (ok, dt) = jax.jit(jax.jacrev(obs, has_aux=True))(th)
    eps = 1e-5 * th
    cols = [
        (f(th + eps[i] * e) - f(th - eps[i] * e)) / (2 * eps[i]) for i, e in enumerate(np.eye(5))
    ]
    fd = jnp.stack(cols, axis=1)
    return np.asarray(jf), np.asarray(jr), np.asarray(fd), bool(ok)


@functools.cache
def _checkpointed_and_plain():
    """One weighted sum of the observables' gradients: checkpointed (the jacrev above) and
    from the un-checkpointed reverse pass (compiled only for the slow test)."""
    cfg, _, _ = _problem()
    th = _theta(cfg.params())
    wts = jnp.array([1.0, 10.0, 1.0, 1.0, 100.0])
    g0 = jax.jit(jax.grad(lambda t: wts @ _make_obs(0)(t)[0]))(th)
    return np.asarray(wts @ _derivatives()[1]), np.asarray(g0)


@functools.cache
def _run():
    _, sim, _ = _problem()
    return jax.jit(lambda c, p: rollout(sim, c, p, N_STEPS, levels=3))


def test_forward_reverse_and_central_differences_agree():
    jf, jr, fd, ok = _derivatives()
    assert ok  # the differentiated run completed: no failure, no neighbour trouble
    rel_fd = np.abs(jr - fd) / np.abs(fd)
    rel_fwd = np.abs(jf - jr) / np.abs(jr)
    for i, o in enumerate(OBS):
        for j, p in enumerate(NAMES):
            print(
                f"d({o})/d{p}: rev {jr[i, j]:.6e}  |rev-fd|/|fd| {rel_fd[i, j]:.1e}  "
                f"|fwd-rev|/|rev| {rel_fwd[i, j]:.1e}"
            )
    assert np.all(rel_fd <= 1e-4), rel_fd
    assert np.all(rel_fwd <= 1e-10), rel_fwd
    # conduction smooths the temperature wave: d(profile error)/d kappa is negative
    assert jr[0, 0] < 0


@pytest.mark.slow  # 12 s; rollout checkpointing is also measured by benchmarks/gradient_memory.py
def test_checkpointing_changes_neither_the_gradient_nor_the_run():
    checkpointed, plain = _checkpointed_and_plain()
    np.testing.assert_allclose(checkpointed, plain, rtol=1e-10, atol=0)
    cfg, sim, carry = _problem()
    p0 = cfg.params()
    ref = jax.jit(lambda c: sim.run_steps(c, p0, N_STEPS))(carry)
    assert int(ref.state.step) == N_STEPS and bool(healthy(ref))
    dts = []
    three_levels = _run()
    every_7 = jax.jit(lambda c: rollout(sim, c, p0, N_STEPS, checkpoint_every=7))  # 3 x 7 + 4
    for out in (three_levels(carry, p0), every_7(carry)):
        for a, b in zip(jax.tree.leaves(out), jax.tree.leaves(ref), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        dts.append(float(out.state.dt))
    # the step really is adaptive: Eq. 13 sets it, below dt_max
    assert max(dts) < 0.5 * cfg.dt_max


def test_compiled_out_parameters_refuse_to_be_differentiated():
    cfg, sim, carry = _problem()

    def run(c, which):
        s = jaxsph.Simulation(c, sim.spec, sim.n)
        p0 = c.params()

        def f(x):
            out = rollout(s, carry, p0._replace(**{which: x}), 3)
            return kinetic_energy(out.state)

        return f, getattr(p0, which)

    for changes, which, why in [
        (dict(kappa=0.0), "kappa", "kappa = 0"),
        (dict(conduction=False), "kappa", "conduction=False"),
        (dict(alpha=0.0), "alpha", "alpha = 0"),
        (dict(thermostat=False), "T0", "thermostat"),
    ]:
        f, x = run(cfg.replace(**changes), which)
        with pytest.raises(ConfigError, match=f"d/d {which} .*{why}"):
            jax.grad(f)(x)
        with pytest.raises(ConfigError, match=f"d/d {which}"):
            jax.jvp(f, (x,), (jnp.ones_like(x),))
    # the guard is inert otherwise: forward runs of a compiled-out configuration are unchanged
    # and the other parameters still differentiate (forward mode, static conduction box)
    scfg = Config(dim=2, n_ngb=20, fixed_particles=True, thermostat=True, kappa=0.0)
    ssim, scarry = setup_system(scfg, 10, T=T0, seed=3)
    sp = scfg.params()
    a = jax.jit(lambda c: rollout(ssim, c, sp, 5))(scarry)
    b = jax.jit(lambda c: ssim.run_steps(c, sp, 5))(scarry)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))

    def mean_u(p):
        return jnp.mean(rollout(ssim, scarry, p, 5).state.u)

    _, dT0 = jax.jvp(lambda t: mean_u(sp._replace(T0=t)), (sp.T0,), (jnp.ones_like(sp.T0),))
    assert float(dT0) > 0  # u = k_B T - a rho: a hotter thermostat target raises u
    with pytest.raises(ConfigError, match="d/d kappa .*kappa = 0"):
        jax.jvp(lambda k: mean_u(sp._replace(kappa=k)), (sp.kappa,), (jnp.ones_like(sp.kappa),))
    with pytest.raises(ConfigError, match="d/d alpha .*fixed_particles"):
        jax.grad(lambda al: mean_u(sp._replace(alpha=al)))(sp.alpha)


def test_failure_and_neighbour_trouble_are_reported():
    cfg, sim, carry = _problem()
    p0 = cfg.params()
    run = _run()
    # a step below dt_min fails at once: nothing is committed, the status says why
    bad = run(carry, p0._replace(dt_min=jnp.asarray(0.9 * cfg.dt_max)))
    assert int(bad.status.code) == errors.TIMESTEP and not bool(healthy(bad))
    assert int(bad.state.step) == 0 and int(bad.status.step) == 1
    with pytest.raises(errors.SimulationError, match="step 1.*dt_min"):
        check(bad)
    # neighbour trouble stops the run: the steps after it are skipped and check() says so
    flagged = carry._replace(nbrs=carry.nbrs._replace(overflow=jnp.asarray(True)))
    out = run(flagged, p0)
    assert int(out.state.step) == 0
    with pytest.raises(errors.NeighbourListError, match="overflowed at step 0.*sim.regrown"):
        check(out)
    # the one call the message names: lists sized from what the run met, at least as wide
    # as before, and the start with fresh (untroubled) lists of that size
    bigger, again = sim.regrown(out, flagged)
    assert bigger.spec.k_max >= sim.spec.k_max and not bool(trouble(again))
    np.testing.assert_array_equal(again.state.pos, carry.state.pos)
    good = run(carry, p0)
    assert check(good, N_STEPS, start=carry) is good
    with pytest.raises(errors.SimulationError, match=f"took {N_STEPS} of {N_STEPS + 1}"):
        check(good, N_STEPS + 1, start=carry)


def test_trajectory_samples_what_a_scan_of_rollouts_gives_and_differentiates():
    """``observe``/``save_every`` give bitwise what a hand-written ``lax.scan`` of rollouts
    gives; the integral is the sum of the per-step samples times Δt (its definition); the
    result is a Trajectory whatever is asked; a sample's κ-derivative matches central
    differences (static conduction box: a smooth function of κ; 1e-6 leaves room for the
    O(eps^2) truncation and the roundoff of a difference of two runs)."""
    cfg = Config(dim=2, n_ngb=20, fixed_particles=True, kappa=0.05, dt_max=1e-3, fixed_dt=True)
    pos = jittered(10, 2, seed=3)
    T = 0.9 + 0.2 * np.sin(2 * np.pi * pos[:, 0])
    sim, carry = jaxsph.setup(cfg, pos, RHO0 / len(pos), T=T)
    p0 = cfg.params()

    def var_T(s, _):
        return jnp.var(s.T)

    def by_hand(p):
        def segment(c, _):
            c = rollout(sim, c, p, 4)
            return c, (c.state.time, var_T(c.state, p))

        return jax.lax.scan(segment, carry, None, length=3)

    def traj(p, every=4):
        return trajectory(sim, carry, p, 14, observe=var_T, save_every=every, integrand=var_T)

    c_hand, (ts, ys) = jax.jit(by_hand)(p0)
    run = jax.jit(traj)(p0)
    assert isinstance(run, jaxsph.Trajectory) and check(run) is run
    np.testing.assert_array_equal(np.asarray(run.ts), np.asarray(ts))
    np.testing.assert_array_equal(np.asarray(run.ys), np.asarray(ys))
    assert run.ok.shape == (3,) and bool(jnp.all(run.ok))
    assert int(c_hand.state.step) == 12 and int(run.carry.state.step) == 14  # 3 x 4 + 2
    every_step = jax.jit(lambda p: traj(p, every=1))(p0)
    np.testing.assert_allclose(
        float(run.integral), float(jnp.sum(every_step.ys)) * 1e-3, rtol=1e-12
    )
    assert float(run.ys[-1]) < float(run.ys[0])  # conduction smooths the temperature wave

    def last(k):
        return traj(p0._replace(kappa=k)).ys[-1]

    grad = float(jax.jit(jax.grad(last))(p0.kappa))
    eps = 1e-4 * float(p0.kappa)
    up, down = (float(jax.jit(last)(p0.kappa + s * eps)) for s in (1, -1))
    assert abs(grad - (up - down) / (2 * eps)) <= 1e-6 * abs(grad)
    assert grad < 0

    with pytest.raises(TypeError, match="trajectory"):
        rollout(sim, carry, p0, 3, integrand=var_T)
    with pytest.raises(ValueError, match="save_every"):
        trajectory(sim, carry, p0, 3, observe=var_T, save_every=0)
