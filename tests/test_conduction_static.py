"""Static conduction test of paper Sec. III A / sheet §8 against the periodic erf solution."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import eos, integrate
from jaxsph.analysis import binned_profile, conduction_profile
from jaxsph.config import Config
from jaxsph.scenes.lattice import lattice


def _static_run(thermostat, t_end=1.0):
    n_side, rho0 = 60, 1.5
    pos = lattice(n_side, 2, jitter=0.05, seed=4)
    n = len(pos)
    T_init = np.where(pos[:, 0] < 0.5, 0.8, 1.0)
    u = eos.internal_energy(T_init, rho0, 2.0, 1.0)  # from the nominal rho0 (sheet §8)
    cfg = Config(dim=2, n_ngb=40, fixed_particles=True, thermostat=thermostat, T0=0.9, dt_max=5e-3)
    sim, carry = integrate.setup(cfg, pos, rho0 / n, u=jnp.asarray(u))
    sim, carry = integrate.advance(sim, carry, t_end)
    return carry.state


@pytest.mark.parametrize("thermostat", [False, True])
def test_profile_matches_periodic_erf_solution(thermostat):
    s = _static_run(thermostat)
    assert abs(float(s.time) - 1.0) < 1e-12
    x, T_sph, _ = binned_profile(np.asarray(s.pos[:, 0]), np.asarray(s.T), n_bins=50)
    T_exact = conduction_profile(x, 1.0, chi=0.01 / 1.5)
    if thermostat:
        # the thermostat keeps the mean at T0 = 0.9 exactly
        assert abs(float(jnp.mean(s.T)) - 0.9) < 1e-12
        offset = 0.0
    else:
        # Without it T is too high by a (rho_i - rho0) / k: u came from the nominal rho0 but the
        # SPH density is biased high (the paper's explanation, Sec. III A). Conduction conserves
        # sum m u, so the offset stays exactly a <rho - rho0> / k.
        offset = 2.0 * (float(jnp.mean(s.rho)) - 1.5)
        assert abs(float(jnp.mean(s.T)) - (0.9 + offset)) < 1e-12
        assert offset > 0
    mae = float(np.mean(np.abs(T_sph - offset - T_exact)))
    # issue #2: mean absolute error below 1% of Delta T = 0.2
    assert mae < 0.01 * 0.2, mae
    # static particles: positions never change
    np.testing.assert_array_equal(np.asarray(s.vel), 0.0)
