"""Phase labels, per-phase statistics, time markers, E_kin and binned profiles (sheet §9)."""

import numpy as np
import pytest

from jaxsph.analysis import (
    binned_profile,
    demixing_time,
    kinetic_energy,
    phase_labels,
    phase_stats,
    rho_threshold,
    xi_minimum_time,
)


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


def test_demixing_time():
    # rho_max = 0.5 + t crosses 2/3 at t = 1/6; outputs every 0.1 -> first above at t = 0.2,
    # and linear interpolation of a linear series is exact (to rounding, 1e-12).
    t = np.arange(0.0, 1.0, 0.1)
    rho_max = 0.5 + t
    assert demixing_time(t, rho_max) == pytest.approx(0.2, abs=1e-15)
    assert demixing_time(t, rho_max, interpolate=True) == pytest.approx(1 / 6, abs=1e-12)
    assert np.isnan(demixing_time(t, np.full_like(t, 0.6)))


def test_xi_minimum_time():
    # xi_v = L at t = 0 (no liquid), then (t - 2)^2 + 0.1 sampled on a 0.25 grid: minimum at 2.
    t = np.arange(0.0, 5.0, 0.25)
    xi = (t - 2.0) ** 2 + 0.1
    xi[0], xi[1] = 1.0, np.nan
    assert xi_minimum_time(t, xi) == 2.0


def test_kinetic_energy():
    # N = 10 particles, m = 0.5, |v|^2 = 1 + 4 + 4 = 9: E = 10 * 0.5 * 0.5 * 9 = 22.5 exactly.
    vel = np.tile([1.0, 2.0, -2.0], (10, 1))
    assert kinetic_energy(0.5, vel) == 22.5
    assert kinetic_energy(np.full(10, 0.5), vel) == 22.5


def test_binned_profile_of_linear_field():
    # 1000 evenly spaced x with values = x, 50 bins: each bin mean is its centre (the 20 points
    # are symmetric about it), to rounding; positions beyond the box are wrapped.
    x = (np.arange(1000) + 0.5) / 1000
    centres, mean, count = binned_profile(x + 1.0, x, n_bins=50)
    np.testing.assert_array_equal(count, 20)
    np.testing.assert_allclose(mean, centres, atol=1e-12)
    _, mean_sparse, _ = binned_profile(np.array([0.01]), np.array([3.0]), n_bins=4)
    assert mean_sparse[0] == 3.0 and np.all(np.isnan(mean_sparse[1:]))
