"""Phase labels, per-phase statistics, the t_D / t_xi markers and binned profiles
(docs/equations.md §9, §8).

A particle is liquid when rho_i > rho_t, with rho_t = rho_c = 1/(3b) = 2/3 in the paper's
units, and vapour otherwise (docs/equations.md §9). Pure numpy; inputs are per-particle arrays.

For a flat liquid slab in its vapour (docs/equations.md §13), :func:`slab_interfaces` locates the
two interfaces on the density profile along one axis and :func:`bulk_phases` measures each phase
away from them: densities, temperatures, pressures (Eq. 11) and chemical potentials (the
specific Gibbs energy of docs/equations.md §6), and the liquid fraction.
"""

from __future__ import annotations

import math

import numpy as np

from jaxsph.analysis.thermo import gibbs

__all__ = [
    "binned_profile",
    "bulk_phases",
    "demixing_markers",
    "phase_labels",
    "phase_stats",
    "rho_threshold",
    "slab_interfaces",
]


def rho_threshold(b=0.5):
    """Phase threshold rho_t = rho_c = 1/(3b) (docs/equations.md §9); 2/3 for b = 1/2."""
    return 1.0 / (3.0 * b)


def phase_labels(rho, rho_t=2.0 / 3.0):
    """Boolean array, True for liquid (rho > rho_t), False for vapour (docs/equations.md §9)."""
    return np.asarray(rho, dtype=np.float64) > rho_t


def _masked_stat(fn, x, mask):
    """fn(x[mask]), or NaN when the mask selects nothing."""
    return float(fn(x[mask])) if np.any(mask) else np.nan


