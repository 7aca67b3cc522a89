"""Power-law and two-regime fits (docs/equations.md §9, Tables I and II)."""

import numpy as np
import pytest

from jaxsph.analysis import fit_power_law, fit_two_regimes


def test_exact_power_law():
    # Noise-free data: exponent and prefactor to rounding (1e-12), stderr ~ 0.
    t = np.geomspace(0.5, 20.0, 60)
    fit = fit_power_law(t, 0.07 * t**0.42)
    assert fit.exponent == pytest.approx(0.42, abs=1e-12)
    assert fit.prefactor == pytest.approx(0.07, rel=1e-12)
    assert fit.exponent_stderr < 1e-12
    assert fit(2.0) == pytest.approx(0.07 * 2.0**0.42, rel=1e-12)


def test_window_selection():
    # Table I style interval 1.00-3.30 on an equidistant 0.01 grid: 231 points (1.00 .. 3.30).
    t = np.round(np.arange(0.01, 10.0, 0.01), 10)
    fit = fit_power_law(t, t ** (1 / 3), t_min=1.0, t_max=3.3)
    assert fit.n == 231 and (fit.t_min, fit.t_max) == (1.0, 3.3)
    with pytest.raises(ValueError):
        fit_power_law(t, t, t_min=5.0, t_max=5.015)


def test_noisy_power_law_and_stderr(rng):
    # ln xi has Gaussian noise sigma = 0.01; the slope error is sigma / sqrt(S_tt). Estimate within
    # 4 stderr; the stderr itself within 4 relative standard deviations 1/sqrt(2(n-2)) of theory.
    sigma, n = 0.01, 100
    t = np.geomspace(1.0, 10.0, n)
    s = np.log(t)
    xi = 0.1 * t ** (2 / 3) * np.exp(sigma * rng.standard_normal(n))
    fit = fit_power_law(t, xi)
    theory = sigma / np.sqrt(np.sum((s - s.mean()) ** 2))
    assert abs(fit.exponent - 2 / 3) < 4 * fit.exponent_stderr
    assert fit.exponent_stderr == pytest.approx(theory, rel=4 / np.sqrt(2 * (n - 2)))


def test_stderr_is_calibrated(rng):
    # Over 400 noisy repeats the spread of the fitted exponent equals the asymptotic stderr;
    # the sample standard deviation of 400 draws is good to 1/sqrt(800) = 3.5%, so 15% is 4 sd.
    sigma, n = 0.02, 40
    t = np.geomspace(1.0, 10.0, n)
    fits = [fit_power_law(t, t**0.5 * np.exp(sigma * rng.standard_normal(n))) for _ in range(400)]
    spread = np.std([f.exponent for f in fits], ddof=1)
    mean_err = np.mean([f.exponent_stderr for f in fits])
    assert spread == pytest.approx(mean_err, rel=0.15)


@pytest.mark.parametrize("continuous", [True, False])
def test_broken_power_law_crossover(rng, continuous):
    # LS (1/3) -> IH (2/3) at t_x = 3 on 200 log-spaced samples with 0.2% noise: exponents within
    # 4 stderr, and t_x within one sampling spacing at t_x (t_x * d ln t = 0.056).
    t = np.geomspace(0.5, 20.0, 200)
    tx = 3.0
    xi = 0.1 * np.where(t < tx, (t / tx) ** (1 / 3), (t / tx) ** (2 / 3))
    xi *= np.exp(0.002 * rng.standard_normal(t.size))
    fit1, fit2, t_x = fit_two_regimes(t, xi, continuous=continuous)
    assert abs(fit1.exponent - 1 / 3) < 4 * fit1.exponent_stderr
    assert abs(fit2.exponent - 2 / 3) < 4 * fit2.exponent_stderr
    assert abs(t_x - tx) < tx * np.log(t[1] / t[0])
    assert fit1.n + fit2.n == t.size
    # Continuity of the broken law at t_x (exact for the continuous model).
    if continuous:
        assert fit1(t_x) == pytest.approx(fit2(t_x), rel=1e-12)


def test_two_regimes_needs_points():
    # 2 * min_points usable points are required.
    t = np.geomspace(1.0, 2.0, 9)
    with pytest.raises(ValueError):
        fit_two_regimes(t, t, min_points=5)
