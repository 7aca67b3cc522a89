"""Pairwise conservation of the SPH equations on a disordered system (docs/equations.md §4, §5)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.config import Config
from jaxsph.physics import forces

from ._systems import setup_system


def _rates(cfg, carry, vel_amp, seed=3):
    s = carry.state
    rng = np.random.default_rng(seed)
    # a rough temperature field and random velocities make every term work
    T = s.T * (1 + 0.2 * rng.uniform(-1, 1, s.T.shape))
    from jaxsph.physics import eos

    P = eos.pressure(s.rho, T, cfg.a, cfg.b, cfg.k_B)
    c = eos.sound_speed(s.rho, T, cfg.a, cfg.b, cfg.k_B)
    vel = jnp.asarray(rng.normal(0, vel_amp, s.vel.shape))
    r = forces.hydro_pass(
        s.pos,
        vel,
        s.mass,
        s.h,
        s.rho,
        s.f,
        T,
        P,
        c,
        *carry.nbrs.pairs.padded(),
        cfg.box,
        cfg.params(),
        use_viscosity=True,
        use_conduction=True,
    )
    return s, vel, r


@pytest.mark.parametrize(
    "dim,n_side,n_ngb", [(2, 24, 40), pytest.param(3, 9, 50, marks=pytest.mark.slow)]
)
def test_momentum_and_energy_are_conserved_pairwise(dim, n_side, n_ngb):
    cfg = Config(dim=dim, n_ngb=n_ngb)
    _, carry = setup_system(cfg, n_side, T=1.0, jitter=0.3)
    s, vel, r = _rates(cfg, carry, 0.5)
    m = s.mass[:, None]
    # float64 sums of O(N K) terms of either sign: roundoff ~ 1e-16 sqrt(N K) << 1e-12
    mom = jnp.abs(jnp.sum(m * r.acc, axis=0)) / jnp.sum(jnp.abs(m * r.acc), axis=0)
    assert float(jnp.max(mom)) < 1e-12
    power = s.mass * (jnp.sum(vel * r.acc, axis=1) + r.dudt + r.dudt_cond)
    assert abs(float(jnp.sum(power))) / float(jnp.sum(jnp.abs(power))) < 1e-10
    cond = s.mass * r.dudt_cond
    assert abs(float(jnp.sum(cond))) / float(jnp.sum(jnp.abs(cond))) < 1e-12


def test_viscous_heating_is_non_negative_for_every_particle():
    cfg = Config(dim=2, n_ngb=40)
    _, carry = setup_system(cfg, 24, T=1.0, jitter=0.3)
    s = carry.state
    params = cfg.params()

    def dudt(vel, visc):
        return forces.hydro_pass(
            s.pos,
            vel,
            s.mass,
            s.h,
            s.rho,
            s.f,
            s.T,
            s.P,
            s.c,
            *carry.nbrs.pairs.padded(),
            cfg.box,
            params,
            use_viscosity=visc,
            use_conduction=False,
        ).dudt

    vel = jnp.asarray(np.random.default_rng(5).normal(0, 0.5, s.vel.shape))
    heating = dudt(vel, True) - dudt(vel, False)
    assert float(jnp.min(heating)) >= -1e-14 * float(jnp.max(jnp.abs(heating)))
    assert float(jnp.max(heating)) > 0  # some pairs approach: the term is really there
    # a uniform velocity has no relative motion: no viscous heating (Galilean invariance)
    uniform = jnp.full_like(vel, 0.3)
    assert float(jnp.max(jnp.abs(dudt(uniform, True) - dudt(uniform, False)))) == 0.0
