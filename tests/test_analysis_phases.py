"""Phase labels, per-phase statistics, time markers, E_kin and binned profiles
(docs/equations.md §9)."""

import numpy as np
import pytest

from jaxsph.analysis import (
    binned_profile,
    demixing_markers,
    phase_labels,
    phase_stats,
    rho_threshold,
)
from jaxsph.drivers.report import diagnostics


def test_threshold_and_labels():
    # rho_t = rho_c = 1/(3b) = 2/3; the comparison is strict, so rho = 2/3 is vapour.
    assert rho_threshold(0.5) == pytest.approx(2 / 3, rel=1e-15)
    np.testing.assert_array_equal(phase_labels([0.1, 2 / 3, 0.7, 1.5]), [0, 0, 1, 1])


def test_phase_stats_exact_values():
    # Hand-computed: liquid rho {0.9, 1.2, 1.5} -> median 1.2, T {0.7, 0.8, 1.2} -> mean 0.9;
    # vapour rho {0.05, 0.1} -> median 0.075, T {0.6, 0.8} -> mean 0.7. Exact to rounding.
    rho = np.array([0.9, 0.05, 1.2, 0.1, 1.5])
    T = np.array([0.7, 0.6, 0.8, 0.8, 1.2])
    s = phase_stats(rho, T)
    assert (s["n_liq"], s["n_vap"]) == (3, 2)
    expected = [1.2, 0.075, 0.9, 0.7]
    got = [s[k] for k in ("rho_med_liq", "rho_med_vap", "T_mean_liq", "T_mean_vap")]
    np.testing.assert_allclose(got, expected, rtol=1e-14)


def test_phase_stats_empty_phase_is_nan():
    # Initial homogeneous state rho0 = 0.5: no liquid, so the liquid statistics are NaN.
    s = phase_stats(np.full(4, 0.5), np.full(4, 0.8))
    assert s["n_liq"] == 0 and s["n_vap"] == 4
    assert np.isnan(s["rho_med_liq"]) and np.isnan(s["T_mean_liq"])
    assert s["T_mean_vap"] == pytest.approx(0.8, rel=1e-15)


def test_demixing_markers():
    # rho_max = 0.5 + t crosses 2/3 at t = 1/6 between the outputs 0.1 and 0.2: linear
    # interpolation of a linear series is exact (to rounding, 1e-12). xi_v = (t - 2)^2 + 0.1
    # has its minimum at t = 2; the smaller xi_v at t = 0 (no liquid yet) must be ignored.
    t = np.arange(0.0, 5.0, 0.1)
    xi = (t - 2.0) ** 2 + 0.1
    xi[0] = 0.0
    n_liq = np.where(t > 0.15, 10, 0)
    t_D, t_xi = demixing_markers(t, 0.5 + t, xi, n_liq, 100 - n_liq)
    assert t_D == pytest.approx(1 / 6, abs=1e-12)
    assert t_xi == pytest.approx(2.0, abs=1e-12)
    never = demixing_markers(t, np.full_like(t, 0.6), xi, 0 * t, 100 + 0 * t)
    assert np.isnan(never).all()


def test_diagnostics_kinetic_energy():
    # N = 10 particles, m = 0.5, |v|^2 = 1 + 4 + 4 = 9: E = 10 * 0.5 * 0.5 * 9 = 22.5 exactly.
    vel = np.tile([1.0, 2.0, -2.0], (10, 1))
    pos = np.random.default_rng(0).uniform(0, 1, (10, 3))
    ones = np.ones(10)
    d = diagnostics(pos, vel, np.full(10, 0.5), ones, ones, ones, 1.0)
    assert d["E_kin"] == 22.5
    assert d["E_tot"] == 22.5 + 5.0


def test_binned_profile_of_linear_field():
    # 1000 evenly spaced x with values = x, 50 bins: each bin mean is its centre (the 20 points
    # are symmetric about it), to rounding; positions beyond the box are wrapped.
    x = (np.arange(1000) + 0.5) / 1000
    centres, mean, count = binned_profile(x + 1.0, x, n_bins=50)
    np.testing.assert_array_equal(count, 20)
    np.testing.assert_allclose(mean, centres, atol=1e-12)
    _, mean_sparse, _ = binned_profile(np.array([0.01]), np.array([3.0]), n_bins=4)
    assert mean_sparse[0] == 3.0 and np.all(np.isnan(mean_sparse[1:]))
