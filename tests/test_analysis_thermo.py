"""van der Waals binodal, spinodal, lever rule and the conduction profile
(docs/equations.md §6, §8)."""

import numpy as np
import pytest

from jaxsph.analysis import (
    binodal,
    binodal_curve,
    conduction_profile,
    conduction_profile_fourier,
    critical_point,
    curved_coexistence,
    gibbs,
    lever_rule,
    pressure,
    spinodal_curve,
    spinodal_densities,
    thermo,
    vapour_density_from_fraction,
)

# The table of docs/equations.md §6 (6 decimals):
# T, rho_vap, rho_liq, P_sat, rho_spin_low, rho_spin_high.
TABLE = np.array(
    [
        [0.60, 0.015609, 1.633250, 0.008952, 0.181421, 1.327778],
        [0.70, 0.036721, 1.550819, 0.023488, 0.221240, 1.252380],
        [0.75, 0.052229, 1.505675, 0.034766, 0.242932, 1.214003],
        [0.80, 0.071696, 1.457342, 0.049209, 0.266097, 1.174789],
        [0.85, 0.095747, 1.405227, 0.067142, 0.291042, 1.134371],
        [0.90, 0.125206, 1.348517, 0.088858, 0.318193, 1.092272],
        [0.95, 0.161249, 1.286035, 0.114618, 0.348172, 1.047822],
        [1.00, 0.205691, 1.215954, 0.144653, 0.381966, 1.000000],
        [1.05, 0.261670, 1.135119, 0.179170, 0.421297, 0.947048],
        [1.10, 0.335640, 1.037056, 0.218350, 0.469753, 0.885348],
    ]
)

# The lever rule of docs/equations.md §6 at rho0 = 0.5:
# T, liquid volume fraction, mass fraction, mass-averaged rho.
LEVER = np.array(
    [
        [0.60, 0.299, 0.978, 1.598],
        [0.70, 0.306, 0.949, 1.474],
        [0.80, 0.309, 0.901, 1.320],
        [0.90, 0.306, 0.826, 1.136],
        [1.00, 0.291, 0.709, 0.921],
        [1.10, 0.234, 0.486, 0.677],
    ]
)


@pytest.mark.parametrize("row", TABLE, ids=[f"T={r[0]:.2f}" for r in TABLE])
def test_binodal_and_spinodal_match_table(row):
    # The table is rounded to 6 decimals (error <= 5e-7), so 1e-5 is a safe bound.
    T, *expected = row
    got = (*binodal(T), *spinodal_densities(T))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)


def test_binodal_solves_maxwell_construction():
    # Equal P and g is the definition (docs/equations.md §6); double rounding of O(1) terms gives
    # ~1e-15.
    T = TABLE[:, 0]
    rho_v, rho_l, P = binodal(T)
    np.testing.assert_allclose(pressure(rho_v, T, 2.0, 0.5, 1.0), P, rtol=1e-12, atol=0)
    np.testing.assert_allclose(pressure(rho_l, T, 2.0, 0.5, 1.0), P, rtol=1e-12, atol=0)
    np.testing.assert_allclose(gibbs(rho_v, T), gibbs(rho_l, T), rtol=0, atol=1e-12)


def test_reduced_binodal_at_090_tc():
    # Textbook vdW values at T/T_c = 0.9 (docs/equations.md §6), quoted to 4 decimals: tolerance
    # 5e-5.
    T_c, rho_c, P_c = critical_point()
    rho_v, rho_l, P = binodal(0.9 * T_c)
    np.testing.assert_allclose(
        [rho_v / rho_c, rho_l / rho_c, P / P_c], [0.4257, 1.6573, 0.6470], atol=5e-5
    )


def test_corresponding_states_for_other_constants():
    # vdW obeys corresponding states: reduced coexistence is independent of a, b, k (to 1e-10,
    # far above the 1e-15 root tolerance and far below any physical use).
    ref = np.array(binodal(0.8 * critical_point()[0])) / np.array([2 / 3, 2 / 3, 8 / 27])
    a, b, k = 3.0, 0.2, 1.3
    T_c, rho_c, P_c = critical_point(a, b, k)
    got = np.array(binodal(0.8 * T_c, a=a, b=b, k_B=k)) / np.array([rho_c, rho_c, P_c])
    np.testing.assert_allclose(got, ref, rtol=1e-10)


def test_binodal_near_critical_scaling():
    # vdW: (rho_l - rho_v)/rho_c = 4 eps^(1/2) (1 + O(eps)); at eps = 1e-3 the O(eps) term is
    # -0.13 eps = 1.3e-4, so 1e-3 relative is a strict test of the 1/2 exponent and prefactor.
    T_c, rho_c, P_c = critical_point()
    eps = 1e-3
    rho_v, rho_l, P = binodal(T_c * (1 - eps))
    assert (rho_l - rho_v) / rho_c == pytest.approx(4 * np.sqrt(eps), rel=1e-3)
    # Clausius-Clapeyron at T_c in reduced units: P/P_c = 1 - 4 eps + O(eps^2) (4.8 eps^2).
    assert P / P_c == pytest.approx(1 - 4 * eps, abs=1e-5)


