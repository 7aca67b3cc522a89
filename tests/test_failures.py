"""Failure detection inside the scan: the bad step is not committed and the report names it.

One compiled simulation serves the module (one configuration, one start, one chunk length):
a spinodal quench (T = 0.8 at rho = 0.5, conduction off) with fixed steps at 0.8 of the
start's Eq. 13 criterion. The NaN and temperature checks do not depend on how Δt is chosen."""

import jax.numpy as jnp
import pytest

import jaxsph
from jaxsph.config import Config
from jaxsph.engine import errors
from jaxsph.physics import timestep

from ._systems import setup_system

#: every chunk of the module has this length (one compilation)
CHUNK = 50


def _criterion(sim, carry):
    """The smallest Eq. 13 step min_i Δt_i of the carried state."""
    s = carry.state
    cfg = sim.cfg
    dt_i = timestep.of_config(s, cfg.params(), cfg)
    return float(jnp.min(dt_i))


@pytest.fixture(scope="module")
def system():
    """(sim, carry, dt): fixed steps dt = 0.8 min_i Δt_i of the start, whose criteria are
    read off an adaptive set-up of the same particles (set-up only: nothing is compiled for
    its steps)."""
    cfg = Config(dim=2, n_ngb=20, T0=0.8, dt_max=1.0, kappa=0.0)
    probe = setup_system(cfg, 12, T=0.8, jitter=0.2)
    dt = 0.8 * _criterion(*probe)
    sim, carry = setup_system(cfg.replace(fixed_dt=True, dt_max=dt), 12, T=0.8, jitter=0.2)
    assert sim.spec == probe[0].spec  # the same start: the same lists
    return sim, carry, dt


def _one_chunk(sim, carry, params=None):
    # float64 (not weakly typed) arguments, as the host loop passes them: one compilation
    params = sim.cfg.params() if params is None else params
    return sim.chunk_fn(CHUNK)(carry, params, jnp.asarray(1.0, jnp.float64))


def test_nan_is_caught_at_the_step_and_the_last_good_state_is_kept(system):
    sim, carry, _ = system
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
    sim, carry, _ = system
    s = carry.state
    u = s.u.at[3].set(-2.0 * s.rho[3] - 0.5)  # T = (u + a rho) / k < 0
    out = _one_chunk(sim, carry._replace(state=s._replace(u=u)))
    assert int(out.status.code) & errors.TEMPERATURE
    assert int(out.status.first[0]) == 3 and int(out.status.count) >= 1


def test_advance_raises_with_step_time_and_particles(system):
    sim, carry, _ = system
    s = carry.state
    u = s.u.at[5].set(-2.0 * s.rho[5] - 0.5)
    with pytest.raises(errors.SimulationError) as e:
        jaxsph.advance(sim, carry._replace(state=s._replace(u=u)), 0.01, steps_per_chunk=CHUNK)
    assert e.value.step == 1 and 5 in e.value.particles and "t = " in str(e.value)


def test_a_forced_step_above_the_criteria_stops_at_the_first_step(system):
    # the adaptive run's first step is min_i Δt_i; forcing 2.5 times that is refused at step 1
    # (the step is taken, then rejected: the initial state stays the last good one)
    sim, carry, dt = system
    params = sim.cfg.params()._replace(dt_max=jnp.asarray(2.5 * dt / 0.8, jnp.float64))
    out = _one_chunk(sim, carry, params)
    assert int(out.status.code) & errors.DT_FORCED and int(out.status.step) == 1
    assert int(out.state.step) == 0
    with pytest.raises(errors.SimulationError, match="step 1.*fixed_dt"):
        errors.raise_if_failed(out.status)


def test_a_forced_step_overtaken_by_the_flow_stops_the_run_with_a_good_state(system):
    # a spinodal quench speeds up: a Δt forced at 0.8 of the initial criterion is exceeded
    # later; the run stops there, keeping the last good state
    sim, carry, dt = system
    out = carry
    for _ in range(8):  # 400 steps at most
        out = _one_chunk(sim, out)
        if int(out.status.code):
            break
    assert int(out.status.code) == errors.DT_FORCED and int(out.status.step) > 1
    # the kept state is the last one that obeys the criterion, one step before the stop
    assert int(out.state.step) == int(out.status.step) - 1
    assert bool(jnp.all(jnp.isfinite(out.state.u))) and _criterion(sim, out) >= dt
    with pytest.raises(errors.SimulationError, match="fixed_dt") as e:
        jaxsph.advance(sim, carry, 1.0, steps_per_chunk=CHUNK)
    assert e.value.step == int(out.status.step)
