"""jax.grad through a >= 50-step scan with respect to kappa and alpha vs finite differences."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.config import Config

from ._systems import setup_system

N_STEPS = 50


def _problem():
    cfg = Config(dim=2, n_ngb=24, T0=1.3, fixed_dt=True, dt_max=1e-3, h_iters=2)
    sim, carry = setup_system(cfg, 14, T=1.3, vel_amp=0.3, jitter=0.15, seed=2)
    # a rough temperature field for conduction to smooth
    rng = np.random.default_rng(9)
    u = carry.state.u + 0.1 * jnp.asarray(rng.uniform(-1, 1, carry.state.u.shape))
    carry = carry._replace(state=carry.state._replace(u=u))
    return cfg, sim, carry


def _observables(sim, carry, params):
    out = sim.run_steps(carry, params, N_STEPS)
    s = out.state
    T = (s.u + params.a * s.rho) / params.k_B
    return jnp.mean((T - jnp.mean(T)) ** 2), 0.5 * jnp.sum(s.mass * jnp.sum(s.vel**2, axis=1))


def test_grad_wrt_kappa_and_alpha_matches_central_differences():
    cfg, sim, carry = _problem()
    p0 = cfg.params()
    out = sim.run_steps(carry, p0, N_STEPS)
    assert int(out.status.code) == 0 and int(out.state.step) == N_STEPS  # a real 50-step run

    def obs(kappa, alpha, which):
        return _observables(sim, carry, p0._replace(kappa=kappa, alpha=alpha))[which]

    f = jax.jit(obs, static_argnums=2)
    g = jax.jit(jax.grad(obs, argnums=(0, 1)), static_argnums=2)
    k0, a0 = p0.kappa, p0.alpha
    for which in (0, 1):
        gk, ga = g(k0, a0, which)
        ek, ea = 1e-4 * k0, 1e-4 * a0
        fd_k = (f(k0 + ek, a0, which) - f(k0 - ek, a0, which)) / (2 * ek)
        fd_a = (f(k0, a0 + ea, which) - f(k0, a0 - ea, which)) / (2 * ea)
        # central differences with a 1e-4 relative step: truncation ~1e-8 relative, roundoff
        # ~1e-16 / 1e-4 = 1e-12; the 1e-4 tolerance of the issue is therefore a real check
        assert abs(float(gk) - float(fd_k)) <= 1e-4 * abs(float(fd_k)), (which, gk, fd_k)
        assert abs(float(ga) - float(fd_a)) <= 1e-4 * abs(float(fd_a)), (which, ga, fd_a)
    # conduction really acts on the temperature variance: the kappa derivative is negative
    assert float(g(k0, a0, 0)[0]) < 0