def test_binodal_series_matches_construction(monkeypatch):
    # Below eps = 1e-5 the critical series replaces the construction; at eps = 1e-5 the two
    # agree to the series' O(eps^2) = 1e-10 truncation (and the construction's ~1e-10 noise).
    T = critical_point()[0] * (1 - 1e-5)
    series = np.array(binodal(T * (1 - 1e-12)))  # just inside the series branch
    monkeypatch.setattr(thermo, "EPS_SERIES", 0.0)
    construction = np.array(binodal(T * (1 - 1e-12)))
    np.testing.assert_allclose(series, construction, atol=1e-9)


def test_binodal_edge_cases():
    # At T_c the dome closes on the critical point; above T_c there is no coexistence.
    T_c, rho_c, P_c = critical_point()
    assert binodal(T_c) == pytest.approx((rho_c, rho_c, P_c), rel=1e-15)
    assert np.all(np.isnan(binodal(1.3)))
    with pytest.raises(ValueError):
        binodal(0.0)
    # Deep quench T = 0.02 (P_sat ~ 1e-86): the log-P construction still balances g to 1e-12.
    rho_v, rho_l, P = binodal(0.02)
    assert gibbs(rho_v, 0.02) - gibbs(rho_l, 0.02) == pytest.approx(0.0, abs=1e-12)
    assert pressure(rho_v, 0.02, 2.0, 0.5, 1.0) == pytest.approx(P, rel=1e-12)


def _dP_drho(rho, T, a=2.0, b=0.5, k_B=1.0):
    """(dP/drho)_T of Eq. 11, written out here (independent of the code under test)."""
    return k_B * T / (1.0 - b * rho) ** 2 - 2.0 * a * rho


def test_curved_coexistence_is_kelvins_law_to_first_order():
    # Gibbs-Duhem at fixed T (dg = dP / rho) and P_l - P_v = dP give, to first order,
    # P_v - P_sat = dP rho_v / (rho_l - rho_v), P_l - P_sat = dP rho_l / (rho_l - rho_v).
    # The next order is relative O(dP / P) (6e-4 at dP = 1e-3, ten times less at 1e-4 on
    # either side): the bounds 2e-3 resp. 2e-4 test both the law and its order.
    T = 0.8
    rho_v0, rho_l0, P_sat = binodal(T)
    errors = []
    for dP in (1e-3, 1e-4, -1e-4):
        rho_v, rho_l, P_v, P_l = curved_coexistence(T, dP)
        assert P_l - P_v == pytest.approx(dP, rel=1e-12)
        assert pressure(rho_v, T, 2.0, 0.5, 1.0) == pytest.approx(P_v, rel=1e-12)
        assert pressure(rho_l, T, 2.0, 0.5, 1.0) == pytest.approx(P_l, rel=1e-12)
        lin_v = dP * rho_v0 / (rho_l0 - rho_v0)
        lin_l = dP * rho_l0 / (rho_l0 - rho_v0)
        errors.append(abs((P_v - P_sat) / lin_v - 1.0))
        assert (P_l - P_sat) / lin_l == pytest.approx(1.0, abs=2e-3)
        # the densities follow through the compressibility of each branch
        dv = lin_v / _dP_drho(rho_v0, T)
        assert (rho_v - rho_v0) / dv == pytest.approx(1.0, abs=3e-3 * abs(dP) / 1e-3)
    assert errors[0] < 2e-3 and errors[1] < 2e-4 and errors[2] < 2e-4
    # a droplet (dP > 0) supersaturates its vapour; a bubble (dP < 0) lowers it
    assert curved_coexistence(T, 1e-4)[0] > rho_v0 > curved_coexistence(T, -1e-4)[0]


def test_curved_coexistence_balances_gibbs_energy_by_quadrature():
    # Equal g checked without the code's g: along an isotherm g(rho) - g(rho_sat) is the
    # integral of (dP/drho) / rho from the binodal density, for each phase (quadrature to
    # ~1e-12); a Laplace pressure of 0.08 is that of sigma = 0.008 on a 2D droplet of R = 0.1.
    from scipy.integrate import quad

    T = 0.8
    rho_v0, rho_l0, _ = binodal(T)
    rho_v, rho_l, _, _ = curved_coexistence(T, 0.08)
    gv = quad(lambda r: _dP_drho(r, T) / r, rho_v0, rho_v, epsabs=1e-14)[0]
    gl = quad(lambda r: _dP_drho(r, T) / r, rho_l0, rho_l, epsabs=1e-14)[0]
    assert gv == pytest.approx(gl, abs=1e-11)
    assert curved_coexistence(T, 0.0) == pytest.approx((rho_v0, rho_l0, *binodal(T)[2:] * 2))


