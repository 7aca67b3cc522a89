"""Density summation, h solve, grad-h factor and Dehnen-Aly correction
(docs/equations.md §2, §3).

Every set-up compiles its neighbour search for its own particle layout, so the module sets up
five systems once and every test reads them: per dimension a jittered one and the perfect
lattice (3D: with and without the bias correction)."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import Config
from jaxsph.neighbours.pairs import pair_separations
from jaxsph.physics import density, kernel

from ._systems import setup_system

#: dim -> (lattice side, N_ngb): 900 particles in 2D, 1000 in 3D
SIZES = {2: (30, 40), 3: (10, 50)}
#: the 2D configuration also runs the step test (thermostat at T0, Δt_max binding)
CONFIGS = {
    2: Config(dim=2, n_ngb=40, bias_correction=False, T0=0.8, thermostat=True, dt_max=5e-4),
    3: Config(dim=3, n_ngb=50, bias_correction=False),
}

_SYSTEMS = {}


def _system(dim, jitter, bias_correction=False):
    """(sim, carry) at T = 1.3, set up once per module."""
    key = (dim, jitter, bias_correction)
    if key not in _SYSTEMS:
        cfg = CONFIGS[dim].replace(bias_correction=bias_correction)
        _SYSTEMS[key] = setup_system(cfg, SIZES[dim][0], T=1.3, jitter=jitter)
    return _SYSTEMS[key]


def _brute_force_density(pos, h, m, dim):
    d = pos[:, None, :] - pos[None, :, :]
    d -= np.round(d)  # unit box minimum image
    r = np.sqrt((d**2).sum(-1))
    return (m[None, :] * np.asarray(kernel.w(r, h[:, None], dim))).sum(1)


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_h_solve_residual_and_density_against_all_pairs(dim):
    n_ngb = SIZES[dim][1]
    _, carry = _system(dim, 0.3)
    s = carry.state
    m = np.asarray(s.mass)
    # fixed-kernel-mass condition V_d h^d rho = N_ngb m to 1e-6 relative (the h_tol)
    resid = kernel.volume_factor(dim) * s.h**dim * s.rho / (n_ngb * m) - 1
    assert float(jnp.max(jnp.abs(resid))) < 1e-6
    # the neighbour machinery loses no pair: O(N^2) sum at the same h agrees to roundoff
    bf = _brute_force_density(np.asarray(s.pos), np.asarray(s.h), m, dim)
    np.testing.assert_allclose(np.asarray(s.rho), bf, rtol=1e-12)


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_perfect_lattice_density(dim):
    _, carry = _system(dim, 0.0)
    rho = carry.state.rho
    # all sites are equivalent: uniform to roundoff; the summation bias of C4 at these small
    # neighbour numbers (Dehnen & Aly 2012) is positive and a few per cent: < 1% (2D), < 3% (3D)
    assert float(jnp.std(rho)) < 1e-12
    bias = float(jnp.mean(rho)) / 0.5 - 1
    assert 0 < bias < (1e-2 if dim == 2 else 3e-2)
    if dim == 3:  # the Dehnen-Aly correction removes part of the bias
        _, corr = _system(3, 0.0, bias_correction=True)
        assert abs(float(jnp.mean(corr.state.rho)) / 0.5 - 1) < bias


def test_drho_dh_matches_finite_difference():
    _, carry = _system(2, 0.3)
    s, (idx, mask) = carry.state, carry.nbrs.pairs.padded()
    _, r2 = pair_separations(s.pos, idx, 1.0)
    rho, drho = density.summation(r2, mask, s.mass, idx, s.h, 2)
    eps = 1e-6 * s.h
    rp, _ = density.summation(r2, mask, s.mass, idx, s.h + eps, 2)
    rm, _ = density.summation(r2, mask, s.mass, idx, s.h - eps, 2)
    # pairs never cross the support at h +- eps here (the list reaches 1.1 h), so FD is clean
    np.testing.assert_allclose(drho, (rp - rm) / (2 * eps), rtol=1e-6)
    f = density.grad_h_factor(rho, drho, s.h, 2)
    np.testing.assert_allclose(f, 1 / (1 + s.h * drho / (2 * rho)), rtol=1e-14)


@pytest.mark.slow  # a 3D set-up: ~44 s on 2 loaded cores (the 2D density tests stay)
def test_bias_correction_3d():
    # docs/equations.md §2: eps(250) = 3.158e-3; correction = eps m W(0, h); at N_ngb = 250 it is
    # 2.6e-4 rho
    assert abs(float(density.bias_epsilon(250.0)) - 3.158e-3) < 1e-6
    # the lattice systems of test_perfect_lattice_density (the identity holds at any positions)
    _, c_on = _system(3, 0.0, bias_correction=True)
    _, c_off = _system(3, 0.0)
    s = c_on.state
    # at the same target kernel mass, the corrected density is solved at a larger h; check the
    # corrected value directly at the converged h:
    idx, mask = c_on.nbrs.pairs.padded()
    _, r2 = pair_separations(s.pos, idx, 1.0)
    raw, _ = density.summation(r2, mask, s.mass, idx, s.h, 3)
    expect = raw - density.bias_epsilon(50.0) * s.mass * kernel.w_self(s.h, 3)
    np.testing.assert_allclose(s.rho, expect, rtol=1e-12)
    assert float(jnp.mean(c_on.state.h)) > float(jnp.mean(c_off.state.h))


def test_linearised_step_density_matches_exact_summation():
    # the time step takes rho from one summation at the predicted h plus a linearised Newton
    # step; it must agree with the exact sum at the final h to the h tolerance (1e-6). The
    # jittered 2D particles of the tests above (the same set-up programs), at T0 = 0.8 in a
    # random flow, 40 steps of Δt_max
    cfg = CONFIGS[2]
    sim, carry = setup_system(cfg, SIZES[2][0], T=0.8, vel_amp=0.3, jitter=0.3)
    sim, carry = jaxsph.advance(sim, carry, 0.02)
    s, (idx, mask) = carry.state, carry.nbrs.pairs.padded()
    _, r2 = pair_separations(s.pos, idx, 1.0)
    exact, _ = density.summation(r2, mask, s.mass, idx, s.h, 2)
    assert int(s.step) == 40
    np.testing.assert_allclose(np.asarray(s.rho), np.asarray(exact), rtol=1e-6)
