"""The pressure force is the exact gradient of the isentropic energy (paper Eqs. 5-7, 11, 12).

With c_v = k the van der Waals isentropes are T (1/rho - b) = C (docs/equations.md §6), so with
viscosity and conduction off U(x) = sum_i m_i u_i(rho_i(x)), u = k C_i rho / (1 - b rho) - a rho,
with du/drho = P/rho^2 along each particle's isentrope. The grad-h equations of motion must give
m_i a_i = -dU/dx_i, with rho(x) through the fixed-kernel-mass h solve.

U is built independently of the engine's density code: an all-pairs density sum (kernel W
only), the Dehnen-Aly self term written out, h solved by Newton with autodiff slopes and
differentiated implicitly (one Newton step from the converged h* with the slope held fixed
gives dh/dx = -F_x / F_h exactly at F = 0). The engine's dh-derivatives, grad-h factor and
pair forces are what is tested.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph.config import Config, ConfigError
from jaxsph.physics import density, eos, forces, kernel
from jaxsph.scenes.lattice import lattice

T_INIT = 1.5
#: dim -> (lattice side, N_ngb): 40, 144 and 216 particles
SYSTEMS = {1: (40, 8), 2: (12, 30), 3: (6, 30)}


def _all_pairs_density(pos, mass, h, eps, box):
    """rho_i = sum_j m_j W(r_ij, h_i) - eps m_i W(0, h_i) over all minimum-image pairs."""
    n, dim = pos.shape
    d = pos[:, None, :] - pos[None, :, :]
    d = d - box * jnp.round(d / box)
    off = ~jnp.eye(n, dtype=bool)
    r = jnp.sqrt(jnp.where(off, jnp.sum(d * d, axis=-1), 1.0))
    w = jnp.where(off, kernel.w(r, h[:, None], dim), 0.0)
    return jnp.sum(mass[None, :] * w, axis=1) + (1.0 - eps) * mass * kernel.w_self(h, dim)


def _residual(h, x, mass, eps, box, n_ngb):
    """F_i(h_i, x) = ln(V h_i^d rho_i / (N_ngb m_bar)), the fixed-kernel-mass condition."""
    dim = x.shape[1]
    target = n_ngb * jnp.mean(mass) / kernel.volume_factor(dim)
    return jnp.log(h**dim * _all_pairs_density(x, mass, h, eps, box) / target)


def _slope(h, x, *args):
    """dF_i/dh_i by autodiff (F_i depends on h_i only)."""
    return jax.jvp(lambda hh: _residual(hh, x, *args), (h,), (jnp.ones_like(h),))[1]


@jax.jit
def _h_star(h, x, mass, eps, box, n_ngb):
    """Newton to roundoff from ``h``; returns (h*, dF/dh at h*, max |F(h*)|)."""
    args = (mass, eps, box, n_ngb)

    def newton(_, hh):
        return hh - _residual(hh, x, *args) / _slope(hh, x, *args)

    h = jax.lax.fori_loop(0, 30, newton, h)
    return h, _slope(h, x, *args), jnp.max(jnp.abs(_residual(h, x, *args)))


@jax.jit
def _energy_and_gradient(x, h, slope, C, mass, eps, box, n_ngb, a, b, k_B):
    """U(x) = sum m u(rho(x)) on the isentropes C and -dU/dx, h(x) implicit: one Newton step
    from h* with the slope held fixed has dh/dx = -F_x / F_h at F(h*) = 0."""

    def energy(xx):
        hx = h - _residual(h, xx, mass, eps, box, n_ngb) / slope
        rho = _all_pairs_density(xx, mass, hx, eps, box)
        return jnp.sum(mass * (k_B * C * rho / (1.0 - b * rho) - a * rho))

    return jax.value_and_grad(energy)(x)


def _energy_gradient(cfg, mass, C, h_start, pos):
    """(U, dU/dx) at ``pos`` along the isentropes C (h solved here from ``h_start``)."""
    eps = float(density.bias_epsilon(cfg.n_ngb)) if cfg.use_bias_correction else 0.0
    args = (mass, eps, cfg.box, cfg.n_ngb)
    h, slope, res = _h_star(h_start, pos, *args)
    assert float(res) < 1e-14
    return _energy_and_gradient(pos, h, slope, C, *args, cfg.a, cfg.b, cfg.k_B)


def _engine_acc(cfg, pairs, s, dens, C):
    """Engine accelerations (forces.all_rates) with T on the isentropes at ``dens.rho``."""
    p = cfg.params()
    rho = dens.rho
    T = C * rho / (1.0 - cfg.b * rho)
    P = eos.pressure(rho, T, p.a, p.b, p.k_B)
    c = eos.sound_speed(rho, T, p.a, p.b, p.k_B)
    r = forces.all_rates(
        pairs, s.pos, s.vel, s.mass, dens.h, rho, dens.f, T, P, c, cfg.box, p,
        use_viscosity=False, use_conduction=False,
    )  # fmt: skip
    return r


def _rel_error(mass, acc, grad_u):
    force = mass[:, None] * acc
    return float(jnp.max(jnp.abs(force + grad_u)) / jnp.max(jnp.abs(force)))


_SYSTEMS = {}


def _system(dim):
    """(cfg, sim, carry) set up once per dimension, with the bias correction on (it has the
    larger h, so its neighbour list also serves the uncorrected variant). These systems are
    valid runs: a refusal by ``setup`` is a regression and fails every test that uses it
    (the error kept, so the set-up is not retried per test)."""
    if dim not in _SYSTEMS:
        n_side, n_ngb = SYSTEMS[dim]
        cfg = Config(
            dim=dim, n_ngb=n_ngb, viscosity=False, conduction=False, bias_correction=True,
            h_tol=1e-13,
        )  # fmt: skip
        pos = lattice(n_side, dim, jitter=0.15, seed=1)
        try:
            _SYSTEMS[dim] = (cfg, *jaxsph.setup(cfg, pos, 0.5 / len(pos), T=T_INIT))
        except ConfigError as err:
            _SYSTEMS[dim] = err
    if isinstance(_SYSTEMS[dim], ConfigError):
        pytest.fail(f"setup(dim={dim}) refuses a valid run: {_SYSTEMS[dim]}")
    return _SYSTEMS[dim]


def _solve(cfg, sim, carry, pos, h0, linearised=False):
    return density.solve_h(
        pos, carry.state.mass, h0, carry.nbrs.hydro, cfg.box, cfg.params().n_ngb, cfg,
        carry.nbrs.h_ref * (1.0 + sim.spec.margin), cfg.h_init_iters, cfg.h_extra_iters,
        linearised=linearised,
    )  # fmt: skip


@pytest.mark.parametrize(
    "dim", [pytest.param(1, marks=pytest.mark.slow), 2, pytest.param(3, marks=pytest.mark.slow)]
)
def test_pressure_force_is_minus_energy_gradient(dim):
    cfg_on, sim, carry = _system(dim)
    s = carry.state
    errors = {}
    for name, cfg in (
        ("corrected", cfg_on),  # default bias_dh_consistent = True
        ("uncorrected", cfg_on.replace(bias_correction=False)),
        ("gadget4", cfg_on.replace(bias_dh_consistent=False)),
    )[: 3 if dim == 3 else 2]:
        dens = _solve(cfg, sim, carry, s.pos, s.h)
        assert float(jnp.max(dens.residual)) < 1e-13
        C = s.T * (1.0 / dens.rho - cfg.b)  # the isentrope through (T, rho) of each particle
        U, grad_u = _energy_gradient(cfg, s.mass, C, dens.h, s.pos)
        # the all-pairs density reproduces the engine's: U = sum m (k T - a rho) at this point
        E = float(jnp.sum(s.mass * eos.internal_energy(s.T, dens.rho, cfg.a, cfg.k_B)))
        assert abs(float(U) - E) < 1e-13 * abs(E)
        errors[name] = _rel_error(
            s.mass, _engine_acc(cfg, carry.nbrs.pairs, s, dens, C).acc, grad_u
        )
        if name == "corrected":  # the set-up state is this configuration's own
            errors["setup"] = _rel_error(s.mass, s.acc, grad_u)
    print(f"dim={dim}: max |m a + dU/dx| / max |m a| = {errors}")
    # float64: sums of ~N_ngb terms, roundoff ~1e-15; the issue asks for 1e-12
    assert errors["corrected"] < 1e-12
    assert errors["uncorrected"] < 1e-12
    assert errors["setup"] < 1e-12
    if dim == 3:
        # Gadget-4's d rho/dh without the self term's derivative is not the gradient, and the
        # test sees it: measured 0.21 at N_ngb = 30 (eps = 0.089; 3e-2 in 2D, 0.3 in 1D)
        assert errors["gadget4"] > 1e-2


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_linearised_h_solve_force_error(dim):
    """The per-step solve (one summation at the continuity-predicted h plus one linearised
    Newton step; rho = N m / (V h^d), f from the summation at the predicted h) against -dU/dx
    after a drift of dt with a random velocity field (bias correction on)."""
    cfg, sim, carry = _system(dim)
    s = carry.state
    rng = np.random.default_rng(4)
    vel = jnp.asarray(rng.normal(0.0, 0.3, s.pos.shape))
    dt = 2e-3  # 20 dt_max: a larger drift than any step of a run
    C = s.T * (1.0 / s.rho - cfg.b)
    rates = _engine_acc(cfg, carry.nbrs.pairs, s._replace(vel=vel), s, C)
    pos1 = jnp.mod(s.pos + dt * vel, cfg.box)
    h_guess = s.h * jnp.exp(-dt * rates.drho_dt / (s.rho * dim))  # the step's predictor
    exact = _solve(cfg, sim, carry, pos1, h_guess)
    lin = _solve(cfg.replace(h_tol=1e-6), sim, carry, pos1, h_guess, linearised=True)
    g2 = float(jnp.max(lin.residual))
    assert 0 < g2 < 1e-6  # the linearised branch was taken (else the full solve runs)
    _, grad_u = _energy_gradient(cfg, s.mass, C, exact.h, pos1)
    s1 = s._replace(pos=pos1)
    err_exact = _rel_error(s.mass, _engine_acc(cfg, carry.nbrs.pairs, s1, exact, C).acc, grad_u)
    err_lin = _rel_error(s.mass, _engine_acc(cfg, carry.nbrs.pairs, s1, lin, C).acc, grad_u)
    print(f"dim={dim}: max g^2 = {g2:.3g}, exact {err_exact:.3g}, linearised {err_lin:.3g}")
    assert err_exact < 1e-12
    # rho is off by O(g^2) and f (taken at the predicted h) by O(g): the force error is
    # O(|g|) = O(sqrt(g^2)) with an O(1) factor (d ln f / d ln h); measured ~0.1 sqrt(g^2)
    assert err_lin < 2.0 * np.sqrt(g2)


#: the cohesion option's λ and dim -> (lattice side, N_ngb): 400 and 1000 particles, λ h < L/2
LAMBDA = 2.0
COHESION_SYSTEMS = {2: (20, 20), 3: (10, 40)}


@jax.jit
def _cohesive_energy_and_gradient(x, h, slope, C, mass, eps, eps_coh, box, n_ngb, a, b, k_B):
    """U(x) = sum m [u_th(rho(x)) on the isentropes C - a rho_bar(x)], rho_bar summed with
    H = λ h(x) (its own Dehnen-Aly term ``eps_coh``), and -dU/dx; h(x) implicit as above."""

    def energy(xx):
        hx = h - _residual(h, xx, mass, eps, box, n_ngb) / slope
        rho = _all_pairs_density(xx, mass, hx, eps, box)
        rho_bar = _all_pairs_density(xx, mass, LAMBDA * hx, eps_coh, box)
        return jnp.sum(mass * (k_B * C * rho / (1.0 - b * rho) - a * rho_bar))

    return jax.value_and_grad(energy)(x)


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_cohesive_force_is_minus_energy_gradient(dim):
    """With cohesion_range = λ = 2 (jaxsph.physics.cohesion) the force, the grad-h terms with the
    thermal pressure plus the long-range and zeta terms, is -dU/dx of the energy built here
    independently, H = λ h(x) differentiated through the h solve (bias correction on)."""
    from jaxsph.physics import cohesion

    n_side, n_ngb = COHESION_SYSTEMS[dim]
    cfg = Config(
        dim=dim, n_ngb=n_ngb, viscosity=False, conduction=False, bias_correction=True,
        h_tol=1e-13, cohesion_range=LAMBDA,
    )  # fmt: skip
    pos = lattice(n_side, dim, jitter=0.15, seed=1)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / len(pos), T=T_INIT)
    s, p = carry.state, cfg.params()
    dens = _solve(cfg, sim, carry, s.pos, s.h)
    assert float(jnp.max(dens.residual)) < 1e-13
    C = s.T * (1.0 / dens.rho - cfg.b)
    eps = float(density.bias_epsilon(cfg.n_ngb))
    eps_coh = float(density.bias_epsilon(cfg.n_ngb * LAMBDA**dim))
    args = (s.mass, eps, cfg.box, cfg.n_ngb)
    h, slope, res = _h_star(dens.h, s.pos, *args)
    assert float(res) < 1e-14
    U, grad_u = _cohesive_energy_and_gradient(
        s.pos, h, slope, C, s.mass, eps, eps_coh, cfg.box, cfg.n_ngb, cfg.a, cfg.b, cfg.k_B
    )
    coh = cohesion.cohesive_density(
        s.pos, s.mass, dens.h, dens.rho, dens.f, carry.nbrs.pairs, cfg.box, p.n_ngb, cfg,
        vel=s.vel, a=p.a,
    )  # fmt: skip
    # the engine's rho_bar is this test's (U = sum m (k T - a rho_bar) at this point)
    E = float(jnp.sum(s.mass * (cfg.k_B * s.T - cfg.a * coh.rho)))
    assert abs(float(U) - E) < 1e-13 * abs(E)
    T = C * dens.rho / (1.0 - cfg.b * dens.rho)
    P, c = cohesion.force_eos(dens.rho, T, p)
    hydro = carry.nbrs.hydro  # the short list (support h); the long one is carry.nbrs.pairs
    assert carry.nbrs.short is not None
    r = cohesion.add_long_range(forces.all_rates(
        hydro, s.pos, s.vel, s.mass, dens.h, dens.rho, dens.f, T, P, c, cfg.box, p,
        use_viscosity=False, use_conduction=False, cohesion_zeta=coh.zeta,
    ), coh)  # fmt: skip
    err = _rel_error(s.mass, r.acc, grad_u)
    err_setup = _rel_error(s.mass, s.acc, grad_u)
    # without the zeta terms (H's dependence on h(x)) the force is not the gradient
    r0 = cohesion.add_long_range(forces.all_rates(
        hydro, s.pos, s.vel, s.mass, dens.h, dens.rho, dens.f, T, P, c, cfg.box, p,
        use_viscosity=False, use_conduction=False, cohesion_zeta=0.0 * coh.zeta,
    ), coh)  # fmt: skip
    err_no_zeta = _rel_error(s.mass, r0.acc, grad_u)
    print(f"dim={dim}: cohesive force error {err:.3g} (set-up {err_setup:.3g}, "
          f"without zeta {err_no_zeta:.3g})")  # fmt: skip
    assert err < 1e-12
    assert err_setup < 1e-12
    assert err_no_zeta > 1e-3
