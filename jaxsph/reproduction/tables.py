"""The report's main table: one row per compared quantity (paper, ours, difference, note).

Rows come from the analyses of :mod:`.analyse`; the paper's values from :mod:`.paper`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from jaxsph.analysis import thermo
from jaxsph.reproduction.paper import (
    ENERGY_BALANCE_T_NT,
    PAPER_FIG10,
    PAPER_T_D_08,
    PAPER_T_NT,
    PAPER_T_X,
    T_C,
    paper_t_D,
    paper_t_xi,
)


def fmt(x, digits=3) -> str:
    """A number for a table: '–' for None/NaN, fixed or scientific by size."""
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return "yes" if x else "no"
    x = float(x)
    if not math.isfinite(x):
        return "–"
    return f"{x:.{digits}g}"


def diff(ours, paper, digits=3) -> str:
    """'ours - paper (relative %)' or '–'."""
    try:
        o, p = float(ours), float(paper)
    except (TypeError, ValueError):
        return "–"
    if not (math.isfinite(o) and math.isfinite(p)):
        return "–"
    d = o - p
    rel = f" ({100 * d / abs(p):+.0f}%)" if p != 0 else ""
    return f"{d:+.{digits}g}{rel}"


def pm(v, e):
    return "–" if v is None or not np.isfinite(v) else f"{v:.3f} ± {e:.3f}"


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in r) + " |")
    return "\n".join(lines)


def main_rows(
    conduction: list[dict], analyses: dict[str, dict], sweep: dict | None
) -> list[list[str]]:
    """Rows (quantity, paper, ours, difference, note) of the report's main table."""
    return _conduction_rows(conduction) + _quench_rows(analyses) + _sweep_rows(analyses, sweep)


def _conduction_rows(conduction: list[dict]) -> list[list[str]]:
    """Conduction offsets and errors at the finest N, and their trends with N (Fig. 1)."""
    rows: list[list[str]] = []
    if conduction:
        n_max = max(r["n"] for r in conduction)
        for r in conduction:
            if r["n"] != n_max:
                continue
            tag = "with thermostat" if r["thermostat"] else "no thermostat"
            paper_off = (
                "≈ 0 (thermostat removes it)" if r["thermostat"] else "> 0 (slight overestimate)"
            )
            rows.append(
                [
                    f"conduction N={r['n']}, {tag}: mean offset of T(x, t={fmt(r['t'])})",
                    paper_off,
                    fmt(r["offset"], 2),
                    "–",
                    _cond_note(r),
                ]
            )
            rows.append(
                [
                    f"conduction N={r['n']}, {tag}: mean abs error, 50 bins",
                    "small (Fig. 1, not quantified)",
                    fmt(r["mae"], 2),
                    "–",
                    "see the conduction section for every N",
                ]
            )
        nt = sorted((r for r in conduction if not r["thermostat"]), key=lambda r: r["n"])
        wt = {r["n"]: r for r in conduction if r["thermostat"]}
        for r in nt:
            if r["n"] == n_max and np.isfinite(r["offset"]):
                pred = 2.0 * r["rho_bias"] * r["rho0"]  # a (<rho> - rho0) / k (Eq. 12)
                rows.append(
                    [
                        f"conduction N={r['n']}, no thermostat: offset vs a(⟨ρ⟩ − ρ0)/k",
                        f"{fmt(pred, 3)} (the paper's explanation, from our ⟨ρ⟩)",
                        fmt(r["offset"], 3),
                        diff(r["offset"], pred),
                        "the offset is the SPH density bias, not a conduction error",
                    ]
                )
        wts = [wt[n] for n in sorted(wt)]
        if len(wts) >= 2:
            dec = bool(np.all(np.diff([r["mae"] for r in wts]) < 0))
            rows.append(
                [
                    "conduction error with thermostat falls with N",
                    "yes (Fig. 1, expected)",
                    fmt(dec),
                    "–",
                    ", ".join(f"{r['n']}: {fmt(r['mae'])}" for r in wts),
                ]
            )
        if nt and wt:
            better = all(wt[r["n"]]["mae"] < r["mae"] for r in nt if r["n"] in wt)
            rows.append(["thermostat lowers the error at every N", "yes", fmt(better), "–", ""])
    return rows


