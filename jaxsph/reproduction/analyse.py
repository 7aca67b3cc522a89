"""Derived quantities of the experiments, computed from their run directories
(docs/equations.md §8, §9).

Everything is read from ``series.csv`` (one row per output) and, where particles are needed
(liquid clusters, bulk phases, conduction profiles), from the snapshots; the t_D / t_xi markers
are :func:`jaxsph.analysis.demixing_markers`, the same as ``jaxsph analyze`` reports.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from jaxsph import analysis
from jaxsph.analysis import thermo
from jaxsph.io import read_snapshot
from jaxsph.physics.eos import pressure
from jaxsph.physics.kernel import nominal_h
from jaxsph.reproduction.paper import RHO_C, T_C, energy_balance_temperature, epsilon, paper_rows
from jaxsph.reproduction.record import Record


def _safe_fit(t, xi, lo, hi):
    try:
        return analysis.fit_power_law(t, xi, lo, hi)
    except (ValueError, FloatingPointError):
        return None


def late_window(t, frac=0.25):
    """Mask of the last ``frac`` of the run in time (t >= (1 - frac) t_last)."""
    t = np.asarray(t, dtype=np.float64)
    return t >= (1.0 - frac) * t[-1]


def liquid_clusters(pos, rho, h, box=1.0, rho_t=RHO_C, min_size=3):
    """(number of liquid clusters with >= ``min_size`` particles, largest cluster fraction).

    Liquid particles closer than half their median support radius are linked (periodic box).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    liq = np.asarray(rho) > rho_t
    n_l = int(np.count_nonzero(liq))
    if n_l == 0:
        return 0, 0.0
    p = np.mod(np.asarray(pos, np.float64)[liq], box)
    p = np.where(p >= box, 0.0, p)
    r = 0.5 * float(np.median(np.asarray(h)[liq]))
    ij = cKDTree(p, boxsize=box).query_pairs(r, output_type="ndarray")
    graph = coo_matrix((np.ones(len(ij)), (ij[:, 0], ij[:, 1])), shape=(n_l, n_l))
    _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    return int(np.count_nonzero(sizes >= min_size)), float(sizes.max() / n_l)


def domain_bulk_phases(
    pos, rho, T, n_ngb, mass, dim=2, box=1.0, rho_t=RHO_C, a=2.0, b=0.5, k_B=1.0
):
    """Phase statistics of the particles farther than their support radius from the other phase,
    for domains of any shape (the spinodal's; :func:`jaxsph.analysis.phases.bulk_phases` is
    the flat slab's, measured away from its two interfaces).

    h_i = (n_ngb m / (V_d rho_i))^(1/d) (fixed kernel mass, docs/equations.md §3). Returns the
    counts, median densities, mean temperatures and EOS pressures (Eq. 11) of bulk liquid and
    vapour.
    """
    rho, T = np.asarray(rho, np.float64), np.asarray(T, np.float64)
    liq = rho > rho_t
    d = analysis.nearest_other_phase_distance(pos, liq, box)
    h = nominal_h(rho, np.asarray(mass, np.float64), n_ngb, dim)
    out = {}
    for name, own in (("liq", liq), ("vap", ~liq)):
        bulk = own & (d > h)
        out[f"n_{name}"] = int(np.count_nonzero(bulk))
        r_med = float(np.median(rho[bulk])) if np.any(bulk) else np.nan
        T_mean = float(np.mean(T[bulk])) if np.any(bulk) else np.nan
        out[f"rho_{name}"], out[f"T_{name}"] = r_med, T_mean
        out[f"P_{name}"] = float(pressure(r_med, T_mean, a, b, k_B))
    return out


def phase_balance(a: dict[str, Any], rho0: float = 0.5) -> dict[str, float]:
    """Late phase split against the lever rule, and the pressures of both phases.

    ``lever_liquid_fraction`` (docs/equations.md §6) against the run's ``liquid_fraction_end``;
    ``split_rho_vap``, the vapour density volume conservation forces at the measured split
    and liquid density; ``late_P_liq``, ``late_P_vap``, the EOS pressures of the late medians,
    against ``P_sat``. Equal pressures above P_sat with a split short of the lever rule mean
    mechanical but not chemical (Maxwell) equilibrium.
    """
    T0 = a["T0"]
    if T0 >= T_C:
        return {}
    _, _, P_sat = thermo.binodal(T0)
    out = {"lever_liquid_fraction": thermo.lever_rule(rho0, T0)[1], "P_sat": float(P_sat)}
    out["split_rho_vap"] = float(
        thermo.vapour_density_from_fraction(rho0, a["liquid_fraction_end"], a["late_rho_med_liq"])
    )
    for ph in ("liq", "vap"):
        rho, T = a[f"late_rho_med_{ph}"], a[f"late_T_{ph}"]
        out[f"late_P_{ph}"] = float(pressure(rho, T, 2.0, 0.5, 1.0))
    return out


