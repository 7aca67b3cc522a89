"""The slab scene and the bulk-phase measurement of a liquid slab in its vapour
(docs/equations.md §13)."""

import math

import numpy as np
import pytest

from jaxsph import scenes
from jaxsph.analysis import thermo
from jaxsph.analysis.phases import bulk_phases, slab_interfaces
from jaxsph.config import ConfigError
from jaxsph.physics.eos import pressure
from jaxsph.physics.kernel import volume_factor
from jaxsph.scenes import slab
from jaxsph.scenes.lattice import coexisting_slab

# 0.071696, 1.457342, 0.049209 (the table of docs/equations.md §6)
RHO_V, RHO_L, P_SAT = thermo.binodal(0.8)
RHO_C = 2.0 / 3.0


# --- the bulk measurement on constructed inputs ------------------------------------------------


def _tanh_slab(n=20000, x_rise=0.3, x_fall=0.62, width=0.01, noise=1e-3, seed=0):
    """Uniform random points with rho(x) a tanh slab between RHO_V and RHO_L, times (1 + noise)."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 1.0, (n, 2))
    x = pos[:, 0]
    up = 0.5 * (1.0 + np.tanh((x - x_rise) / width))
    down = 0.5 * (1.0 - np.tanh((x - x_fall) / width))
    rho = (RHO_V + (RHO_L - RHO_V) * up * down) * (1.0 + noise * rng.standard_normal(n))
    T = 0.8 * (1.0 + noise * rng.standard_normal(n))
    mass = np.full(n, 0.5 / n)
    h = np.sqrt(30.0 * mass / (volume_factor(2) * rho))  # fixed kernel mass (docs/equations.md §3)
    return pos, rho, T, np.asarray(pressure(rho, T, 2.0, 0.5, 1.0)), h, mass


def test_interfaces_of_a_tanh_profile():
    pos, rho, *_ = _tanh_slab(noise=0.0)
    # where the tanh profile crosses rho_c: (rho_c - rho_v)/(rho_l - rho_v) = (1 + tanh s)/2
    s = math.atanh(2.0 * (RHO_C - RHO_V) / (RHO_L - RHO_V) - 1.0)
    rise, fall = slab_interfaces(pos[:, 0], rho, n_bins=100)
    # bin width 0.01: the linear interpolation between bin centres is good to ~1/4 bin
    assert rise == pytest.approx(0.3 + 0.01 * s, abs=2.5e-3)
    assert fall == pytest.approx(0.62 - 0.01 * s, abs=2.5e-3)


def test_interfaces_of_a_slab_across_the_boundary():
    pos, rho, *_ = _tanh_slab(noise=0.0)
    shifted = np.mod(pos[:, 0] + 0.5, 1.0)  # the slab now straddles x = 0
    rise, fall = slab_interfaces(shifted, rho, n_bins=100)
    assert rise == pytest.approx(0.8, abs=5e-3) and fall == pytest.approx(0.12, abs=5e-3)
    assert math.isnan(slab_interfaces(shifted, np.full_like(rho, 0.1))[0])  # no liquid


def test_bulk_phases_of_a_constructed_slab():
    pos, rho, T, P, h, mass = _tanh_slab(width=0.003)
    b = bulk_phases(pos, rho, T, P, h, mass)
    # The bulk starts 2 h >= 0.025 from the rho_c crossings, >= 7 widths (0.003) from the tanh
    # centres: the profile is flat there to (rho_l - rho_v) e^-14 ~ 1e-6. The median of n
    # Gaussian samples of relative sd 1e-3 has sd 1.25e-3 / sqrt(n); tolerance 5 of those.
    assert b["n_bulk_liq"] > 1000 and b["n_bulk_vap"] > 200
    assert b["rho_liq"] == pytest.approx(RHO_L, rel=5 * 1.25e-3 / math.sqrt(b["n_bulk_liq"]))
    assert b["rho_vap"] == pytest.approx(RHO_V, rel=5 * 1.25e-3 / math.sqrt(b["n_bulk_vap"]))
    assert b["T_liq"] == pytest.approx(0.8, rel=5e-3 / math.sqrt(b["n_bulk_liq"]))
    # P and mu: medians of monotonic functions of rho at ~fixed T, so they follow the density
    # medians: dP/drho = c_T^2 = 6.1 (liquid) gives 5 sigma ~ 3e-4 absolute
    assert b["P_liq"] == pytest.approx(P_SAT, abs=5e-4)
    assert b["P_vap"] == pytest.approx(P_SAT, abs=1e-4)
    # At the Maxwell densities the chemical potentials agree (docs/equations.md §6, equal g)
    assert b["mu_liq"] - b["mu_vap"] == pytest.approx(0.0, abs=5e-4)
    # The liquid fraction from the labels: mass with rho > rho_c, = width of that set here
    s = math.atanh(2.0 * (RHO_C - RHO_V) / (RHO_L - RHO_V) - 1.0)
    width = 0.32 - 2 * 0.003 * s
    sd = math.sqrt(width * (1 - width) / len(rho))  # binomial sd of uniform points
    assert b["x_liq"] == pytest.approx(width, abs=4 * sd)
    assert b["phi_liq"] == pytest.approx(width, abs=5e-3)


def test_bulk_chemical_potential_with_the_cohesive_density():
    """With the cohesion option's rho_bar the cohesive part of g is -2 a rho_bar: rho_bar = rho
    gives the paper's g exactly, rho_bar = rho - 0.01 raises mu by 2 a 0.01 = 0.04 in both
    phases (the medians of a constant shift), and rho_coh_* report the bulk rho_bar."""
    pos, rho, T, P, h, mass = _tanh_slab(width=0.003)
    plain = bulk_phases(pos, rho, T, P, h, mass)
    same = bulk_phases(pos, rho, T, P, h, mass, rho_coh=rho)
    low = bulk_phases(pos, rho, T, P, h, mass, rho_coh=rho - 0.01)
    assert math.isnan(plain["rho_coh_liq"]) and math.isnan(plain["rho_coh_vap"])
    for ph in ("liq", "vap"):
        assert same[f"mu_{ph}"] == pytest.approx(plain[f"mu_{ph}"], abs=1e-12)
        assert low[f"mu_{ph}"] - plain[f"mu_{ph}"] == pytest.approx(0.04, abs=1e-12)
        assert same[f"rho_coh_{ph}"] == plain[f"rho_{ph}"]


def test_bulk_cut_is_capped_to_keep_a_core():
    pos, rho, T, P, h, mass = _tanh_slab()
    b = bulk_phases(pos, rho, T, P, 10.0 * h, mass)  # 2 h would exceed every half-width
    assert b["cut_vap"] == pytest.approx(0.75 * 0.5 * (1.0 - b["phi_liq"]))
    assert b["n_bulk_vap"] > 0 and b["rho_vap"] == pytest.approx(RHO_V, rel=1e-3)


# --- the scene ---------------------------------------------------------------------------------


def test_lattice_has_the_exact_nominal_densities():
    for dim, n in ((2, 600), (3, 2000)):
        pos, m, w, n_l = coexisting_slab(n, dim, RHO_L, RHO_V, 0.5, jitter=0.0)
        n_v = len(pos) - n_l
        assert m * n_l / w == pytest.approx(RHO_L, rel=1e-12)
        assert m * n_v / (1.0 - w) == pytest.approx(RHO_V, rel=1e-12)
        # the mean density misses rho0 by the cell rounding: the vapour lattice has only ~8
        # cells a side here, each count rounded by up to half a cell (measured +6% in 2D at
        # N = 600, -8% in 3D at N = 2000)
        assert m * len(pos) == pytest.approx(0.5, rel=0.1)


def test_default_densities_are_the_binodal_and_bad_ones_are_refused():
    p = scenes.resolve(scenes.get_scene("slab"), {"T0": 0.9})
    assert p["dim"] == 2 and p["thermostat"] and p["kappa"] == 0.01
    rho_l, rho_v = slab.start_densities(p)
    # the binodal at T0 = 0.9, from the table of docs/equations.md §6
    assert (rho_l, rho_v) == pytest.approx((1.348517, 0.125206), abs=1e-6)
    with pytest.raises(ConfigError, match="rho_vap"):
        slab.start_densities({**p, "rho_vap": 0.6})
    with pytest.raises(ConfigError, match="T0"):
        slab.start_densities({**p, "T0": 1.3})


@pytest.fixture(scope="module")
def short_run():
    """2D, ~600 particles at the Maxwell densities, T0 = 0.8, run to t = 0.2."""
    import jax

    from jaxsph import advance, build_scene, setup

    s = build_scene("slab", n=600, n_ngb=30, jitter=0.05)
    sim, carry = setup(s.config, s.pos, s.mass, T=s.T)
    start = jax.device_get(carry.state)
    sim, carry = advance(sim, carry, 0.2)
    return s, start, jax.device_get(carry.state)


def _row(state, s):
    return slab.series_row(
        state.pos, state.rho, state.T, state.P, state.h, state.mass, 1.0, s.parameters
    )


def test_start_is_at_the_maxwell_state(short_run):
    s, start, _ = short_run
    row = _row(start, s)
    # SPH summation over a jittered lattice reads slightly high: measured +0.24% on the bare
    # lattice (N = 3000) and +0.8% at jitter 0.05 in the liquid; 1.5% bounds it
    assert row["bulk_rho_liq"] == pytest.approx(RHO_L, rel=0.015)
    assert row["bulk_rho_vap"] == pytest.approx(RHO_V, rel=0.015)
    assert row["bulk_T_liq"] == pytest.approx(0.8, abs=1e-12)  # u from the SPH rho: T = T0
    # the vapour sits at P_sat and mu_sat: dP/drho = c_T^2 = 0.64 and dg/drho = c_T^2/rho = 9
    # there turn the 1.5% density bound into 1e-3 in P (2%) and 0.01 in mu
    assert row["bulk_P_vap"] == pytest.approx(P_SAT, rel=0.02)
    assert row["bulk_mu_vap"] == pytest.approx(float(thermo.gibbs(RHO_V, 0.8)), abs=0.01)
    # the liquid mass fraction is the lever rule's 0.901 (docs/equations.md §6) up to the cell
    # rounding of ~600 particles (whole cells: +6% in the mean density here, so ~1% in the fraction)
    assert row["x_liq"] == pytest.approx(thermo.lever_rule(0.5, 0.8)[1], abs=0.02)


def test_short_run_conserves_momentum_and_the_split(short_run):
    """What a few hundred particles can test: in 2D at N = 600 the vapour's support radius
    (~0.3) spans its half-width (0.35), so its 'bulk' is not bulk and its pressure is not yet
    balanced by t = 0.2 (the bulk coexistence is benchmarks/slab_coexistence.py's, N = 3000).
    The pair forces (pressure and viscosity) are antisymmetric in i, j and the thermostat
    changes only u, so the total momentum stays at its start value, zero, and the centre of
    mass stays where it was; both to rounding."""
    s, start, end = short_run
    assert float(end.time) == pytest.approx(0.2)
    assert not np.any(start.vel) and int(end.step) > 100  # starts at rest; ~170 steps run
    # total momentum against the momentum the particles carry: each step's kick adds
    # dt sum m a, which is zero up to float64 rounding of the pair sums, ~1e-16 of
    # dt sum |m a|, summed over the steps (measured 4e-16). 1e-12 leaves a margin of 10^3 and
    # still catches a one-sided pair term, whose share of sum |m v| is O(1).
    momentum = np.abs(np.sum(end.mass[:, None] * end.vel, axis=0))
    carried = np.sum(end.mass * np.linalg.norm(end.vel, axis=1))
    assert carried > 1e-3  # the particles do move (measured 0.016)
    assert np.max(momentum) < 1e-12 * carried
    # the centre of mass: the drifts x += dt v_half sum to dt sum m v_half = 0, each rounded
    # to at most one ulp of the box L per step (2.2e-16 L), so |sum m dx| / sum m stays below
    # steps x 2.2e-16 L (~4e-14; measured 1.5e-17), far below the particles' mean
    # displacement (measured 3.9e-3). Displacements as minimum images: each < 0.05 << L/2.
    box = s.config.box
    o0, o1 = np.argsort(start.ids), np.argsort(end.ids)
    dx = end.pos[o1] - start.pos[o0]
    dx -= box * np.round(dx / box)
    mass = start.mass[o0]
    shift = np.abs(np.sum(mass[:, None] * dx, axis=0)) / np.sum(mass)
    assert np.sum(mass * np.linalg.norm(dx, axis=1)) / np.sum(mass) > 1e-3
    assert np.max(shift) < int(end.step) * np.finfo(np.float64).eps * box
    a, b = _row(start, s), _row(end, s)
    # a flat interface exchanges (almost) no mass in t = 0.2: at most 3 of 600 particles
    assert b["x_liq"] == pytest.approx(a["x_liq"], abs=3.0 / 600)
    # the slab neither melts nor evaporates: its volume fraction stays within one bin (1/24)
    assert b["phi_liq"] == pytest.approx(a["phi_liq"], abs=1.0 / 24)
    assert b["bulk_rho_liq"] == pytest.approx(RHO_L, rel=0.025)
    # the thermostat holds the mean T at T0 (Eq. 14)
    assert float(np.mean(end.T)) == pytest.approx(0.8, rel=1e-6)