def _quench_rows(analyses: dict[str, dict]) -> list[list[str]]:
    """T0 = 0.8 with and without thermostat: markers, Table I, late temperature and phases."""
    rows: list[list[str]] = []
    for key, label in (("sd_T0.80_wt", "with thermostat"), ("sd_T0.80_nt", "no thermostat")):
        a = analyses.get(key)
        if a is None:
            continue
        rows.append(
            [
                f"T0=0.8 {label}: t_D",
                fmt(PAPER_T_D_08),
                fmt(a["t_D"]),
                diff(a["t_D"], PAPER_T_D_08),
                _run_note(a),
            ]
        )
        rows.append(
            [
                f"T0=0.8 {label}: t_ξ",
                "≈ " + fmt(0.65 if a["thermostat"] else 1.0) + " (start of Table I fits)",
                fmt(a["t_xi"]),
                diff(a["t_xi"], 0.65 if a["thermostat"] else 1.0),
                "",
            ]
        )
        rows.extend(_interval_rows(f"T0=0.8 {label}", a))
        tl = a["late_T_mean"]
        if a["thermostat"]:
            rho_v, rho_l, _ = thermo.binodal(0.8)
            rows.append(
                [
                    "T0=0.8 with thermostat: late median ρ_liq",
                    f"{rho_l:.3f} (binodal at 0.8)",
                    fmt(a["late_rho_med_liq"], 4),
                    diff(a["late_rho_med_liq"], rho_l),
                    f"t ≥ {fmt(a['late_t_from'])}; late T_liq {fmt(a['late_T_liq'])}",
                ]
            )
            rows.append(
                [
                    "T0=0.8 with thermostat: late median ρ_vap",
                    f"{rho_v:.4f} (binodal at 0.8)",
                    fmt(a["late_rho_med_vap"], 4),
                    diff(a["late_rho_med_vap"], rho_v),
                    f"late T_vap {fmt(a['late_T_vap'])}; "
                    + _drift_note(a, "rho_med_vap")
                    + _bulk_note(a["bulk"]),
                ]
            )
            if "split_rho_vap" in a:
                rows.append(
                    [
                        "T0=0.8 with thermostat: vapour mass fraction at t_end",
                        f"{fmt(1 - a['lever_liquid_fraction'], 3)} (lever rule at 0.8)",
                        fmt(1 - a["liquid_fraction_end"], 3),
                        diff(1 - a["liquid_fraction_end"], 1 - a["lever_liquid_fraction"]),
                        "volume conservation at this split and the late ρ_liq forces ρ_vap = "
                        f"{fmt(a['split_rho_vap'], 4)}; the liquid fraction changed by "
                        f"{a['late_liquid_fraction_drift']:+.4f} over the late window",
                    ]
                )
                rows.append(
                    [
                        "T0=0.8 with thermostat: late P_liq / P_vap (EOS at the medians)",
                        f"{fmt(a['P_sat'], 4)} (P_sat at 0.8) for both",
                        f"{fmt(a['late_P_liq'], 4)} / {fmt(a['late_P_vap'], 4)}",
                        diff(a["late_P_liq"], a["P_sat"])
                        + " / "
                        + diff(a["late_P_vap"], a["P_sat"]),
                        "equal pressures above P_sat: mechanical, not chemical, equilibrium",
                    ]
                )
        else:
            rows.append(
                [
                    "T0=0.8 no thermostat: late mean T",
                    f"≈ {PAPER_T_NT} at t=20 (energy balance {ENERGY_BALANCE_T_NT})",
                    fmt(tl, 4),
                    diff(tl, ENERGY_BALANCE_T_NT),
                    _drift_note(a, "T_mean", 0.005) + f"median over t ≥ {fmt(a['late_t_from'])}; "
                    "our energy balance "
                    f"{fmt(a['energy_balance_T'], 4)} (ū0 = {fmt(a['u_mean0'], 4)})",
                ]
            )
            if np.isfinite(tl) and tl < T_C:
                rho_v, rho_l, _ = thermo.binodal(tl)
                rows.append(
                    [
                        "T0=0.8 no thermostat: late median ρ_liq / ρ_vap",
                        f"{rho_l:.3f} / {rho_v:.3f} (binodal at our late T̄)",
                        f"{fmt(a['late_rho_med_liq'], 4)} / {fmt(a['late_rho_med_vap'], 4)}",
                        diff(a["late_rho_med_liq"], rho_l)
                        + " / "
                        + diff(a["late_rho_med_vap"], rho_v),
                        "",
                    ]
                )
    return rows