def _late_statistics(a, s, t, demixed):
    late = late_window(t)
    for key in ("T_mean", "T_liq", "T_vap", "rho_med_liq", "rho_med_vap"):
        v = s[key][late]
        use = np.any(np.isfinite(v)) and (demixed or key == "T_mean")
        a[f"late_{key}"] = float(np.nanmedian(v)) if use else np.nan
    a["late_t_from"] = float(t[late][0])
    for key in ("rho_med_liq", "rho_med_vap", "T_mean"):
        v = s[key][late]
        ok = np.isfinite(v)
        a[f"late_{key}_drift"] = float(v[ok][-1] - v[ok][0]) if demixed and ok.sum() > 1 else 0.0
    n_liq, n_tot = s["n_liq"], s["n_liq"] + s["n_vap"]
    a["liquid_fraction_end"] = float(n_liq[-1] / max(1.0, n_tot[-1]))
    frac_late = n_liq[late] / np.maximum(1.0, n_tot[late])
    a["late_liquid_fraction_drift"] = float(frac_late[-1] - frac_late[0])


def _particle_statistics(a, rec: Record, t, demixed):
    """Liquid clusters at 2% liquid and at the end; bulk phases at the end (snapshots)."""
    s, p = rec.series, rec.params
    n_liq, n_tot = s["n_liq"], s["n_liq"] + s["n_vap"]
    first = np.flatnonzero(n_liq >= 0.02 * n_tot)
    a["t_liquid_2pct"] = float(t[first[0]]) if first.size else np.nan
    a["n_clusters_early"] = a["n_clusters_end"] = 0
    a["bulk"] = None
    last = rec.snapshot_near(np.inf)
    if last is None:
        return
    a["n_clusters_end"] = liquid_clusters(last.pos, last.rho, last.h, last.box)[0]
    if first.size:
        early = rec.snapshot_near(float(t[first[0]]))
        a["n_clusters_early"] = liquid_clusters(early.pos, early.rho, early.h, early.box)[0]
    if demixed:
        n_ngb = float(p.get("n_ngb", last.parameters.get("n_ngb")))
        a["bulk"] = domain_bulk_phases(
            last.pos, last.rho, last.T, n_ngb, last.mass, last.dim, last.box
        )


def _interval_fits(a, t, xi_l, xi_v, demixed):
    rows = []
    for phase, lo, hi, alpha, err in paper_rows(a["T0"], a["thermostat"]):
        fit = _safe_fit(t, xi_l if phase == "l" else xi_v, lo, hi) if demixed else None
        rows.append(
            {
                "phase": phase,
                "lo": lo,
                "hi": hi,
                "paper": alpha,
                "paper_err": err,
                "ours": fit.exponent if fit else np.nan,
                "ours_err": fit.exponent_stderr if fit else np.nan,
                "clipped": bool(hi > t[-1] + 1e-9),
                "fit_t_max": fit.t_max if fit else np.nan,
                "fit": fit,
            }
        )
    a["paper_interval_fits"] = rows
    a["fit_l"] = a["fit_v"] = a["two_l"] = None
    a["t_x"] = np.nan
    if demixed and np.isfinite(a["t_xi"]):
        a["fit_l"] = _safe_fit(t, xi_l, a["t_xi"], np.inf)
        a["fit_v"] = _safe_fit(t, xi_v, a["t_xi"], np.inf)
        try:
            f1, f2, tx = analysis.fit_two_regimes(t, xi_l, a["t_xi"], np.inf, min_points=8)
        except ValueError:
            return
        a["two_l"] = (f1, f2, tx)
        if f2.exponent > f1.exponent + 0.1:
            a["t_x"] = tx


