"""Failure detection inside the scan: the bad step is not committed and the report names it."""

import jax.numpy as jnp
import pytest

from jaxsph import errors, integrate
from jaxsph.config import Config

from ._systems import setup_system


@pytest.fixture(scope="module")
def system():
    cfg = Config(dim=2, n_ngb=20, T0=0.9, dt_max=5e-4)
    return setup_system(cfg, 12, T=0.9, jitter=0.2)


def _one_chunk(sim, carry):
    return sim.chunk_fn(5)(carry, sim.cfg.params(), jnp.asarray(1.0))


def test_nan_is_caught_at_the_step_and_the_last_good_state_is_kept(system):
    sim, carry = system
    bad = carry.state._replace(vel=carry.state.vel.at[0, 0].set(jnp.nan))
    out = _one_chunk(sim, carry._replace(state=bad))
    assert int(out.status.code) & errors.NAN
    # the NaN reaches the neighbours of particle 0 within the step, not the whole box
    assert int(out.status.step) == 1 and int(out.status.first[0]) == 0
    assert 1 <= int(out.status.count) < carry.state.n
    assert int(out.state.step) == 0  # nothing committed
    with pytest.raises(errors.SimulationError, match="step 1.*NaN"):
        errors.raise_if_failed(out.status)


def test_temperature_below_zero_is_reported(system):
    sim, carry = system
    s = carry.state
    u = s.u.at[3].set(-2.0 * s.rho[3] - 0.5)  # T = (u + a rho) / k < 0
    out = _one_chunk(sim, carry._replace(state=s._replace(u=u)))
    assert int(out.status.code) & errors.TEMPERATURE
    assert int(out.status.first[0]) == 3 and int(out.status.count) >= 1


def test_advance_raises_with_step_time_and_particles(system):
    sim, carry = system
    s = carry.state
    u = s.u.at[5].set(-2.0 * s.rho[5] - 0.5)
    with pytest.raises(errors.SimulationError) as e:
        integrate.advance(sim, carry._replace(state=s._replace(u=u)), 0.01)
    assert e.value.step == 1 and 5 in e.value.particles and "t = " in str(e.value)