def _sweep_rows(analyses: dict[str, dict], sweep: dict | None) -> list[list[str]]:
    """The quench sweep: markers against Fig. 10 / Table II, E_kin peaks, nucleation at 1.1."""
    rows: list[list[str]] = []
    sweep_runs = sorted((a for a in analyses.values() if a["thermostat"]), key=lambda a: a["T0"])
    for a in sweep_runs:
        T0 = a["T0"]
        if abs(T0 - 0.8) > 1e-9:
            p_tD = paper_t_D(T0) if T0 < 1.1 - 1e-9 else np.nan
            rows.append(
                [
                    f"T0={T0:g}: t_D",
                    fmt(p_tD) + " (Fig. 10 fit)" if np.isfinite(p_tD) else "– (not in Fig. 10)",
                    fmt(a["t_D"]),
                    diff(a["t_D"], p_tD),
                    _run_note(a),
                ]
            )
            if np.isfinite(paper_t_xi(T0)) or np.isfinite(a["t_xi"]):
                rows.append(
                    [
                        f"T0={T0:g}: t_ξ",
                        fmt(paper_t_xi(T0))
                        + (" (Table II start)" if np.isfinite(paper_t_xi(T0)) else ""),
                        fmt(a["t_xi"]),
                        diff(a["t_xi"], paper_t_xi(T0)),
                        "",
                    ]
                )
            rows.extend(_interval_rows(f"T0={T0:g}", a))
        rows.append(
            [
                f"T0={T0:g}: E_kin peak (time)",
                "O(1e-2), between t_D and t_ξ",
                f"{fmt(a['E_kin_peak'])} (t = {fmt(a['t_E_peak'])})",
                "–",
                _peak_note(a),
            ]
        )
    if sweep is not None:
        for key, label in (
            ("t_D", "α_D (t_D ∝ ε^α)"),
            ("t_xi", "α_ξ (t_ξ ∝ ε^α)"),
            ("t_x", "α_x (t_x ∝ ε^α)"),
        ):
            f = sweep.get(f"fit_{key}")
            p, pe = PAPER_FIG10[key]
            rows.append(
                [
                    label,
                    pm(p, pe) + (" (unresolved: docs/equations.md §12)" if key == "t_x" else ""),
                    pm(f.exponent, f.exponent_stderr)
                    if f
                    else f"– ({sweep[f'n_{key}']} point(s), need 3)",
                    diff(f.exponent if f else np.nan, p),
                    "T0 < 1.1, thermostat runs",
                ]
            )
        if len(sweep["E_kin_peaks"]) >= 2:
            rows.append(
                [
                    "E_kin peak falls with T0",
                    "yes (Fig. 5)",
                    fmt(sweep["E_kin_decreasing"]),
                    "–",
                    ", ".join(f"{T:g}: {fmt(p)}" for T, p in sweep["E_kin_peaks"]),
                ]
            )
    a11 = analyses.get("sd_T1.10_wt")
    if a11 is not None:
        rows.append(
            [
                "T0=1.1: nucleation-like (few isolated droplets, late t_D)",
                "yes; E_kin still growing at t = 50",
                _nucleation_text(a11, analyses),
                "–",
                f"E_kin still growing at t_end: {fmt(a11['E_kin_growing_at_end'])}",
            ]
        )
    return rows