def test_curved_coexistence_refuses_past_the_spinodal():
    with pytest.raises(ValueError, match="spinodal"):
        curved_coexistence(0.8, 5.0)
    with pytest.raises(ValueError, match="T_c"):
        curved_coexistence(1.3, 0.01)


def test_spinodal_roots():
    # Closed-form cubic roots satisfy kT = 2 a rho (1 - b rho)^2 to rounding; at T = 1 they are
    # (3 - sqrt 5)/2 and 1 exactly.
    T = np.linspace(0.3, 1.18, 30)
    lo, hi = spinodal_densities(T)
    for rho in (lo, hi):
        np.testing.assert_allclose(4 * rho * (1 - rho / 2) ** 2, T, rtol=1e-13)
    assert spinodal_densities(1.0) == pytest.approx(((3 - np.sqrt(5)) / 2, 1.0), abs=1e-14)
    assert np.all(np.isnan(spinodal_densities(1.2)))


def test_curves_for_plotting():
    # Curves span 0.5 T_c .. T_c, end on the critical point, and the spinodal lies inside.
    T, rho_v, rho_l, _ = binodal_curve(50)
    Ts, lo, hi = spinodal_curve(50)
    T_c, rho_c, _ = critical_point()
    assert T[0] == pytest.approx(0.5 * T_c) and T[-1] == pytest.approx(T_c)
    assert rho_v[-1] == pytest.approx(rho_c) and rho_l[-1] == pytest.approx(rho_c)
    np.testing.assert_array_equal(T, Ts)
    assert np.all(rho_v[:-1] < lo[:-1]) and np.all(hi[:-1] < rho_l[:-1])
    assert np.all(np.diff(rho_v) > 0) and np.all(np.diff(rho_l) < 0)


def test_lever_rule_table():
    # The lever-rule table is rounded to 3 decimals (error <= 5e-4): tolerance 1e-3.
    T = LEVER[:, 0]
    phi, x = lever_rule(0.5, T)
    rho_v, rho_l, _ = binodal(T)
    rho_mass = x * rho_l + (1 - x) * rho_v
    np.testing.assert_allclose(phi, LEVER[:, 1], atol=1e-3)
    np.testing.assert_allclose(x, LEVER[:, 2], atol=1e-3)
    np.testing.assert_allclose(rho_mass, LEVER[:, 3], atol=1e-3)


def test_lever_rule_outside_binodal_is_single_phase():
    # Below rho_v(0.8) = 0.0717 all vapour, above rho_l(0.8) = 1.457 all liquid (exact clip).
    assert lever_rule(0.05, 0.8) == (0.0, 0.0)
    assert lever_rule(1.5, 0.8) == (1.0, 1.0)


def test_vapour_density_from_fraction_inverts_the_lever_rule():
    # At the lever-rule mass fraction and the binodal liquid density, volume conservation must
    # give back the binodal vapour density (both are exact algebra on the same binodal: 1e-10).
    T = TABLE[:-1, 0]
    rho_v, rho_l, _ = binodal(T)
    _, x = lever_rule(0.5, T)
    np.testing.assert_allclose(vapour_density_from_fraction(0.5, x, rho_l), rho_v, rtol=1e-10)
    # A hand case: half the mass in a liquid at rho 1.5 leaves 0.5/(2 - 1/3) = 0.3 for the vapour.
    assert vapour_density_from_fraction(0.5, 0.5, 1.5) == pytest.approx(0.3, rel=1e-14)


@pytest.mark.parametrize(("t", "expected"), [(1.0, 0.99392), (5.0, 0.93415), (20.0, 0.90066)])
def test_conduction_profile_check_values(t, expected):
    # The check values of docs/equations.md §8, quoted to 5 decimals: tolerance 5e-6.
    assert conduction_profile(0.75, t) == pytest.approx(expected, abs=5e-6)


def test_conduction_profile_midpoint_and_fourier_form():
    # T(1/2, t) = (T_l + T_r)/2 by antisymmetry; the image sum (|n| <= 5) is exact to rounding
    # for t <= 20 and its truncation is 1e-10 at t = 50 (docs/equations.md §8); the same holds
    # against the Fourier series.
    for t, tol in ((0.1, 1e-14), (1.0, 1e-14), (5.0, 1e-14), (20.0, 1e-14), (50.0, 1e-10)):
        assert conduction_profile(0.5, t) == pytest.approx(0.9, abs=tol)
    x = np.linspace(0.0, 1.0, 41)
    for t, tol in ((0.5, 1e-14), (5.0, 1e-14), (20.0, 1e-14), (50.0, 1e-9)):
        np.testing.assert_allclose(
            conduction_profile(x, t), conduction_profile_fourier(x, t), atol=tol
        )
    # t = 0 gives the initial step: T_l on (0, 1/2], T_r on (1/2, 1).
    np.testing.assert_array_equal(conduction_profile(np.array([0.25, 0.75]), 0.0), [0.8, 1.0])
