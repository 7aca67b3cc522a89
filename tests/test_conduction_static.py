"""Static conduction test of paper Sec. III A / sheet §8 against the periodic erf solution."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import eos, integrate
from jaxsph.analysis import binned_profile, conduction_profile
from jaxsph.config import Config
from jaxsph.scenes.glass import glass


def _static_run(thermostat, t_end=1.0):
    n, rho0 = 2500, 1.5
    pos = glass(2, n, 40, 0)  # the paper's set-up: a relaxed glass (sheet §8)
    T_init = np.where(pos[:, 0] < 0.5, 0.8, 1.0)
    u = eos.internal_energy(T_init, rho0, 2.0, 1.0)  # from the nominal rho0 (sheet §8)
    cfg = Config(dim=2, n_ngb=40, fixed_particles=True, thermostat=thermostat, T0=0.9, dt_max=5e-3)
    sim, carry = integrate.setup(cfg, pos, rho0 / n, u=jnp.asarray(u))
    sim, carry = integrate.advance(sim, carry, t_end)
    return carry.state, float(np.mean(T_init))


@pytest.mark.parametrize("thermostat", [False, True])
def test_profile_matches_periodic_erf_solution(thermostat):
    s, T_init_mean = _static_run(thermostat)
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
        # sum m u, so the offset stays exactly a <rho - rho0> / k (the glass puts slightly
        # more than half the particles on the hot side, hence the measured initial mean).
        offset = 2.0 * (float(jnp.mean(s.rho)) - 1.5)
        assert abs(float(jnp.mean(s.T)) - (T_init_mean + offset)) < 1e-12
        assert offset > 0
    mae = float(np.mean(np.abs(T_sph - offset - T_exact)))
    # issue #2 asks for < 1% of Delta T = 0.2; on this glass we measure 1.8e-4 (no thermostat)
    # and 2.3e-4 (thermostat), so 1e-3 is half the bound and 4x what we reach.
    assert mae < 1e-3, mae
    # static particles: positions never change
    np.testing.assert_array_equal(np.asarray(s.vel), 0.0)