def _interval_rows(prefix: str, a: dict[str, Any]) -> list[list[str]]:
    """Main-table rows of the growth exponents fitted over the paper's intervals."""
    rows = []
    for f in a["paper_interval_fits"]:
        name = "ξ_l" if f["phase"] == "l" else "ξ_v"
        rows.append(
            [
                f"{prefix}: α({name}), t ∈ [{fmt(f['lo'])}, {fmt(f['hi'])}]",
                pm(f["paper"], f["paper_err"]),
                pm(f["ours"], f["ours_err"]),
                diff(f["ours"], f["paper"]),
                _interval_note(f, a),
            ]
        )
    return rows


def _cond_note(r):
    note = f"initial ⟨T⟩ = {fmt(r['T_mean0'], 4)} (SPH ρ bias {100 * r['rho_bias']:+.2f}%)"
    return note + (f"; FAILED: {r['error']}" if r["error"] else "")


def _run_note(a):
    if a["error"]:
        return f"run failed at t = {fmt(a['t_last'])}: {a['error']}"
    if a["stopped"]:
        return a["stopped"]
    if not np.isfinite(a["t_D"]):
        return f"no demixing by t = {fmt(a['t_last'])}"
    return ""


def _interval_note(f, a):
    if not np.isfinite(f["ours"]):
        return f"interval not reached (run ends at t = {fmt(a['t_last'])})"
    notes = []
    if f["clipped"]:
        notes.append(f"clipped to t ≤ {fmt(f['fit_t_max'])} (run end)")
    if np.isfinite(a["t_xi"]) and f["lo"] < a["t_xi"]:
        notes.append(f"starts before our t_ξ = {fmt(a['t_xi'])}")
    free = a["fit_l"] if f["phase"] == "l" else a["fit_v"]
    if free is not None and f["lo"] <= min(PAPER_T_X.values()):
        notes.append(f"ours from our t_ξ to t_end: {free.exponent:.3f}")
        if f["phase"] == "l" and a["two_l"] is not None:
            f1, f2, tx = a["two_l"]
            notes.append(
                f"broken power law: {f1.exponent:.3f} to t = {fmt(tx)}, then {f2.exponent:.3f}"
            )
    return "; ".join(notes)


def _peak_note(a):
    if not np.isfinite(a["t_D"]):
        return "no demixing"
    ok = a["t_D"] <= a["t_E_peak"] <= (a["t_xi"] if np.isfinite(a["t_xi"]) else np.inf)
    return f"t_D ≤ t_peak ≤ t_ξ: {fmt(bool(ok))}" + (
        "; still growing at t_end" if a["E_kin_growing_at_end"] else ""
    )


def _nucleation_text(a11, analyses):
    if not np.isfinite(a11["t_D"]):
        return f"no liquid by t = {fmt(a11['t_last'])}"
    ref = analyses.get("sd_T0.80_wt")
    ref_txt = f" (T0=0.8: {ref['n_clusters_early']})" if ref else ""
    return (
        f"{a11['n_clusters_early']} clusters when 2% is liquid{ref_txt}; "
        f"{a11['n_clusters_end']} at t_end; t_D = {fmt(a11['t_D'])}"
    )


def _drift_note(a, key, tol=0.02):
    d = a[f"late_{key}_drift"]
    v = a[f"late_{key}"]
    if not np.isfinite(v) or abs(d) < tol * abs(v):
        return ""
    return (
        f"still {'falling' if d < 0 else 'rising'} ({d:+.3g} over t = "
        f"{fmt(a['late_t_from'])}–{fmt(a['t_last'])}); "
    )


def _bulk_note(b):
    if not b:
        return ""
    return (
        f"at t_end, particles > h from the liquid: ρ_vap {fmt(b['rho_vap'], 3)} "
        f"({b['n_vap']} particles, T {fmt(b['T_vap'])}, P {fmt(b['P_vap'])}); bulk liquid "
        f"P {fmt(b['P_liq'])}; P_sat(0.8) = 0.0492"
    )


__all__ = ["diff", "fmt", "main_rows", "md_table", "pm"]
