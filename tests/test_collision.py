"""The colliding-slab scene (strong compression towards rho = 1/b)."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import ConfigError


def test_slabs_start_at_their_densities_with_zero_momentum():
    s = jaxsph.build_scene("collision", n=2000, v_impact=3.0)
    x, vx = s.pos[:, 0], s.vel[:, 0]
    # equal and opposite slabs: total momentum zero to roundoff
    assert abs(float(np.sum(s.mass * vx))) < 1e-12 * float(np.sum(s.mass * np.abs(vx)))
    # number density of the left slab: within the lattice rounding (one column in ~10) of 1.45
    left = np.abs(x - 0.25) < 0.1
    rho_left = s.mass[0] * np.count_nonzero(left) / 0.2
    assert abs(rho_left / 1.45 - 1.0) < 0.1
    assert np.all(vx[left] == 3.0) and np.all(vx[np.abs(x - 0.75) < 0.1] == -3.0)


def test_bad_slab_width_is_one_line():
    with pytest.raises(ConfigError, match="invalid width = 0.6"):
        jaxsph.build_scene("collision", width=0.6)


@pytest.mark.slow  # 30 s; benchmarks/stability_matrix.py runs the collisions
def test_a_short_collision_conserves_energy_and_momentum():
    sim, carry = jaxsph.setup_scene("collision", n=400, n_ngb=20, v_impact=3.0)
    s0 = carry.state
    sim, carry = jaxsph.advance(sim, carry, 0.02)
    s = carry.state

    def energy(st):
        return float(jnp.sum(st.mass * (0.5 * jnp.sum(st.vel**2, axis=1) + st.u)))

    # KDK with adaptive Δt: |ΔE|/E_kin measured 1.6e-5 over 22 steps; the bound is 6x that
    e_kin = float(jnp.sum(0.5 * s0.mass * jnp.sum(s0.vel**2, axis=1)))
    assert abs(energy(s) - energy(s0)) < 1e-4 * e_kin
    p = jnp.sum(s.mass[:, None] * s.vel, axis=0)
    assert float(jnp.max(jnp.abs(p))) < 1e-12 * float(jnp.sum(s.mass * jnp.abs(s.vel[:, 0])))
    assert float(jnp.max(s.rho)) > float(jnp.max(s0.rho))  # the shock compresses
