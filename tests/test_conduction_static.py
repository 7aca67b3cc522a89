"""Static conduction (paper Sec. III A, Eq. 9; docs/equations.md §8): the periodic erf
solution, energy conservation and the order of the time integration."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.analysis import binned_profile, conduction_profile
from jaxsph.config import Config
from jaxsph.physics import eos
from jaxsph.scenes.glass import glass
from jaxsph.scenes.lattice import lattice


def _static_run(thermostat, t_end=1.0, kappa=0.01, dt_max=5e-3):
    n, rho0 = 2500, 1.5
    pos = glass(2, n, 40, 0)  # the paper's set-up: a relaxed glass (docs/equations.md §8)
    T_init = np.where(pos[:, 0] < 0.5, 0.8, 1.0)
    u = eos.internal_energy(T_init, rho0, 2.0, 1.0)  # from the nominal rho0 (docs/equations.md §8)
    cfg = Config(
        dim=2,
        n_ngb=40,
        fixed_particles=True,
        thermostat=thermostat,
        T0=0.9,
        dt_max=dt_max,
        kappa=kappa,
    )
    sim, carry = jaxsph.setup(cfg, pos, rho0 / n, u=jnp.asarray(u))
    s0 = carry.state
    sim, carry = jaxsph.advance(sim, carry, t_end)
    return s0, carry.state


@pytest.mark.parametrize("thermostat", [False, True])
@pytest.mark.slow  # ~105 s
def test_profile_matches_periodic_erf_solution(thermostat):
    s0, s = _static_run(thermostat)
    assert abs(float(s.time) - 1.0) < 1e-12
    x, T_sph, _ = binned_profile(np.asarray(s.pos[:, 0]), np.asarray(s.T), n_bins=50)
    T_exact = conduction_profile(x, 1.0, chi=0.01 / 1.5)
    if thermostat:
        # the paper's point: the thermostat removes the offset, the profile is the erf itself
        offset = 0.0
    else:
        # Eq. 9 is pairwise antisymmetric: sum m u is conserved (to roundoff, 200 steps)
        E0, E1 = float(jnp.sum(s0.mass * s0.u)), float(jnp.sum(s.mass * s.u))
        assert abs(E1 - E0) < 1e-13 * float(jnp.sum(s.mass * jnp.abs(s.u)))
        # u came from the nominal rho0, the SPH density on the glass is biased high, so
        # T = (u + a rho)/k sits above the erf by a constant (Sec. III A): fitted, positive
        offset = float(np.mean(T_sph - T_exact))
        assert 0 < offset < 0.01
    mae = float(np.mean(np.abs(T_sph - offset - T_exact)))
    # the goal is < 1% of Delta T = 0.2; on this glass we measure 1.8e-4 (no thermostat)
    # and 2.3e-4 (thermostat), so 1e-3 is half the bound and 4x what we reach.
    assert mae < 1e-3, mae


@pytest.mark.slow  # ~60 s
def test_stiff_conduction_is_limited_by_its_timestep_and_stays_exact():
    """κ = 10 (1000 times the paper's) to the same χ t as the paper's test at t = 1: the
    conduction-driven criteria (Δt ≤ η_c ρ k h² / κ, and η_u (u - u_min)/|du/dt| with du/dt
    the conduction rate) take over from Δt_max; Σ m u is still conserved and the profile
    still matches the erf solution."""
    kappa = 10.0
    s0, s = _static_run(False, t_end=1e-3, kappa=kappa, dt_max=1e-2)
    limit = float(jnp.min(0.05 * s.rho * s.h**2 / kappa))  # Config.eta_cond = 0.05
    # measured: Δt = 3.72e-5 (the u criterion) against the conduction limit 3.82e-5
    assert 0.8 * limit < float(s.dt) <= limit and int(s.step) >= 1e-3 / limit
    E0, E1 = float(jnp.sum(s0.mass * s0.u)), float(jnp.sum(s.mass * s.u))
    assert abs(E1 - E0) < 1e-13 * float(jnp.sum(s.mass * jnp.abs(s.u)))
    x, T_sph, _ = binned_profile(np.asarray(s.pos[:, 0]), np.asarray(s.T), n_bins=50)
    T_exact = conduction_profile(x, 1e-3, chi=kappa / 1.5)
    offset = float(np.mean(T_sph - T_exact))
    # the same bound as the paper-κ test above: the error is set by the glass, not by κ
    assert float(np.mean(np.abs(T_sph - offset - T_exact))) < 1e-3


def test_conduction_integration_is_second_order_in_dt():
    """Eq. 9 is integrated with half kicks from the previous and the new rate (trapezoidal,
    one conduction pass per step). Against a Δt/10 reference the error must fall by ~4 per
    halving of Δt (forward Euler with the old rate, the former static step, measured 1.1)."""
    pos = lattice(16, 2, jitter=0.05, seed=1)
    n, rho0 = len(pos), 1.5
    u = eos.internal_energy(np.where(pos[:, 0] < 0.5, 0.8, 1.0), rho0, 2.0, 1.0)
    cfg = Config(dim=2, n_ngb=24, fixed_particles=True, fixed_dt=True, dt_max=0.08)
    sim, carry = jaxsph.setup(cfg, pos, rho0 / n, u=jnp.asarray(u))
    params, t_end = cfg.params(), 0.32
    chunk = sim.chunk_fn(160)  # one compiled chunk; steps past t_end are skipped
    u_end = {}
    for dt in (0.08, 0.04, 0.02, 0.002):
        # the step takes its Δt_max from params, the first step too (no hand-set state.dt)
        out = chunk(carry, params._replace(dt_max=jnp.asarray(dt)), jnp.asarray(t_end))
        assert int(out.status.code) == 0 and abs(float(out.state.time) - t_end) < 1e-12
        u_end[dt] = out.state.u
    err = [float(jnp.max(jnp.abs(u_end[dt] - u_end[0.002]))) for dt in (0.08, 0.04, 0.02)]
    orders = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    # measured errors 4.4e-3, 1.1e-3, 2.6e-4: orders 2.04, 2.04
    assert np.all(orders > 1.8), (err, orders)
