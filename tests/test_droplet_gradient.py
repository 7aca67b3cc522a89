"""The Laplace pressure of a droplet differentiated with respect to the van der Waals a by
reverse mode through a short rollout, against central differences (docs/droplets.md)."""

import jax
import jax.numpy as jnp
import pytest

import jaxsph
from jaxsph import check, scenes
from jaxsph.analysis.surface import laplace_pressure


@pytest.mark.slow
def test_laplace_pressure_gradient_in_a_matches_central_differences():
    """A 2D droplet (N ≈ 600, R = 0.2, cohesion_range 1.5, float64) run 0.05 on the host, then
    ΔP = mean P inside - mean P outside over fixed bulk sets after 10 steps: d ΔP / da by
    jax.grad against central differences with relative step 1e-5. The difference (truncation
    ~1e-10, rounding ~1e-16 / 1e-5 relative) is set at 1e-5 relative, the level
    docs/gradients.md reports for the engine's parameters (6e-7) with a margin for the
    adaptive Δt; 87 s on a shared 2-core CPU, mostly compilation."""
    scene = scenes.get_scene("droplet")
    params = scenes.resolve(scene, {"n": 600, "radius": 0.2, "cohesion_range": 1.5})
    setup = scene.build(params)
    cfg = setup.config
    sim, carry = jaxsph.setup(cfg, setup.pos, setup.mass, T=setup.T)
    sim, carry = jaxsph.advance(sim, carry, 0.05)
    s = carry.state
    lap = laplace_pressure(
        s.pos, s.rho, s.T, s.h, s.mass, cfg.box, rho_coh=s.rho_coh, a=cfg.a, b=cfg.b
    )
    inside, outside = jnp.asarray(lap["inside"]), jnp.asarray(lap["outside"])
    assert int(inside.sum()) > 20 and int(outside.sum()) > 20
    p0 = sim.cfg.params()

    def delta_p(a):
        p = p0._replace(a=a)
        c = jaxsph.rollout(sim, carry, p, 10)
        st = c.state
        P = st.rho * p.k_B * st.T / (1.0 - p.b * st.rho) - a * st.rho_coh**2
        mean_in = jnp.sum(jnp.where(inside, P, 0.0)) / jnp.sum(inside)
        mean_out = jnp.sum(jnp.where(outside, P, 0.0)) / jnp.sum(outside)
        return mean_in - mean_out, c

    g, c = jax.jit(jax.grad(delta_p, has_aux=True))(p0.a)
    check(c, 10, start=carry)
    fwd = jax.jit(lambda a: delta_p(a)[0])
    d = 1e-5 * float(p0.a)
    fd = (float(fwd(p0.a + d)) - float(fwd(p0.a - d))) / (2 * d)
    assert float(g) == pytest.approx(fd, rel=1e-5)