def analyse_spinodal(rec: Record) -> dict[str, Any]:
    """Markers, growth-law fits and late-time statistics of one spinodal run
    (docs/equations.md §9)."""
    s = {k: np.asarray(v, np.float64) for k, v in rec.series.items()}
    t = s["time"]
    p = rec.params
    rho0, box, dim = float(p.get("rho0", 0.5)), float(p.get("box", 1.0)), int(p.get("dim", 2))
    a: dict[str, Any] = {"T0": rec.exp.T0, "thermostat": rec.exp.thermostat}
    a.update(t_last=float(t[-1]), t_end_planned=rec.exp.t_end, steps=int(s["step"][-1]))
    a.update(error=rec.error, stopped=rec.stopped, wall=rec.wall, dt_end=float(s["dt"][-1]))
    a["t_D"], a["t_xi"] = analysis.demixing_markers(
        t, s["rho_max"], s["xi_v"], s["n_liq"], s["n_vap"], RHO_C
    )
    demixed = bool(np.isfinite(a["t_D"]))
    e = s["E_kin"]
    k = int(np.argmax(e))
    a.update(E_kin_peak=float(e[k]), t_E_peak=float(t[k]), E_kin_end=float(e[-1]))
    a["E_kin_growing_at_end"] = bool(k >= len(e) - max(3, len(e) // 20))
    a["rho_max_final"] = float(s["rho_max"][-1])
    _late_statistics(a, s, t, demixed)
    a["u_mean0"] = float(s["E_int"][0] / (rho0 * box**dim))  # M = rho0 L^d
    a["energy_balance_T"] = energy_balance_temperature(a["u_mean0"], rho0)
    a.update(phase_balance(a, rho0) if demixed else {})
    _particle_statistics(a, rec, t, demixed)
    _interval_fits(a, t, s["xi_l"], s["xi_v"], demixed)
    return a


def conduction_errors(rec: Record, n_bins: int = 50) -> dict[str, Any]:
    """Binned T(x) of every snapshot against the analytic two-interface solution
    (docs/equations.md §8).

    Returns arrays ``t``, ``mae`` (mean |T - T_exact| over the bins), ``offset`` (mean of
    T - T_exact) and the first snapshot's mean density, its spread and mean T.
    """
    p = rec.params
    T_l, T_r = float(p.get("T_left", 0.8)), float(p.get("T_right", 1.0))
    rho0, k_B = float(p.get("rho0", 1.5)), float(p.get("k_B", 1.0))
    chi = float(p.get("kappa", 0.01)) / (rho0 * k_B)
    out: dict[str, Any] = {"t": [], "mae": [], "offset": [], "chi": chi, "rho0": rho0}
    for k, path in enumerate(rec.snapshots()):
        snap = read_snapshot(path)
        box = snap.box
        if k == 0:
            out.update(rho_mean=float(np.mean(snap.rho)), rho_std=float(np.std(snap.rho)))
            out["T_mean0"] = float(np.mean(snap.T))
        centres, mean, _ = analysis.binned_profile(snap.pos[:, 0], snap.T, n_bins, box)
        dev = mean - thermo.conduction_profile(centres / box, snap.time, T_l, T_r, chi / box**2)
        out["t"].append(snap.time)
        out["mae"].append(float(np.nanmean(np.abs(dev))))
        out["offset"].append(float(np.nanmean(dev)))
    return {k: np.asarray(v) if isinstance(v, list) else v for k, v in out.items()}


def analyse_conduction(records: dict[str, Record]) -> list[dict[str, Any]]:
    """One row per (N, thermostat): MAE and mean offset at the last output."""
    rows = []
    cond = [r for r in records.values() if r.exp.kind == "conduction"]
    for r in sorted(cond, key=lambda r: (r.exp.n, r.exp.thermostat)):
        c = conduction_errors(r)
        ok = np.size(c["mae"]) > 0
        rows.append(
            {
                "n": r.exp.n,
                "thermostat": r.exp.thermostat,
                "t": float(c["t"][-1]) if ok else np.nan,
                "mae": float(c["mae"][-1]) if ok else np.nan,
                "offset": float(c["offset"][-1]) if ok else np.nan,
                "T_mean0": c.get("T_mean0", np.nan),
                "rho0": c["rho0"],
                "rho_bias": c.get("rho_mean", np.nan) / c["rho0"] - 1.0,
                "error": r.error or r.stopped,
                "wall": r.wall,
            }
        )
    return rows


def analyse_sweep(analyses: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Power-law fits of t_D, t_xi, t_x against eps (T0 >= 1.1 excluded, as in Fig. 10)."""
    wt = sorted((a for a in analyses if a["thermostat"]), key=lambda a: a["T0"])
    out: dict[str, Any] = {"T0": [a["T0"] for a in wt]}
    for key in ("t_D", "t_xi", "t_x"):
        pts = [
            (epsilon(a["T0"]), a[key]) for a in wt if a["T0"] < 1.1 - 1e-9 and np.isfinite(a[key])
        ]
        out[f"fit_{key}"] = None
        out[f"n_{key}"] = len(pts)
        if len(pts) >= 3:
            e, v = np.array(pts).T
            out[f"fit_{key}"] = _safe_fit(e, v, 0.0, np.inf)
    peaks = [(a["T0"], a["E_kin_peak"]) for a in wt]
    out["E_kin_peaks"] = peaks
    vals = [p for _, p in peaks]
    out["E_kin_decreasing"] = bool(len(vals) >= 2 and all(np.diff(vals) < 0))
    return out


__all__ = [
    "analyse_conduction",
    "analyse_spinodal",
    "analyse_sweep",
    "domain_bulk_phases",
    "conduction_errors",
    "late_window",
    "liquid_clusters",
    "phase_balance",
]
