"""Power-law fits of growth laws xi ~ A t^alpha (docs/equations.md §9, Tables I and II).

Fits are ordinary least squares of ln xi against ln t. The exponent's standard error is the
asymptotic one, sigma / sqrt(S_tt) with sigma^2 = RSS / (n - p), the value quoted as
"alpha +- err" in the paper's tables.

Two-regime fits (LS -> IH crossover t_x) use a *continuous broken power law* by default,

    ln xi = c + alpha_1 min(ln t - ln t_x, 0) + alpha_2 max(ln t - ln t_x, 0),

because it has one well-defined crossover and fewer parameters; ``continuous=False`` instead fits
two independent segments split between samples, as the paper's adjacent fit intervals do.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize_scalar

__all__ = ["FitResult", "fit_power_law", "fit_two_regimes"]


class FitResult(NamedTuple):
    """xi = prefactor t^exponent on [t_min, t_max] from n points (docs/equations.md §9)."""

    exponent: float
    exponent_stderr: float
    prefactor: float
    t_min: float
    t_max: float
    n: int

    def __call__(self, t):
        """The fitted power law evaluated at t."""
        return self.prefactor * np.asarray(t, dtype=np.float64) ** self.exponent


def _log_window(t, xi, t_min, t_max):
    """(ln t, ln xi) of the finite, positive points with t_min <= t <= t_max, sorted in t."""
    t = np.asarray(t, dtype=np.float64)
    xi = np.asarray(xi, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(xi) & (t > 0) & (xi > 0) & (t >= t_min) & (t <= t_max)
    order = np.argsort(t[ok])
    return np.log(t[ok][order]), np.log(xi[ok][order])


def _line_fit(s, y):
    """Least-squares line y = c + alpha s: (alpha, stderr(alpha), c, RSS)."""
    n = s.size
    sm, ym = s.mean(), y.mean()
    Sss = np.sum((s - sm) ** 2)
    alpha = np.sum((s - sm) * (y - ym)) / Sss
    c = ym - alpha * sm
    rss = float(np.sum((y - c - alpha * s) ** 2))
    stderr = np.sqrt(rss / (n - 2) / Sss) if n > 2 else np.nan
    return float(alpha), float(stderr), float(c), rss


def fit_power_law(t, xi, t_min=0.0, t_max=np.inf):
    """Fit xi = A t^alpha on t_min <= t <= t_max by least squares in log-log (docs/equations.md §9).

    **Returns:** FitResult; t_min, t_max are those of the points used. Needs >= 3 points.
    """
    s, y = _log_window(t, xi, t_min, t_max)
    if s.size < 3:
        raise ValueError(f"fit_power_law: {s.size} usable points in [{t_min}, {t_max}], need 3")
    alpha, err, c, _ = _line_fit(s, y)
    return FitResult(
        alpha, err, float(np.exp(c)), float(np.exp(s[0])), float(np.exp(s[-1])), s.size
    )


def _hinge_fit(s, y, sx):
    """Continuous broken line at sx: (coefficients [c, a1, a2], covariance / sigma^2, RSS)."""
    X = np.stack([np.ones_like(s), np.minimum(s - sx, 0.0), np.maximum(s - sx, 0.0)], axis=1)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    rss = float(np.sum((y - X @ coef) ** 2))
    return coef, np.linalg.inv(X.T @ X), rss


def _two_regimes_continuous(s, y, min_points):
    """Scan the hinge over the samples, then refine it between the neighbouring samples."""
    n = s.size
    ks = range(min_points - 1, n - min_points + 1)
    k = min(ks, key=lambda j: _hinge_fit(s, y, s[j])[2])
    lo, hi = s[max(k - 1, min_points - 1)], s[min(k + 1, n - min_points)]
    best = s[k]
    for a, b in ((lo, s[k]), (s[k], hi)):
        if b > a:
            r = minimize_scalar(
                lambda x: _hinge_fit(s, y, x)[2],
                bounds=(a, b),
                method="bounded",
                options={"xatol": 1e-10 * (1.0 + abs(b))},
            )
            if r.fun < _hinge_fit(s, y, best)[2]:
                best = float(r.x)
    coef, cov, rss = _hinge_fit(s, y, best)
    err = np.sqrt(np.diag(cov) * rss / max(n - 4, 1))
    bounds = ((s[0], best, s <= best), (best, s[-1], s >= best))
    fit1, fit2 = (
        FitResult(
            float(coef[j]),
            float(err[j]),
            float(np.exp(coef[0] - coef[j] * best)),
            float(np.exp(lo)),
            float(np.exp(hi)),
            int(np.count_nonzero(used)),
        )
        for j, (lo, hi, used) in zip((1, 2), bounds, strict=True)
    )
    return fit1, fit2, float(np.exp(best))


def _two_regimes_segments(s, y, min_points):
    """Best split into two independent lines; t_x is the geometric midpoint of the split."""
    n = s.size
    k = min(
        range(min_points, n - min_points + 1),
        key=lambda j: _line_fit(s[:j], y[:j])[3] + _line_fit(s[j:], y[j:])[3],
    )
    fits = []
    for ss, yy in ((s[:k], y[:k]), (s[k:], y[k:])):
        a, e, c, _ = _line_fit(ss, yy)
        fits.append(
            FitResult(a, e, float(np.exp(c)), float(np.exp(ss[0])), float(np.exp(ss[-1])), ss.size)
        )
    return fits[0], fits[1], float(np.exp(0.5 * (s[k - 1] + s[k])))


def fit_two_regimes(t, xi, t_min=0.0, t_max=np.inf, min_points=5, continuous=True):
    """Two power laws with an automatic crossover t_x minimising the total squared residual.

    **Arguments:** t, xi series; [t_min, t_max] the window; min_points per regime; continuous
    selects the broken power law (True, default) or two independent segments (False).
    **Returns:** (fit1, fit2, t_x). Slope errors are conditional on t_x (sigma^2 = RSS/(n-4)
    for the broken law, RSS/(n_k-2) per segment otherwise).
    """
    s, y = _log_window(t, xi, t_min, t_max)
    if s.size < 2 * min_points:
        raise ValueError(f"fit_two_regimes: {s.size} usable points, need {2 * min_points}")
    if continuous:
        return _two_regimes_continuous(s, y, min_points)
    return _two_regimes_segments(s, y, min_points)
