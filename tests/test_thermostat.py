"""Scaling thermostat (paper Eq. 14) in dynamic runs, against energy conservation and fine-Δt
references."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import Config
from jaxsph.core.state import internal_energy_total, kinetic_energy

from ._systems import setup_system

T0 = 1.3  # above T_c: one phase


def _system(thermostat, **changes):
    cfg = Config(dim=2, n_ngb=24, T0=T0, thermostat=thermostat, dt_max=5e-4, **changes)
    return cfg, *setup_system(cfg, 16, T=T0, vel_amp=0.5, jitter=0.3)


@pytest.mark.slow  # two runs, with and without the thermostat: ~59 s on 2 loaded cores
def test_thermostat_removes_the_heating_that_energy_conservation_predicts():
    """Without the thermostat the viscous dissipation of the random flow heats the fluid: with
    u = k T - a rho and E_kin + sum m u conserved, k M dT_bar = -dE_kin + a d(sum m rho).
    With it, T_bar stays T0 and E loses about what the free run gains (the flows differ)."""
    t_end = 0.01
    runs = {}
    for thermostat in (False, True):
        cfg, sim, carry = _system(thermostat)
        s0 = carry.state
        sim, carry = jaxsph.advance(sim, carry, t_end)
        runs[thermostat] = (s0, carry.state)
    s0, s = runs[False]
    M = float(jnp.sum(s.mass))
    heating = float(jnp.mean(s.T) - jnp.mean(s0.T))
    dE_kin = float(kinetic_energy(s) - kinetic_energy(s0))
    d_cohesion = 2.0 * float(jnp.sum(s.mass * s.rho) - jnp.sum(s0.mass * s0.rho))
    predicted = (-dE_kin + d_cohesion) / M
    print(f"heating {heating:.4g}, predicted {predicted:.4g}")
    assert heating > 1e-2  # the free run drifts
    assert abs(heating - predicted) < 1e-3 * heating  # the KDK energy error
    s0, s = runs[True]
    assert abs(float(jnp.mean(s.T)) - T0) < 1e-12
    assert float(jnp.std(s.T)) > 1e-3  # relative fluctuations survive
    # the thermostat took out about what the free run gained (cooler, the flow differs)
    E = float(kinetic_energy(s) + internal_energy_total(s))
    E0 = float(kinetic_energy(s0) + internal_energy_total(s0))
    removed = (E0 - E) / M
    print(f"removed {removed:.4g}")
    assert removed == pytest.approx(heating, rel=0.05)  # measured 2 % apart


def _errors_against_reference(thermostat, dts, dt_ref, t_end):
    """max |u - u_ref| at t_end for fixed steps dts against a run at dt_ref (one compile)."""
    cfg, sim, carry = _system(thermostat, fixed_dt=True)
    n_max = int(round(t_end / dt_ref)) + 1
    chunk, params = sim.chunk_fn(n_max), cfg.params()
    out = {}
    for dt in (*dts, dt_ref):
        # the step takes its Δt_max from params, the first step too (no hand-set state.dt)
        end = chunk(carry, params._replace(dt_max=jnp.asarray(dt)), jnp.asarray(t_end))
        assert int(end.status.code) == 0 and abs(float(end.state.time) - t_end) < 1e-12
        assert not bool(jaxsph.engine.step.neighbour_trouble(end.nbrs))
        out[dt] = end.state.u
    return np.array([float(jnp.max(jnp.abs(out[dt] - out[dt_ref]))) for dt in dts])


def test_step_is_second_order_and_the_thermostat_splitting_first_order():
    """Viscosity and conduction on. Without the thermostat the step (KDK, conduction in the half
    kicks) is second order. The thermostat is a projection onto mean T = T0 after each step
    (its direction, T itself, is taken at the end of the step, not along it): first order, an
    error of the thermostat's definition at sync points, not of the kicks."""
    dts, dt_ref, t_end = (4e-4, 2e-4, 1e-4), 2.5e-5, 0.012
    free = _errors_against_reference(False, dts, dt_ref, t_end)
    held = _errors_against_reference(True, dts, dt_ref, t_end)
    order_free = np.log2(free[:-1] / free[1:])
    order_held = np.log2(held[:-1] / held[1:])
    print(f"free {free} orders {order_free}; thermostat {held} orders {order_held}")
    assert np.all(order_free > 1.8), (free, order_free)
    assert np.all(order_held > 0.9), (held, order_held)
