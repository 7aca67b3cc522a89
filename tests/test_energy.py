"""A conservative 3D run: energy and momentum conservation, second-order convergence
(docs/equations.md §7)."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import Config
from jaxsph.core.state import internal_energy_total, kinetic_energy

from ._systems import setup_system


def _run(dt, t_end=0.25, n_out=5):
    # T0 = 1.3 > T_c: a one-phase fluid; viscosity and conduction on, no thermostat.
    cfg = Config(dim=3, n_ngb=40, T0=1.3, fixed_dt=True, dt_max=dt)
    sim, carry = setup_system(cfg, 8, T=1.3, vel_amp=0.1, jitter=0.2)
    s0 = carry.state
    E0 = float(kinetic_energy(s0) + internal_energy_total(s0))
    p0 = np.asarray(jnp.sum(s0.mass[:, None] * s0.vel, axis=0))
    err = 0.0
    for k in range(n_out):
        sim, carry = jaxsph.advance(sim, carry, t_end * (k + 1) / n_out)
        s = carry.state
        err = max(err, abs(float(kinetic_energy(s) + internal_energy_total(s)) - E0) / abs(E0))
    s = carry.state
    dp = np.abs(np.asarray(jnp.sum(s.mass[:, None] * s.vel, axis=0)) - p0)
    scale = float(jnp.sum(s.mass * jnp.linalg.norm(s.vel, axis=1)))
    return err, float(dp.max()) / scale, int(s.step)


@pytest.mark.slow  # 20-40 s; second-order energy conservation stays in the default suite in
# tests/test_cohesion.py and tests/test_thermostat.py; benchmarks/energy_drift.py measures it
def test_energy_drift_momentum_and_second_order():
    err1, dp1, steps1 = _run(5e-4)
    err2, _, steps2 = _run(2.5e-4)
    assert steps1 == 500 and steps2 == 1000
    assert err1 < 1e-4  # relative total-energy error over 500 steps
    assert dp1 < 1e-12  # pairwise-antisymmetric forces: momentum to roundoff
    # KDK is second order: halving dt divides the error by ~4 (3..5 allows the O(dt^3) rest)
    assert 3.0 < err1 / err2 < 5.0
