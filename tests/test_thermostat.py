"""Scaling thermostat (paper Eq. 14) as a pure transform."""

import jax.numpy as jnp

from jaxsph import integrate
from jaxsph.config import Config
from jaxsph.thermostat import apply_thermostat

from ._systems import setup_system


def test_mean_temperature_is_T0_after_every_application():
    cfg = Config(dim=2, n_ngb=30, T0=0.8, thermostat=True, dt_max=5e-4)
    sim, carry = setup_system(cfg, 20, T=1.0, vel_amp=0.2, jitter=0.3)
    # the initial state is at T = 1.0; one application brings the mean to T0
    s = apply_thermostat(carry.state, cfg.params())
    assert abs(float(jnp.mean(s.T)) - 0.8) < 1e-12
    # relative fluctuations are kept: T_i' / T_i = T0 / T_bar for every particle
    ratio = s.T / carry.state.T
    assert float(jnp.max(ratio) - jnp.min(ratio)) < 1e-12
    for k in range(4):  # a dynamic run, thermostat at every synchronisation point
        sim, carry = integrate.advance(sim, carry, 0.005 * (k + 1), steps_per_chunk=10)
        assert abs(float(jnp.mean(carry.state.T)) - 0.8) < 1e-12
        assert float(jnp.std(carry.state.T)) > 1e-4  # fluctuations survive
