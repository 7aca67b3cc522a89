"""Surface tension tools (jaxsph.analysis.surface) and the droplet scenes: the pair-virial
pressure tensor against the EOS and the engine's momentum equation, Laplace's law fits, and a
small droplet whose Laplace pressure falls with its radius."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsph
from jaxsph import scenes
from jaxsph.analysis.surface import (
    equimolar_radius,
    kernel_first_moment,
    kink_tension,
    laplace_fit,
    laplace_pressure,
    mechanical_tension,
    mode_amplitude,
    neck_radius,
    oscillation_fit,
    particle_stress,
    pressure_tensor,
    rayleigh_lamb_omega,
    stress_profile,
    tension_exponent,
)
from jaxsph.analysis.thermo import binodal
from jaxsph.config import Config
from jaxsph.scenes.droplet import droplets
from jaxsph.scenes.lattice import lattice


def _start(lam, jitter, vel_amp=0.0, n_side=20):
    cfg = Config(dim=2, n_ngb=30, T0=0.9, cohesion_range=lam)
    pos = lattice(n_side, 2, jitter=jitter, seed=3)
    vel = None
    if vel_amp:
        vel = np.random.default_rng(4).normal(0.0, vel_amp, pos.shape)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / len(pos), T=0.9, vel=vel)
    return cfg, sim, carry.state


def _volume_weighted_pressure(cfg, s):
    """sum_i (m_i / rho_i) (P_th,i - a rho_i rho_bar_i) / V: Eq. 11 for rho_bar = rho."""
    rho_bar = s.rho if s.rho_coh is None else s.rho_coh
    P = s.rho * cfg.k_B * s.T / (1 - cfg.b * s.rho) - cfg.a * s.rho * rho_bar
    return float(jnp.sum(s.mass / s.rho * P)) / cfg.box**cfg.dim


@pytest.mark.parametrize("lam", [1.0, pytest.param(1.5, marks=pytest.mark.slow)])
def test_virial_of_a_uniform_fluid_at_rest_is_the_eos_pressure(lam):
    """Square lattice at rest: the pair virial gives P_N = P_T = P isotropically. The trace
    identity f_i sum_j m_j r dW/dr = -d rho_i (Eq. 7) makes tr(Pi)/d the volume-weighted EOS
    pressure exactly, the lattice's 90° symmetry makes Pi_xx = Pi_yy and Pi_xy = 0: both to
    rounding (1e-12 relative; sums of ~10^4 terms of size P). Every rho_i is equal, so that is
    P(rho_i, T) of Eq. 11 itself."""
    cfg, sim, s = _start(lam, jitter=0.0)
    Pi = np.asarray(pressure_tensor(cfg, s, cfg.params(), sim.fresh_neighbours(s)))
    P = _volume_weighted_pressure(cfg, s)
    rho = float(s.rho[0])
    assert float(jnp.max(jnp.abs(s.rho - rho))) < 1e-12 * rho
    P_eos = rho * s.T[0] / (1 - cfg.b * rho) - cfg.a * rho * float(
        (s.rho if s.rho_coh is None else s.rho_coh)[0]
    )
    V_ratio = float(jnp.sum(s.mass / s.rho))  # ~1: the SPH density sums to N m / V within 1e-3
    assert abs(P - float(P_eos) * V_ratio) < 1e-12 * abs(P)
    assert abs(Pi[0, 0] - P) < 1e-12 * abs(P) and abs(Pi[1, 1] - P) < 1e-12 * abs(P)
    assert abs(Pi[0, 1]) < 1e-13 * abs(P)
    assert mechanical_tension(Pi, cfg.box) == pytest.approx(0.0, abs=1e-12 * abs(P))


@pytest.mark.parametrize("lam", [1.0, pytest.param(1.5, marks=pytest.mark.slow)])
def test_stress_pass_is_the_integrated_momentum_equation(lam):
    """Jittered lattice with random flow (viscosity on): the pair forces the stress is built
    from give the engine's accelerations (the rates at t = 0) to rounding, and at rest the
    trace identity still holds exactly on the disordered lattice (1e-12), while the shear
    stress of the disorder is nonzero (it is a tensor, not P_i)."""
    cfg, sim, s = _start(lam, jitter=0.2, vel_amp=0.1)
    nbrs = sim.fresh_neighbours(s)
    _, acc = particle_stress(cfg, s, cfg.params(), nbrs)
    scale = float(jnp.max(jnp.abs(s.acc)))
    assert scale > 1.0  # the disorder drives real forces
    assert float(jnp.max(jnp.abs(acc - s.acc))) < 1e-12 * scale
    cfg, sim, s = _start(lam, jitter=0.2)
    Pi = np.asarray(pressure_tensor(cfg, s, cfg.params(), sim.fresh_neighbours(s)))
    P = _volume_weighted_pressure(cfg, s)
    assert abs(0.5 * np.trace(Pi) - P) < 1e-12 * abs(P)
    assert abs(Pi[0, 1]) > 1e-6 * abs(P)


@pytest.mark.slow  # ~70 s
def test_stress_profile_integrates_to_the_box_tensor():
    """sum over bins of (P_N - P_T) dx = L (Pi_xx - Pi_yy) (the particle stresses are just
    binned): to rounding, for a slab start whose interfaces make P_N - P_T nonzero."""
    scene = scenes.get_scene("slab")
    params = scenes.resolve(scene, {"n": 600, "n_ngb": 20, "cohesion_range": 1.5})
    setup = scene.build(params)
    cfg = setup.config
    sim, carry = jaxsph.setup(cfg, setup.pos, setup.mass, T=setup.T)
    s = carry.state
    nbrs = sim.fresh_neighbours(s)
    S, _ = particle_stress(cfg, s, cfg.params(), nbrs)
    Pi = np.asarray(pressure_tensor(cfg, s, cfg.params(), nbrs))
    x, P_N, P_T = stress_profile(s.pos, S, cfg.box, axis=0, n_bins=16)
    integral = np.sum(P_N - P_T) * (cfg.box / 16)
    assert integral == pytest.approx(cfg.box * (Pi[0, 0] - Pi[1, 1]), rel=1e-12)
    assert abs(integral) > 1e-4  # the interfaces are anisotropic


@pytest.mark.parametrize("dim", [2, 3])
def test_laplace_fit_recovers_sigma(dim):
    """Exact ΔP = (d - 1) σ / R (+ c) data give σ (and c) to rounding; with Gaussian noise
    of known size the estimate lies within 4 of its standard errors (a 6e-5 chance to fail by
    bad luck, seeded) and the error is the textbook sqrt(s^2 / sum x^2) of a one-parameter fit."""
    sigma, c = 0.0123, 0.004
    R = np.array([0.1, 0.15, 0.2, 0.25, 0.3])
    exact = (dim - 1) * sigma / R
    fit = laplace_fit(R, exact, dim)
    assert fit.sigma == pytest.approx(sigma, rel=1e-12)
    fit = laplace_fit(R, exact + c, dim, offset=True)
    assert fit.sigma == pytest.approx(sigma, rel=1e-10)
    assert fit.offset == pytest.approx(c, rel=1e-9)
    noise = 0.002
    rng = np.random.default_rng(11)
    for _ in range(5):
        dP = exact + rng.normal(0.0, noise, R.shape)
        fit = laplace_fit(R, dP, dim)
        assert abs(fit.sigma - sigma) < 4 * fit.sigma_err
        x = (dim - 1) / R
        s2 = np.sum((dP - fit.sigma * x) ** 2) / (len(R) - 1)
        assert fit.sigma_err == pytest.approx(math.sqrt(s2 / np.sum(x * x)), rel=1e-10)


def test_tension_exponent_recovers_a_power_law():
    """Exact A (1 - T/T_c)^mu data give mu and A to rounding; with 2 % log-normal noise the
    exponent lies within 4 of its standard errors (seeded)."""
    T_c, mu, A = 32.0 / 27.0, 1.5, 0.042
    T = np.array([0.6, 0.7, 0.8, 0.9, 1.0, 1.05])
    sigma = A * (1.0 - T / T_c) ** mu
    fit = tension_exponent(T, sigma, T_c)
    assert fit.exponent == pytest.approx(mu, rel=1e-12)
    assert fit.amplitude == pytest.approx(A, rel=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(5):
        noisy = tension_exponent(T, sigma * np.exp(rng.normal(0.0, 0.02, T.shape)), T_c)
        assert abs(noisy.exponent - mu) < 4 * noisy.exponent_err
    with pytest.raises(ValueError, match="below T_c"):
        tension_exponent([0.8, 1.2], [1.0, 0.5], T_c)


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_kernel_first_moment_against_a_cartesian_quadrature(dim):
    """<|x_1|>_W of the Wendland C4 kernel from its radial integral equals a midpoint sum of
    |x_1| W(|x|, 1) over a Cartesian grid of the unit cube [-1, 1]^d (the grid's error at
    this spacing is below 1e-3 relative; the radial quadrature's is 1e-10). The kink tension
    is linear in H and quadratic in the density step."""
    from jaxsph.physics.kernel import w

    k = {1: 20000, 2: 1200, 3: 160}[dim]
    x = (np.arange(k) + 0.5) / k * 2.0 - 1.0
    grid = np.meshgrid(*[x] * dim, indexing="ij")
    r = np.sqrt(sum(g * g for g in grid))
    moment = (
        float(np.sum(np.abs(grid[0]) * np.asarray(w(jnp.asarray(r), 1.0, dim)))) * (2 / k) ** dim
    )
    assert kernel_first_moment(dim) == pytest.approx(moment, rel=1e-3)
    s1 = kink_tension(2.0, 1.4, 0.04, dim)
    assert kink_tension(2.0, 2.8, 0.08, dim) == pytest.approx(8.0 * s1, rel=1e-14)


@pytest.mark.parametrize("dim", [2, 3])
def test_droplet_start_has_the_nominal_densities_and_radius(dim):
    """Both lattices are at their nominal densities exactly (m / spacing^d), and the
    equimolar radius of the start (its mass against the two densities) is R within one liquid
    spacing (the lattice's ragged edge)."""
    rho_v, rho_l, _ = binodal(0.8)
    R, n = (0.2, 1500) if dim == 2 else (0.3, 3000)
    pos, m, n_liq = droplets(n, dim, [[0.5] * dim], R, rho_l, rho_v, jitter=0.0)
    assert abs(len(pos) - n) < 0.1 * n
    step_l = (m / rho_l) ** (1 / dim)
    d = np.sqrt(np.sum((pos[:n_liq] - 0.5) ** 2, axis=1))
    assert d.max() < R and d.max() > R - step_l
    R_e = equimolar_radius(m * len(pos), rho_l, rho_v, 1.0, dim)
    assert abs(R_e - R) < step_l
    # the liquid lattice's number density is 1 / spacing^d: compare inside R - 2 spacings
    inner = d < R - 2 * step_l
    vol = {2: math.pi, 3: 4 * math.pi / 3}[dim] * (R - 2 * step_l) ** dim
    assert m * np.count_nonzero(inner) / vol == pytest.approx(rho_l, rel=0.1)


def test_scenes_build_and_resolve():
    for name in ("droplet", "coalescence"):
        scene = scenes.get_scene(name)
        params = scenes.resolve(scene, {"n": 800, "n_ngb": 20})
        setup = scene.build(params)
        assert setup.pos.shape[1] == 2 and np.all((setup.pos >= 0) & (setup.pos < 1))
        assert setup.parameters["n"] == len(setup.pos)


@pytest.mark.slow  # two droplet runs to t > 0.4 (minutes); notebook 07 runs a droplet in CI
def test_small_droplets_laplace_pressure_is_positive_and_falls_with_radius():
    """Two 2D droplets at the same resolution (same particle mass), cohesion_range 1.5,
    T0 = 0.8: after the start's ringing (t > 0.4) the time-averaged bulk ΔP = P_in - P_out is
    positive for both and larger for the smaller one (Laplace: ΔP R is constant, so
    ΔP(0.15) / ΔP(0.25) = 5/3; at R of 3-6 h only the ordering and sign are asserted, and the
    ratio is checked to lie in (1, 3))."""
    rho_v, rho_l, _ = binodal(0.8)
    _, m, _ = droplets(500, 2, [[0.5, 0.5]], 0.2, rho_l, rho_v)
    scene = scenes.get_scene("droplet")
    dP = {}
    for R in (0.15, 0.25):
        n = int(round((rho_v + (rho_l - rho_v) * math.pi * R**2) / m))
        params = scenes.resolve(
            scene, {"radius": R, "n": n, "n_ngb": 20, "cohesion_range": 1.5, "jitter": 0.05}
        )
        setup = scene.build(params)
        cfg = setup.config
        sim, carry = jaxsph.setup(cfg, setup.pos, setup.mass, T=setup.T)
        values = []
        for t in np.arange(0.05, 0.801, 0.05):
            sim, carry = jaxsph.advance(sim, carry, float(t))
            s = carry.state
            if t > 0.4:
                out = laplace_pressure(s.pos, s.rho, s.T, s.h, s.mass, rho_coh=s.rho_coh)
                values.append(out["delta_P"])
        dP[R] = float(np.mean(values))
    print(dP)
    assert dP[0.15] > 0 and dP[0.25] > 0
    assert 1.0 < dP[0.15] / dP[0.25] < 3.0


def test_mode_amplitude_of_a_stretched_disc():
    """A lattice disc centred on a lattice point has I_xx = I_yy (90° symmetry), so the
    stretch x (1 + ε), y / (1 + ε) gives exactly tanh(2 ln(1 + ε)) (to rounding)."""
    rho_v, rho_l, _ = binodal(0.8)
    for eps in (0.0, 0.05, 0.2):
        pos, m, n_liq = droplets(1500, 2, [[0.5, 0.5]], 0.2, rho_l, rho_v, jitter=0.0, stretch=eps)
        rho = np.where(np.arange(len(pos)) < n_liq, rho_l, rho_v)
        a = mode_amplitude(pos, rho, np.full(len(pos), m), centre=np.array([0.5, 0.5]))
        assert a == pytest.approx(math.tanh(2 * math.log1p(eps)), abs=1e-12)


def test_rayleigh_lamb_limits():
    """3D, n = 2, no vapour: Rayleigh's ω² = 8 σ / (ρ R³); 2D, n = 2: 6 σ / ((ρ_l + ρ_v) R³)
    (Lamb, Hydrodynamics §275); both to rounding."""
    assert rayleigh_lamb_omega(0.01, 0.2, 1.4, 0.0, 2, 3) == pytest.approx(
        math.sqrt(8 * 0.01 / (1.4 * 0.2**3)), rel=1e-14
    )
    assert rayleigh_lamb_omega(0.01, 0.2, 1.4, 0.07, 2, 2) == pytest.approx(
        math.sqrt(6 * 0.01 / (1.47 * 0.2**3)), rel=1e-14
    )


def test_oscillation_fit_recovers_a_damped_cosine():
    """A(t) = 0.1 e^{-0.3 t} cos(2.1 t + 0.4) + 0.02 sampled over 3 periods with noise 1e-3
    (1 % of the amplitude): ω and γ within 2 % and 0.05 (the least-squares errors are about
    0.3 % and 0.01; seeded)."""
    t = np.linspace(0.0, 9.0, 181)
    a = 0.1 * np.exp(-0.3 * t) * np.cos(2.1 * t + 0.4) + 0.02
    a += np.random.default_rng(2).normal(0.0, 1e-3, t.shape)
    w, g, A, _, c = oscillation_fit(t, a)
    assert w == pytest.approx(2.1, rel=0.02) and abs(g - 0.3) < 0.05
    assert A == pytest.approx(0.1, rel=0.05) and c == pytest.approx(0.02, abs=2e-3)


def test_neck_radius_of_a_liquid_bridge():
    """A lattice bridge of half-width w (spacing s, both multiples of s) across the slice:
    the liquid volume in |x - x_n| < δ is 2δ · 2w exactly, so r_n = w (2D) to rounding."""
    s, w = 0.01, 0.06
    g = (np.arange(100) + 0.5) * s
    pos = np.stack([x.ravel() for x in np.meshgrid(g, g, indexing="ij")], 1)
    liquid = (np.abs(pos[:, 1] - 0.5) < w) & (np.abs(pos[:, 0] - 0.5) < 0.2)
    rho = np.where(liquid, 1.4, 0.07)
    mass = rho * s * s
    r = neck_radius(pos, rho, mass, x_neck=0.5, half_width=0.04)
    assert r == pytest.approx(w, rel=1e-12)
