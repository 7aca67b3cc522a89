"""Finite quench rates: the Berendsen-type thermostat (relaxation time τ_T) and the target
schedule T0(t) (linear ramp or exponential approach), against the paper's scaling thermostat
(Eq. 14), the exact discrete relaxation law and central finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import Config, ConfigError
from jaxsph.engine.differentiable import healthy, trajectory
from jaxsph.physics.thermostat import mean_temperature, target_temperature

from ._systems import setup_system

DT = 5e-4


def _dynamic(**changes):
    base = dict(dim=2, n_ngb=24, T0=1.3, thermostat=True, dt_max=DT, fixed_dt=True)
    cfg = Config(**{**base, **changes})
    return cfg, *setup_system(cfg, 16, T=1.3, vel_amp=0.5, jitter=0.3)


def test_defaults_compile_no_schedule_and_keep_params_finite():
    cfg = Config()
    assert not cfg.use_berendsen and not cfg.use_quench
    p = cfg.params()
    assert float(p.thermostat_tau) == 0.0 and float(p.quench_from) == cfg.T0
    for bad in (
        dict(thermostat_tau=-1.0),
        dict(quench_from=1.0),  # a schedule needs quench_time > 0
        dict(quench_from=-1.0, quench_time=1.0),
    ):
        with pytest.raises(ConfigError):
            Config(**bad).validate()


@pytest.mark.parametrize("tau_factor", [1.0, 0.5])
@pytest.mark.slow  # ~75 s of compiles
def test_tau_at_or_below_dt_is_the_scaling_thermostat(tau_factor):
    """λ² = 1 + min(Δt/τ_T, 1)(T0/T_bar - 1) equals T0/T_bar for τ_T ≤ Δt; a flowing, heating
    fluid (viscosity and conduction on) over 30 steps differs from the paper's thermostat only
    by rounding: 1 + (x - 1) vs x is one ulp of T, 1e-16 relative, and 30 steps of a
    non-chaotic short run amplify it at most a few hundred times (tolerance 1e-12)."""
    cfg, sim, carry = _dynamic()
    ref = sim.run_steps(carry, cfg.params(), 30)
    bcfg = cfg.replace(thermostat_tau=tau_factor * DT)
    bsim = jaxsph.Simulation(bcfg, sim.spec, sim.n)
    out = bsim.run_steps(carry, bcfg.params(), 30)
    assert int(out.status.code) == 0 and int(ref.status.code) == 0
    for field in ("u", "T", "pos", "vel"):
        a, b = np.asarray(getattr(out.state, field)), np.asarray(getattr(ref.state, field))
        scale = max(1.0, float(np.max(np.abs(b))))
        assert np.max(np.abs(a - b)) < 1e-12 * scale, field
    # and the schedule changes the run: τ_T = 10 Δt no longer holds T_bar at T0 every step
    lcfg = cfg.replace(thermostat_tau=10 * DT)
    lag = jaxsph.Simulation(lcfg, sim.spec, sim.n).run_steps(carry, lcfg.params(), 30)
    assert abs(float(mean_temperature(lag.state.T, lag.state.mass)) - 1.3) > 1e-6


def _static(**changes):
    """Particles at rest with conduction: Σ m u is conserved by Eq. 9 and ρ is fixed, so the
    mass-weighted T_bar moves only by the thermostat. T starts as a wave around 1.3."""
    base = dict(
        dim=2, n_ngb=20, fixed_particles=True, thermostat=True, T0=0.8, dt_max=DT, fixed_dt=True
    )
    cfg = Config(**{**base, **changes})
    n_side = 10
    pos = np.stack(np.meshgrid(*[(np.arange(n_side) + 0.5) / n_side] * 2, indexing="ij"), -1)
    pos = pos.reshape(-1, 2)
    T = 1.3 + 0.1 * np.sin(2 * np.pi * pos[:, 0])
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / len(pos), T=T)
    return cfg, sim, carry


def _mean_T_history(sim, carry, params, n_steps):
    def body(c, _):
        c = sim.step(c, params, jnp.asarray(jnp.inf))
        return c, (c.state.time, mean_temperature(c.state.T, c.state.mass))

    return jax.jit(lambda c: jax.lax.scan(body, c, None, length=n_steps)[1])(carry)


@pytest.mark.slow  # ~29 s; the thermostat's own tests (test_thermostat.py) stay in the default run
def test_berendsen_relaxes_exponentially():
    """Static box: T_bar_{n+1} - T0 = (1 - Δt/τ_T)(T_bar_n - T0) exactly (the mass-weighted
    mean of λ² T_i is λ² T_bar), i.e. (1 - x)^n with x = Δt/τ_T, to rounding (1e-12); against
    the continuous law exp(-t/τ_T) the log of the ratio is n log(1 - x) + n x, bounded by
    n x² (1 + x) / 2."""
    tau = 20 * DT
    cfg, sim, carry = _static(thermostat_tau=tau)
    T_bar0 = float(mean_temperature(carry.state.T, carry.state.mass))
    t, T_bar = (np.asarray(x) for x in _mean_T_history(sim, carry, cfg.params(), 60))
    n = np.arange(1, 61)
    discrete = 0.8 + (T_bar0 - 0.8) * (1 - DT / tau) ** n
    np.testing.assert_allclose(T_bar, discrete, rtol=0, atol=1e-12)
    continuous = (T_bar0 - 0.8) * np.exp(-t / tau)
    x = DT / tau
    ratio = (T_bar - 0.8) / continuous
    np.testing.assert_array_less(np.abs(np.log(ratio)), n * x**2 * (1 + x) / 2 + 1e-12)
    assert T_bar[-1] - 0.8 < 0.06 * (T_bar0 - 0.8)  # three τ_T: e^-3 = 0.05 of the gap left


@pytest.mark.parametrize("exponential", [False, True])
def test_ramp_reaches_T0_at_tau_q(exponential):
    """Scaling thermostat with a schedule: T_bar = T0(t_n) at every step end to rounding
    (Eq. 14 projects onto the target), so the linear ramp reaches T0 at t = τ_q and stays
    there, and the exponential approach follows T0 + (T_s - T0) exp(-t/τ_q). With τ_T the
    mean lags the linear ramp of rate r: the step L_{n+1} = (1 - x)(L_n + r Δt), x = Δt/τ_T,
    gives L_n = r (τ_T - Δt)(1 - (1 - x)^n) exactly (to rounding), the discrete form of the
    continuous lag r τ_T (1 - e^{-t/τ_T}) of dT/dt = (T0(t) - T)/τ_T, from which it differs
    by O(x) = 10 % here (checked within 1.5 x)."""
    tau_q = 40 * DT
    extra = dict(quench_from=1.3, quench_time=tau_q, quench_exponential=exponential)
    cfg, sim, carry = _static(**extra)
    t, T_bar = (np.asarray(x) for x in _mean_T_history(sim, carry, cfg.params(), 60))
    if exponential:
        law = 0.8 + 0.5 * np.exp(-t / tau_q)
    else:
        law = 1.3 - 0.5 * np.minimum(t / tau_q, 1.0)
        i = int(np.argmin(np.abs(t - tau_q)))
        assert abs(t[i] - tau_q) < 1e-12 and abs(T_bar[i] - 0.8) < 1e-12
        assert np.all(np.abs(T_bar[i:] - 0.8) < 1e-12)
    np.testing.assert_allclose(T_bar, law, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        np.asarray(target_temperature(jnp.asarray(t), cfg.params(), cfg)), law, atol=1e-14
    )
    if exponential:
        return
    tau_T = 10 * DT
    cfg, sim, carry = _static(thermostat_tau=tau_T, **extra)
    t, T_bar = (np.asarray(x) for x in _mean_T_history(sim, carry, cfg.params(), 40))
    T_bar0 = float(mean_temperature(carry.state.T, carry.state.mass))
    assert abs(T_bar0 - 1.3) < 1e-12
    rate, x, n = 0.5 / tau_q, DT / tau_T, np.arange(1, 41)
    lag = T_bar - (1.3 - rate * t)
    np.testing.assert_allclose(lag, rate * (tau_T - DT) * (1 - (1 - x) ** n), rtol=0, atol=1e-12)
    continuous = rate * tau_T * (1 - np.exp(-t / tau_T))
    np.testing.assert_allclose(lag[10:], continuous[10:], rtol=1.5 * x)


@pytest.mark.slow  # ~90 s
def test_gradient_in_tau_q_and_tau_T_matches_central_differences():
    """d(∫ var ρ dt)/dτ_q and d(E_kin)/dτ_T of a 24-step quench of a flowing fluid (viscosity,
    conduction, linear ramp 1.3 -> 0.8, Berendsen τ_T = 4 Δt) by reverse mode against central
    differences with relative steps 1e-4 (truncation ~1e-8 relative; float64 round-off of
    the differences ~1e-16/1e-4 relative): agreement to 1e-5."""
    tau_q, tau_T = 30 * DT, 4 * DT
    cfg, sim, carry = _dynamic(T0=0.8, quench_from=1.3, quench_time=tau_q, thermostat_tau=tau_T)
    p0 = cfg.params()

    def obs(th):
        p = p0._replace(quench_time=th[0], thermostat_tau=th[1])
        out, integral = trajectory(sim, carry, p, 24, integrand=lambda s, _: jnp.var(s.rho))[:2]
        e_kin = 0.5 * jnp.sum(out.state.mass * jnp.sum(out.state.vel**2, axis=1))
        return jnp.stack([integral, e_kin]), healthy(out)

    th = jnp.array([tau_q, tau_T])
    jac, ok = jax.jit(jax.jacrev(obs, has_aux=True))(th)
    assert bool(ok)
    f = jax.jit(lambda x: obs(x)[0])
    for i in range(2):
        e = np.zeros(2)
        e[i] = 1e-4 * float(th[i])
        fd = (f(th + e) - f(th - e)) / (2 * e[i])
        print(i, np.asarray(jac[:, i]), np.asarray(fd))
        assert np.all(np.abs(np.asarray(fd)) > 0)  # the observables do depend on τ
        np.testing.assert_allclose(np.asarray(jac[:, i]), np.asarray(fd), rtol=1e-5)