def phase_stats(rho, T, rho_t=2.0 / 3.0):
    """Counts, median density and mean temperature of each phase (docs/equations.md §9; Figs. 4, 8).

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
    """(t_D, t_xi) of one run from its output series (docs/equations.md §9; paper Sec. III B).

    - t_D: when max_i rho_i first exceeds rho_c, linearly interpolated between the last output
      below and the first above (the first output itself if it is already above);
    - t_xi: the output time of the minimum of xi_v(t) over the outputs after t_D at which both
      phases exist (n_liq > 0 and n_vap > 0).

    Either is NaN when never reached. The one definition used by :mod:`jaxsph.drivers.report` and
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
    """Histogram profile: mean of values in n_bins equal bins of x over [0, box)
    (docs/equations.md §8).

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


def _profile_bins(n: int, dim: int) -> int:
    """Default bin count of a slab profile: about one bin per mean particle spacing, 8 to 64."""
    return int(min(64, max(8, round(n ** (1.0 / dim)))))


def slab_interfaces(x, rho, box=1.0, rho_t=2.0 / 3.0, n_bins=None, dim=2):
    """The two interfaces of a liquid slab normal to x: (x_rise, x_fall), NaN if none.

    The per-particle density (SPH rho_i, docs/equations.md §2) is averaged in ``n_bins`` equal bins
    of x (:func:`binned_profile`; default about one bin per mean particle spacing, N^(1/dim), 8 to
    64; an empty bin counts as vapour). The slab is the longest periodic run of bins above
    ``rho_t`` (= rho_c, the docs/equations.md §9 phase threshold); each interface is where the
    profile crosses ``rho_t``, linearly interpolated between the bin centres on either side. The
    liquid occupies (x_rise, x_fall) taken in increasing x modulo ``box`` (so x_fall < x_rise
    when the slab straddles x = 0). Both are NaN when no bin, or every bin, is liquid.
    """
    x = np.asarray(x, dtype=np.float64)
    n_bins = _profile_bins(x.size, dim) if n_bins is None else int(n_bins)
    centres, prof, _ = binned_profile(x, rho, n_bins, box)
    prof = np.where(np.isfinite(prof), prof, 0.0)
    above = prof > rho_t
    if above.all() or not above.any():
        return math.nan, math.nan
    # Longest periodic run of liquid bins: unroll from a vapour bin so no run wraps.
    shift = int(np.flatnonzero(~above)[0])
    rolled = np.roll(above, -shift)
    padded = np.concatenate([[False], rolled, [False]]).astype(np.int8)
    starts = np.flatnonzero(np.diff(padded) == 1)
    ends = np.flatnonzero(np.diff(padded) == -1) - 1
    k = int(np.argmax(ends - starts))
    first, last = (starts[k] + shift) % n_bins, (ends[k] + shift) % n_bins
    dx = box / n_bins

    def crossing(lo_bin, hi_bin):
        """x where the profile crosses rho_t between adjacent bins lo_bin -> hi_bin."""
        p_lo, p_hi = prof[lo_bin], prof[hi_bin]
        frac = (rho_t - p_lo) / (p_hi - p_lo)
        return float(np.mod(centres[lo_bin] + frac * dx, box))

    return crossing((first - 1) % n_bins, first), crossing(last, (last + 1) % n_bins)


def _periodic_distance(x, x0, box):
    d = np.abs(np.mod(x - x0, box))
    return np.minimum(d, box - d)


def bulk_phases(
    pos,
    rho,
    T,
    P,
    h,
    mass,
    box=1.0,
    *,
    axis=0,
    rho_t=2.0 / 3.0,
    margin=2.0,
    core=0.25,
    n_bins=None,
    a=2.0,
    b=0.5,
    k_B=1.0,
    rho_coh=None,
):
    """Bulk liquid and vapour of a liquid slab in its vapour, away from both interfaces.

    **Arguments:**
    - `pos` [N, d], `rho`, `T`, `P`, `h`, `mass` [N]: particle positions, SPH densities,
      temperatures, pressures (the engine's, Eq. 11), support radii and masses.
    - `box`: periodic box side; `axis`: the axis normal to the slab.
    - `rho_t`: phase threshold (rho_c, docs/equations.md §9) for the interfaces and the liquid
    fraction.
    - `margin`: a phase's bulk is its region's particles farther than ``margin`` times the
      region's median support radius from the nearest interface, but the cut is capped at
      (1 - ``core``) of the region's half-width, so at least its central ``core`` fraction
      stays (a vapour h ~ 0.15 - 0.2 in the small 2D and 3D slabs would otherwise leave none).
    - `n_bins`: bins of the profile that locates the interfaces (:func:`slab_interfaces`).
    - `a, b, k_B`: the vdW constants.
    - `rho_coh`: [N] the long-range density rho_bar of the cohesion option
      (:mod:`jaxsph.physics.cohesion`), or None (the paper's model). With it the chemical potential
      takes its cohesive part from rho_bar, g(rho_i, T_i) + 2 a (rho_i - rho_bar_i) (the
      -2 a rho of g is the cohesive part), as ``P`` does in the engine.

    **Returns:** a dict of floats (NaN for an empty bulk, and for everything but the liquid
    fraction when no slab is found):
    - ``x_rise, x_fall``: the interfaces; ``phi_liq``: the slab's width over ``box``;
    - ``x_liq``: the liquid *mass* fraction, particles with rho_i > rho_t (the docs/equations.md §9
      label; interfacial particles count by their own density); ``x_liq_slab``: the mass
      fraction between the interfaces;
    - per phase (``liq``, ``vap``): ``n_bulk_*`` (count), ``rho_*`` (median density,
      docs/equations.md §9), ``T_*`` (mean temperature), ``P_*`` (median pressure), ``mu_*`` (median
      of g(rho_i, T_i), the vdW chemical potential per unit mass, docs/equations.md §6),
      ``rho_coh_*`` (median rho_bar; NaN without ``rho_coh``) and ``cut_*`` (the distance cut used).
    """
    pos = np.asarray(pos, dtype=np.float64)
    rho, T, P, h, mass = (np.asarray(v, dtype=np.float64) for v in (rho, T, P, h, mass))
    dim = pos.shape[1]
    x = np.mod(pos[:, axis], box)
    total = float(np.sum(mass))
    out = {"x_liq": float(np.sum(mass[rho > rho_t]) / total)}
    x_rise, x_fall = slab_interfaces(x, rho, box, rho_t, n_bins, dim)
    out.update(x_rise=x_rise, x_fall=x_fall)
    names = ("phi_liq", "x_liq_slab") + tuple(
        f"{q}_{ph}"
        for ph in ("liq", "vap")
        for q in ("n_bulk", "rho", "T", "P", "mu", "rho_coh", "cut")
    )
    if not math.isfinite(x_rise):
        return {**out, **dict.fromkeys(names, math.nan)}
    width = float(np.mod(x_fall - x_rise, box))
    inside = np.mod(x - x_rise, box) < width
    dist = np.minimum(_periodic_distance(x, x_rise, box), _periodic_distance(x, x_fall, box))
    out["phi_liq"] = width / box
    out["x_liq_slab"] = float(np.sum(mass[inside]) / total)
    mu = gibbs(rho, T, a, b, k_B)
    coh = np.full_like(rho, np.nan)
    if rho_coh is not None:
        coh = np.asarray(rho_coh, dtype=np.float64)
        mu = mu + 2.0 * a * (rho - coh)
    for ph, region, half in (("liq", inside, 0.5 * width), ("vap", ~inside, 0.5 * (box - width))):
        h_med = float(np.median(h[region])) if np.any(region) else 0.0
        cut = min(margin * h_med, (1.0 - core) * half)
        bulk = region & (dist > cut)
        out[f"n_bulk_{ph}"] = int(np.count_nonzero(bulk))
        out[f"cut_{ph}"] = cut
        for key, values, fn in (
            ("rho", rho, np.median),
            ("T", T, np.mean),
            ("P", P, np.median),
            ("mu", mu, np.median),
            ("rho_coh", coh, np.median),
        ):
            out[f"{key}_{ph}"] = _masked_stat(fn, values, bulk)
    return out
