"""optax fits on top of the differentiable run recover known parameters (jaxsph.studies.fitting)."""

import jax
import numpy as np
import pytest

import jaxsph
from jaxsph.studies import fitting

N_STEPS = 196  # a perfect square: rollout's sqrt(n) chunks then have no ragged tail to compile


@pytest.mark.slow  # 18 s; CI runs the same fit in notebooks/04_fitting.ipynb
def test_kappa_recovered_from_a_static_conduction_profile():
    # the conduction scene, small: 400 particles on a glass, T 0.8 | 1.0, particles fixed
    sim, carry = jaxsph.setup_scene(
        "conduction", dim=2, n=400, n_ngb=30, fixed_dt=True, dt_max=5e-3, kappa=0.01
    )
    p = sim.cfg.params()
    measure = jax.jit(lambda p: fitting.conduction_temperature(sim, carry, p, N_STEPS, n_bins=20))
    T_measured = measure(p)  # the "measurement": kappa = 0.01, t = 0.98
    fit = fitting.fit_conductivity(sim, carry, T_measured, N_STEPS, kappa0=0.003, n_bins=20)
    assert fit.converged
    assert abs(fit.value / 0.01 - 1.0) < 1e-2, fit
    assert fit.iterations <= 30
    assert fit.loss_history[0] > 1e3 * fit.loss
    np.testing.assert_allclose(fit.value_history[0], 0.003)


@pytest.mark.slow
def test_alpha_recovered_from_a_kinetic_energy_curve():
    # a damped sound wave in a supercritical fluid; E_kin sampled every 9 steps
    pos = jaxsph.lattice(12, 2, jitter=0.1, seed=0)
    vel = np.zeros_like(pos)
    vel[:, 0] = 0.2 * np.sin(2 * np.pi * pos[:, 0])
    cfg = jaxsph.Config(dim=2, n_ngb=20, fixed_dt=True, dt_max=2e-3, alpha=1.0, T0=1.3)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / len(pos), T=1.3, vel=vel)
    curve = jax.jit(lambda p: fitting.kinetic_energy_curve(sim, carry, p, 12, 9)[1])
    E_measured = curve(cfg.params())
    fit = fitting.fit_viscosity(sim, carry, E_measured, 9, alpha0=0.5)
    assert fit.converged
    assert abs(fit.value - 1.0) < 1e-2, fit


def test_a_trial_value_whose_run_fails_gives_a_nan_loss_not_a_truncated_one():
    """The loss reads the run's health: at κ = 100 the fixed Δt (1e-3) is far above the
    explicit conduction limit, the run stops at its first step and the loss is NaN; at the
    measured κ the same compiled loss is exactly 0 (the measurement is its own model)."""
    pos = jaxsph.lattice(8, 2, jitter=0.1, seed=0)
    u = 0.9 + 0.2 * (pos[:, 0] < 0.5)
    cfg = jaxsph.Config(dim=2, n_ngb=20, fixed_particles=True, fixed_dt=True, dt_max=1e-3)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / len(pos), u=u)
    model = jax.jit(lambda p: fitting.conduction_temperature(sim, carry, p, 16))
    T_measured = model(cfg.params())
    assert np.all(np.isfinite(np.asarray(T_measured)))
    loss = jax.jit(fitting.conduction_loss(sim, carry, T_measured, 16))
    assert float(loss(jax.numpy.asarray(cfg.kappa))) == 0.0
    assert np.isnan(float(loss(jax.numpy.asarray(100.0))))
    bad = model(cfg.params()._replace(kappa=jax.numpy.asarray(100.0)))
    assert np.all(np.isnan(np.asarray(bad)))


def test_fit_parameter_on_a_closed_form_loss():
    # log-space L-BFGS and Adam on (log x - log 2)^2
    import jax.numpy as jnp

    loss = lambda x: (jnp.log(x) - jnp.log(2.0)) ** 2
    for opt, kw in (("lbfgs", {}), ("adam", {"learning_rate": 0.05, "max_iter": 500})):
        fit = fitting.fit_parameter(loss, 0.5, optimizer=opt, **kw)
        assert abs(fit.value / 2.0 - 1.0) < 1e-3, (opt, fit)
        assert len(fit.loss_history) == len(fit.value_history)
    with pytest.raises(ValueError, match="optimizer"):
        fitting.fit_parameter(loss, 0.5, optimizer="sgd")
