"""Phase labels, per-phase statistics, the t_D / t_xi markers and binned profiles (sheet §9, §8).

A particle is liquid when rho_i > rho_t, with rho_t = rho_c = 1/(3b) = 2/3 in the paper's
units, and vapour otherwise (sheet §9). Pure numpy; inputs are per-particle arrays.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "binned_profile",
    "demixing_markers",
    "phase_labels",
    "phase_stats",
    "rho_threshold",
]


def rho_threshold(b=0.5):
    """Phase threshold rho_t = rho_c = 1/(3b) (sheet §9); 2/3 for b = 1/2."""
    return 1.0 / (3.0 * b)


def phase_labels(rho, rho_t=2.0 / 3.0):
    """Boolean array, True for liquid (rho > rho_t), False for vapour (sheet §9)."""
    return np.asarray(rho, dtype=np.float64) > rho_t


def _masked_stat(fn, x, mask):
    """fn(x[mask]), or NaN when the mask selects nothing."""
    return float(fn(x[mask])) if np.any(mask) else np.nan


def phase_stats(rho, T, rho_t=2.0 / 3.0):
    """Counts, median density and mean temperature of each phase (sheet §9; Figs. 4, 8).

    **Returns:** dict(n_liq, n_vap, rho_med_liq, rho_med_vap, T_mean_liq, T_mean_vap); the
    statistics of an empty phase are NaN.
    """
    rho = np.asarray(rho, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    liq = phase_labels(rho, rho_t)
    vap = ~liq
    return {
        "n_liq": int(np.count_nonzero(liq)),
        "n_vap": int(np.count_nonzero(vap)),
        "rho_med_liq": _masked_stat(np.median, rho, liq),
        "rho_med_vap": _masked_stat(np.median, rho, vap),
        "T_mean_liq": _masked_stat(np.mean, T, liq),
        "T_mean_vap": _masked_stat(np.mean, T, vap),
    }


def demixing_markers(times, rho_max, xi_v, n_liq, n_vap, rho_c=2.0 / 3.0):
    """(t_D, t_xi) of one run from its output series (sheet §9; paper Sec. III B).

    - t_D: when max_i rho_i first exceeds rho_c, linearly interpolated between the last output
      below and the first above (the first output itself if it is already above);
    - t_xi: the output time of the minimum of xi_v(t) over the outputs after t_D at which both
      phases exist (n_liq > 0 and n_vap > 0).

    Either is NaN when never reached. The one definition used by :mod:`jaxsph.report` and
    :mod:`jaxsph.reproduction`.
    """
    t = np.asarray(times, dtype=np.float64)
    r = np.asarray(rho_max, dtype=np.float64)
    above = np.flatnonzero(r > rho_c)
    if above.size == 0:
        return np.nan, np.nan
    k = int(above[0])
    t_D = float(t[k])
    if k > 0:
        t_D = float(t[k - 1] + (rho_c - r[k - 1]) / (r[k] - r[k - 1]) * (t[k] - t[k - 1]))
    xi = np.asarray(xi_v, dtype=np.float64)
    both = (np.asarray(n_liq) > 0) & (np.asarray(n_vap) > 0) & (t > t_D) & np.isfinite(xi)
    if not np.any(both):
        return t_D, np.nan
    return t_D, float(t[both][np.argmin(xi[both])])


def binned_profile(x, values, n_bins=50, box=1.0):
    """Histogram profile: mean of values in n_bins equal bins of x over [0, box) (sheet §8).

    Positions are wrapped periodically. **Returns:** (bin centres, mean per bin, count per
    bin); empty bins have mean NaN.
    """
    x = np.mod(np.asarray(x, dtype=np.float64), box)
    idx = np.minimum((x / box * n_bins).astype(np.int64), n_bins - 1)
    count = np.bincount(idx, minlength=n_bins)
    total = np.bincount(idx, weights=np.asarray(values, dtype=np.float64), minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / count, np.nan)
    centres = (np.arange(n_bins) + 0.5) * box / n_bins
    return centres, mean, count
