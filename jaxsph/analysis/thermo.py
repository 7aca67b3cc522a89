"""van der Waals phase diagram and the analytic conduction profile, in numpy
(docs/equations.md §6, §8).

Reduced units of the paper by default (a = 2, b = 1/2, k = 1; T_c = 32/27, rho_c = 2/3):

    P(rho, T) = rho k T / (1 - b rho) - a rho^2                            (paper Eq. 11)
    g(rho, T) = -k T ln[(1 - b rho) / rho] + k T / (1 - b rho) - 2 a rho   (specific Gibbs)
    spinodal:  k T = 2 a rho (1 - b rho)^2                                  ((dP/drho)_T = 0)
    binodal:   P(rho_v) = P(rho_l),  g(rho_v) = g(rho_l)                    (Maxwell construction)

``critical_point`` and ``pressure`` are :mod:`jaxsph.physics.eos`'s (``pressure`` takes a, b, k_B
explicitly). All functions accept a scalar T (returning floats) or an array of T (arrays).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq
from scipy.special import erf

from jaxsph.physics.eos import critical_point, pressure

__all__ = [
    "binodal",
    "binodal_curve",
    "conduction_profile",
    "conduction_profile_fourier",
    "critical_point",
    "curved_coexistence",
    "gibbs",
    "lever_rule",
    "pressure",
    "spinodal_curve",
    "spinodal_densities",
]


def gibbs(rho, T, a=2.0, b=0.5, k_B=1.0):
    """Specific Gibbs energy g = -kT ln[(1 - b rho)/rho] + kT/(1 - b rho) - 2 a rho
    (docs/equations.md §6)."""
    return -k_B * T * np.log((1.0 - b * rho) / rho) + k_B * T / (1.0 - b * rho) - 2.0 * a * rho


def spinodal_densities(T, a=2.0, b=0.5, k_B=1.0):
    """Roots (rho_low, rho_high) of k T = 2 a rho (1 - b rho)^2 (docs/equations.md §6); NaN above
    T_c.

    With x = b rho and c = k T b / (2a) the condition is x (1 - x)^2 = c, a cubic solved in
    closed (trigonometric) form: y = 1 - x = 1/3 + (2/3) cos(theta/3 - 2 pi j/3),
    theta = arccos(1 - 27 c / 2); j = 0 gives rho_low, j = 1 gives rho_high.
    """
    T = np.asarray(T, dtype=np.float64)
    c = k_B * T * b / (2.0 * a)
    arg = 1.0 - 13.5 * c
    theta = np.arccos(np.where(np.abs(arg) <= 1.0, arg, np.nan))
    y_low = 1.0 / 3.0 + (2.0 / 3.0) * np.cos(theta / 3.0)
    y_high = 1.0 / 3.0 + (2.0 / 3.0) * np.cos(theta / 3.0 - 2.0 * np.pi / 3.0)
    rho_low, rho_high = (1.0 - y_low) / b, (1.0 - y_high) / b
    if T.ndim == 0:
        return float(rho_low), float(rho_high)
    return rho_low, rho_high


def _density_at_pressure(P, T, lo, hi, a, b, k_B):
    """The density in [lo, hi] on a monotonic branch of P(rho, T) where P(rho) = P.

    The residual is scaled by P and the tolerance is relative, so the tiny vapour densities of
    deep quenches (P ~ 1e-200) converge as well as ordinary ones.
    """
    return brentq(lambda r: pressure(r, T, a, b, k_B) / P - 1.0, lo, hi, xtol=1e-300, rtol=1e-15)


def _gibbs_difference(rho_v, rho_l, T, a, b, k_B):
    """g(rho_v) - g(rho_l) written in differences, so rounding scales with rho_l - rho_v."""
    d = rho_v - rho_l
    ln_rho = np.log1p(d / rho_l) if -d < 0.5 * rho_l else np.log(rho_v / rho_l)
    ln_ratio = ln_rho - np.log1p(-b * d / (1.0 - b * rho_l))
    return k_B * T * (ln_ratio + b * d / ((1.0 - b * rho_v) * (1.0 - b * rho_l))) - 2.0 * a * d


#: Below this reduced distance 1 - T/T_c the Maxwell construction is ill-conditioned
#: (g_v - g_l varies by ~eps^2 over the bracket) and the critical series is used instead.
EPS_SERIES = 1e-5


def _binodal_series(eps, rho_c, P_c):
    """Reduced vdW coexistence series near T_c, error O(eps^2) (coefficients checked numerically).

    rho/rho_c = 1 + (2/5) eps +- (2 eps^(1/2) - (13/25) eps^(3/2))
    P/P_c = 1 - 4 eps + (24/5) eps^2
    """
    half_gap = 2.0 * np.sqrt(eps) - 0.52 * eps**1.5
    mid = 1.0 + 0.4 * eps
    return (
        rho_c * (mid - half_gap),
        rho_c * (mid + half_gap),
        P_c * (1.0 - 4.0 * eps + 4.8 * eps**2),
    )


def _binodal_scalar(T, a, b, k_B):
    """Maxwell construction at one temperature: outer brentq on ln P_sat, inner on the densities.

    The brackets start from the spinodal densities: the vapour branch is monotonic on
    (0, rho_low], the liquid branch on [rho_high, 1/b), and g_v - g_l grows monotonically with P
    (d(g_v - g_l)/dP = 1/rho_v - 1/rho_l > 0), so each 1D root is bracketed and unique. Working
    in ln P reaches the tiny P_sat of deep quenches (down to T of a few per cent of T_c).
    Within EPS_SERIES of T_c the critical series is used (absolute error ~1e-10).
    """
    T_c, rho_c, P_c = critical_point(a, b, k_B)
    if not T > 0.0:
        raise ValueError(f"binodal: temperature must be > 0, got T={T}")
    if T >= T_c:
        return (rho_c, rho_c, P_c) if T == T_c else (np.nan, np.nan, np.nan)
    if 1.0 - T / T_c < EPS_SERIES:
        return _binodal_series(1.0 - T / T_c, rho_c, P_c)
    r_lo, r_hi = spinodal_densities(T, a, b, k_B)
    rho_max = (1.0 - 1e-13) / b
    P_top, P_hi = pressure(r_lo, T, a, b, k_B), pressure(r_hi, T, a, b, k_B)
    P_bot = P_hi if P_hi > 0.0 else 1e-250 * P_top
    s_bot, s_top = np.log(P_bot), np.log(P_top)

    def densities(s):
        P = min(max(np.exp(s), P_bot), P_top)
        # Vapour bracket: P(rho) < rho kT/(1 - b r_lo) gives P(rho_a) < P, and
        # P(rho) >= rho (kT - a rho) gives P(rho_b) >= P for rho_b = 2P/kT <= kT/(2a).
        rho_a = 0.5 * P * (1.0 - b * r_lo) / (k_B * T)
        rho_b = 2.0 * P / (k_B * T)
        rho_b = rho_b if rho_b <= min(0.5 * k_B * T / a, r_lo) else r_lo
        rv = _density_at_pressure(P, T, rho_a, rho_b, a, b, k_B)
        rl = _density_at_pressure(P, T, r_hi, rho_max, a, b, k_B)
        return rv, rl

    def dg(s):
        return _gibbs_difference(*densities(s), T, a, b, k_B)

    if dg(s_bot) > 0.0:
        raise ValueError(f"binodal: P_sat below the float range at T={T}")
    s_sat = brentq(dg, s_bot, s_top, xtol=1e-15, rtol=1e-15)
    rho_v, rho_l = densities(s_sat)
    return rho_v, rho_l, pressure(rho_v, T, a, b, k_B)


def binodal(T, a=2.0, b=0.5, k_B=1.0):
    """Coexistence (rho_vap, rho_liq, P_sat) by Maxwell construction (docs/equations.md §6).

    **Arguments:** T scalar or array (0 < T; NaN is returned above T_c, the critical point at
    T_c); a, b, k_B the vdW constants. **Returns:** floats for a scalar T, else arrays.
    """
    T_arr = np.asarray(T, dtype=np.float64)
    out = np.array([_binodal_scalar(float(t), a, b, k_B) for t in T_arr.ravel()])
    out = out.reshape(T_arr.shape + (3,))
    if T_arr.ndim == 0:
        return tuple(float(v) for v in out)
    return out[..., 0], out[..., 1], out[..., 2]


def curved_coexistence(T, delta_P, a=2.0, b=0.5, k_B=1.0):
    """Coexistence across a curved interface (Kelvin): (rho_vap, rho_liq, P_vap, P_liq) with
    equal specific Gibbs energy g (docs/equations.md §6) and P_liq - P_vap = ``delta_P``.

    ``delta_P`` is the Laplace pressure of the interface, sigma (d - 1) / R for a liquid
    droplet of radius R (> 0: both phases lie above the flat binodal, the vapour
    supersaturated) and minus that for a vapour bubble (< 0: both below it); 0 gives
    :func:`binodal`. The root is found in P_vap: along the isotherm dg = dP / rho, so
    g_v - g_l rises monotonically with P_vap (slope 1/rho_v - 1/rho_l > 0) and is bracketed
    between the vapour branch's lowest pressure and its spinodal. For a small ``delta_P`` the
    vapour pressure rises by delta_P rho_v / (rho_l - rho_v) to first order.

    **Arguments:** T scalar, 0 < T < T_c; ``delta_P`` scalar. **Returns:** floats. Raises
    ValueError where no such pair exists (a droplet so small that its vapour would pass the
    spinodal, or a bubble that would stretch the liquid past its spinodal).
    """
    T, delta_P = float(T), float(delta_P)
    if delta_P == 0.0:
        rho_v, rho_l, P = _binodal_scalar(T, a, b, k_B)
        return rho_v, rho_l, P, P
    T_c = critical_point(a, b, k_B)[0]
    if not 0.0 < T < T_c:
        raise ValueError(f"curved_coexistence: need 0 < T < T_c = {T_c:.6g}, got T={T}")
    r_lo, r_hi = spinodal_densities(T, a, b, k_B)
    rho_max = (1.0 - 1e-13) / b
    P_top = pressure(r_lo, T, a, b, k_B)  # the vapour spinodal
    P_floor = pressure(r_hi, T, a, b, k_B)  # the liquid spinodal (may be negative)
    P_bot = max(P_floor - delta_P, 1e-250 * P_top)
    if P_bot >= P_top:
        raise ValueError(f"curved_coexistence: no coexistence at T={T}, delta_P={delta_P}")

    def liquid(P_l):
        scale = abs(P_l) + P_top
        return brentq(
            lambda r: (pressure(r, T, a, b, k_B) - P_l) / scale, r_hi, rho_max, xtol=1e-15
        )

    def vapour(P_v):  # the brackets of _binodal_scalar's vapour branch
        rho_a = 0.5 * P_v * (1.0 - b * r_lo) / (k_B * T)
        rho_b = 2.0 * P_v / (k_B * T)
        rho_b = rho_b if rho_b <= min(0.5 * k_B * T / a, r_lo) else r_lo
        return _density_at_pressure(P_v, T, rho_a, rho_b, a, b, k_B)

    def dg(P_v):
        rho_v = r_lo if P_v >= P_top else vapour(P_v)
        P_l = P_v + delta_P
        rho_l = r_hi if P_l <= P_floor else liquid(P_l)
        return gibbs(rho_v, T, a, b, k_B) - gibbs(rho_l, T, a, b, k_B), rho_v, rho_l

    lo, hi = dg(P_bot)[0], dg(P_top)[0]
    if not lo < 0.0 < hi:
        side = "vapour" if hi <= 0.0 else "liquid"
        raise ValueError(
            f"curved_coexistence: delta_P={delta_P} at T={T} would take the {side} past its "
            "spinodal (a droplet or bubble too small)"
        )
    P_v = brentq(lambda P: dg(P)[0], P_bot, P_top, xtol=1e-300, rtol=1e-15)
    _, rho_v, rho_l = dg(P_v)
    return rho_v, rho_l, P_v, P_v + delta_P


def _curve_temperatures(n, t_min, a, b, k_B):
    """n temperatures from t_min T_c to T_c, denser near T_c where the dome closes."""
    T_c = critical_point(a, b, k_B)[0]
    s = np.linspace(0.0, 1.0, n)
    return T_c * (1.0 - (1.0 - t_min) * (1.0 - s) ** 2)


def binodal_curve(n=200, t_min=0.5, a=2.0, b=0.5, k_B=1.0):
    """(T, rho_vap, rho_liq, P_sat) arrays on n temperatures from t_min T_c to T_c (for plots)."""
    T = _curve_temperatures(n, t_min, a, b, k_B)
    rho_v, rho_l, P = binodal(T, a, b, k_B)
    return T, rho_v, rho_l, P


def spinodal_curve(n=200, t_min=0.5, a=2.0, b=0.5, k_B=1.0):
    """(T, rho_low, rho_high) arrays on n temperatures from t_min T_c to T_c (for plots)."""
    T = _curve_temperatures(n, t_min, a, b, k_B)
    rho_low, rho_high = spinodal_densities(T, a, b, k_B)
    return T, rho_low, rho_high


def lever_rule(rho0, T, a=2.0, b=0.5, k_B=1.0):
    """Liquid (volume fraction, mass fraction) at mean density rho0 (docs/equations.md §6 lever
    rule).

    phi = (rho0 - rho_v)/(rho_l - rho_v), x = phi rho_l / rho0, each clipped to [0, 1]
    (single phase outside the binodal); NaN above T_c. Interfaces are neglected.
    """
    rho_v, rho_l, _ = binodal(T, a, b, k_B)
    phi = (rho0 - np.asarray(rho_v)) / (np.asarray(rho_l) - rho_v)
    x = np.clip(phi * rho_l / rho0, 0.0, 1.0)
    phi = np.clip(phi, 0.0, 1.0)
    if np.ndim(phi) == 0:
        return float(phi), float(x)
    return phi, x


def vapour_density_from_fraction(rho0, x_liq, rho_liq):
    """Vapour density implied by volume conservation at a given phase split.

    With liquid mass fraction ``x_liq`` at density ``rho_liq`` and mean density ``rho0`` (all
    masses equal, interfaces neglected), 1/rho0 = x/rho_l + (1 - x)/rho_v, so

        rho_v = (1 - x) / (1/rho0 - x/rho_l).

    At the lever-rule fraction and the binodal liquid density this returns the binodal vapour
    density; with the fraction measured in a run it says which vapour density that split forces.
    """
    x = np.asarray(x_liq, dtype=np.float64)
    return (1.0 - x) / (1.0 / np.asarray(rho0, np.float64) - x / np.asarray(rho_liq, np.float64))


def conduction_profile(x, t, T_l=0.8, T_r=1.0, chi=1.0 / 150.0, n_images=5):
    """Periodic two-interface conduction solution T(x, t) with images |n| <= n_images (§8).

    T = T_l + (dT/2) sum_n {erf[(x - 1/2 - n)/(2 sqrt(chi t))] - erf[(x - 1 - n)/(2 sqrt(chi t))]},
    dT = T_r - T_l, hot slab (1/2, 1) at t = 0, box L = 1. n_images = 5 is exact to 1e-10 for
    t <= 50 (docs/equations.md §8). At t = 0 the initial step is returned.
    """
    x = np.asarray(x, dtype=np.float64)
    if t <= 0.0:
        return np.where(np.mod(x, 1.0) > 0.5, T_r, T_l) + 0.0 * x
    w = 2.0 * np.sqrt(chi * t)
    n = np.arange(-n_images, n_images + 1).reshape((-1,) + (1,) * x.ndim)
    s = np.sum(erf((x - 0.5 - n) / w) - erf((x - 1.0 - n) / w), axis=0)
    return T_l + 0.5 * (T_r - T_l) * s


def conduction_profile_fourier(x, t, T_l=0.8, T_r=1.0, chi=1.0 / 150.0, n_modes=2001):
    """Fourier form of conduction_profile (docs/equations.md §8), truncated at m <= n_modes.

    T = (T_l + T_r)/2 - (2 dT/pi) sum_{m odd} sin(2 pi m x)/m exp(-4 pi^2 m^2 chi t)
    """
    x = np.asarray(x, dtype=np.float64)
    m = np.arange(1, n_modes + 1, 2).reshape((-1,) + (1,) * x.ndim)
    terms = np.sin(2.0 * np.pi * m * x) / m * np.exp(-4.0 * np.pi**2 * m**2 * chi * t)
    return 0.5 * (T_l + T_r) - 2.0 * (T_r - T_l) / np.pi * np.sum(terms, axis=0)
