"""Real runs that stop: a flow drives the run into the failure, nothing is edited by hand.

Both runs are 36 particles in 2D (N_ngb 22, so the start's widest h is 0.45 L), no
viscosity, conduction or thermostat, with a sinusoidal velocity v_x = A sin(2 pi x / L).
Each is advanced chunk by chunk until its status records the failure; the committed state
must be the last good one (the failing step is not committed) and the report must name the
step and the particle. The lists get three times the room they need at the start
(``capacity_multiplier = 3``), so no chunk is cut short by a list that overflows (which
:func:`jaxsph.advance` would redo with larger lists). The two cost ~30 s with a cold
compilation cache.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import Config
from jaxsph.engine import errors, step
from jaxsph.scenes.lattice import lattice

CHUNK = 100
COMMON = dict(dim=2, n_ngb=22, alpha=0.0, kappa=0.0, thermostat=False, capacity_multiplier=3.0)
MAX_CHUNKS = 20  # both runs stop well before 2000 steps


def _run_until_it_stops(cfg, rho0, amp, T, t_end):
    """(start carry, last carry): chunks of ``CHUNK`` steps until the status is not healthy."""
    pos = lattice(6, 2, jitter=0.05, seed=1)
    vel = np.zeros_like(pos)
    vel[:, 0] = amp * np.sin(2 * np.pi * pos[:, 0] / cfg.box)
    sim, start = jaxsph.setup(cfg, pos, rho0 / len(pos), vel=vel, T=T)
    carry, params, target = start, cfg.params(), jnp.asarray(t_end, jnp.float64)
    for _ in range(MAX_CHUNKS):
        carry = sim.chunk_fn(CHUNK)(carry, params, target)
        assert not bool(step.neighbour_trouble(carry.nbrs))
        if int(carry.status.code) != 0 or float(carry.state.time) >= t_end:
            break
    return start, carry


def test_a_diverging_flow_stops_the_run_when_a_support_reaches_half_the_box():
    """Around x = 0 the flow diverges (v_x = A sin 2 pi x, A = 2): the density there falls and
    h grows with rho^(-1/2) until it reaches L/2 (measured: step 315 fails, at t = 0.031)."""
    cfg = Config(**COMMON)
    start, end = _run_until_it_stops(cfg, rho0=0.5, amp=2.0, T=1.5, t_end=0.2)
    assert float(jnp.max(start.state.h)) < 0.5 * cfg.box  # set-up accepted it
    assert int(end.status.code) == errors.SUPPORT
    # the committed state is the last good one: one step before the failing step, every
    # support still below half the box
    assert int(end.status.step) == int(end.state.step) + 1
    assert float(jnp.max(end.state.h)) < 0.5 * cfg.box
    widest = int(jnp.argmax(end.state.h))
    assert widest in np.asarray(end.status.first).tolist()
    # and it is where the flow diverges: within a quarter box of x = 0 (periodic)
    x = float(end.state.pos[widest, 0])
    assert min(x, cfg.box - x) < 0.25 * cfg.box
    with pytest.raises(errors.SimulationError, match="reached half the box") as err:
        errors.raise_if_failed(end.status)
    assert err.value.step == int(end.status.step) and "t = " in str(err.value)


def test_a_converging_flow_with_loose_step_factors_stops_the_run_at_density_one_over_b():
    """At rho0 = 1.6 (b = 0.5: 1/b = 2) the flow v_x = -20 sin 2 pi x converges on x = 0.
    With the paper's step factors the pressure's divergence at 1/b stops the compression
    (rho reached 1.993 in a measured run, no failure); with step factors far above them
    (eta_courant = 3, eta_acc = 1, eta_u = 5) one step overshoots 1/b and the run stops
    there (measured: within the first 20 steps)."""
    cfg = Config(**COMMON, eta_courant=3.0, eta_acc=1.0, eta_u=5.0)
    start, end = _run_until_it_stops(cfg, rho0=1.6, amp=-20.0, T=0.5, t_end=0.05)
    assert float(jnp.max(start.state.rho)) < 1.0 / cfg.b
    assert int(end.status.code) & errors.DENSITY
    assert int(end.status.step) == int(end.state.step) + 1
    assert float(jnp.max(end.state.rho)) < 1.0 / cfg.b  # the last good state, below 1/b
    with pytest.raises(errors.SimulationError, match="density reached 1/b") as err:
        errors.raise_if_failed(end.status)
    assert err.value.step == int(end.status.step) and err.value.particles
