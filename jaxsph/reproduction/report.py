"""The reproduction report: ``OUT/report.md`` with the main table, remarks, the conduction
table, one section per spinodal run and the figures (built from the run directories)."""

from __future__ import annotations

import os
import platform
from pathlib import Path

from jaxsph.reproduction.analyse import analyse_conduction, analyse_spinodal, analyse_sweep
from jaxsph.reproduction.discussion import agreement, remarks
from jaxsph.reproduction.figures import draw_figures
from jaxsph.reproduction.record import Record
from jaxsph.reproduction.scales import Scale, experiments
from jaxsph.reproduction.tables import fmt, main_rows, md_table, pm


def _spinodal_section(name, a, rec) -> list[str]:
    """One run's markers, late statistics and free fits after t_ξ."""
    lines = [f"### {name}", ""]
    lines.append(
        f"T0 = {a['T0']:g}, thermostat {'on' if a['thermostat'] else 'off'}; "
        f"ran to t = {fmt(a['t_last'])} (planned {fmt(a['t_end_planned'])}), "
        f"{a['steps']} steps, wall {fmt(a['wall'])} s, final dt {fmt(a['dt_end'])}; "
        f"run directory `{rec.outdir.name}/` (snapshots, series.csv, checkpoint)."
    )
    if a["error"]:
        lines.append(
            f"\n**SimulationError:** {a['error']} (the series up to the failure is analysed)."
        )
    if a["stopped"]:
        lines.append(f"\n**Stopped early:** {a['stopped']}.")
    lines.append("")
    lines.append(
        md_table(
            [
                "t_D",
                "t_ξ",
                "t_x (ξ_l two-regime fit)",
                "E_kin peak (t)",
                "late T̄",
                "late T_liq / T_vap",
                "late ρ_liq / ρ_vap (median)",
                "clusters at 2% liquid / end",
            ],
            [
                [
                    fmt(a["t_D"]),
                    fmt(a["t_xi"]),
                    fmt(a["t_x"]),
                    f"{fmt(a['E_kin_peak'])} ({fmt(a['t_E_peak'])})",
                    fmt(a["late_T_mean"], 4),
                    f"{fmt(a['late_T_liq'])} / {fmt(a['late_T_vap'])}",
                    f"{fmt(a['late_rho_med_liq'], 4)} / {fmt(a['late_rho_med_vap'], 4)}",
                    f"{a['n_clusters_early']} / {a['n_clusters_end']}",
                ]
            ],
        )
    )
    free = []
    if a["fit_l"]:
        free.append(
            [
                "ξ_l, single power law",
                f"{fmt(a['fit_l'].t_min)}–{fmt(a['fit_l'].t_max)}",
                pm(a["fit_l"].exponent, a["fit_l"].exponent_stderr),
            ]
        )
    if a["fit_v"]:
        free.append(
            [
                "ξ_v, single power law",
                f"{fmt(a['fit_v'].t_min)}–{fmt(a['fit_v'].t_max)}",
                pm(a["fit_v"].exponent, a["fit_v"].exponent_stderr),
            ]
        )
    if a["two_l"]:
        f1, f2, tx = a["two_l"]
        free.append(
            [
                "ξ_l, regime 1 (broken power law)",
                f"{fmt(f1.t_min)}–{fmt(tx)}",
                pm(f1.exponent, f1.exponent_stderr),
            ]
        )
        free.append(
            [
                "ξ_l, regime 2 (broken power law)",
                f"{fmt(tx)}–{fmt(f2.t_max)}",
                pm(f2.exponent, f2.exponent_stderr),
            ]
        )
    if free:
        lines += [
            "",
            "Free fits after t_ξ (our own intervals):",
            "",
            md_table(["fit", "t interval", "α"], free),
        ]
    lines.append("")
    return lines


def write_report(
    records: dict[str, Record],
    out_dir,
    scale: Scale | None = None,
    wall: float | None = None,
) -> Path:
    """Analyse ``records`` (name -> :class:`~.runs.Record`) and write ``out_dir/report.md``
    plus ``out_dir/figures/*.png``."""
    out_dir = Path(out_dir)
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    conduction = analyse_conduction(records)
    analyses = {
        n: analyse_spinodal(r)
        for n, r in sorted(records.items())
        if r.exp.kind == "spinodal" and len(r.series.get("time", ())) > 0
    }
    sweep = analyse_sweep(list(analyses.values())) if analyses else None
    times = scale.spinodal.snapshot_times if scale is not None else (0.5, 1.0, 2.0, 5.0)
    figs = draw_figures(records, analyses, conduction, sweep, fig_dir, times)
    rows = main_rows(conduction, analyses, sweep)
    L = [
        "# Reproduction of Pütz & Nielaba, PRE 91, 032303 (2015) — "
        f"scale `{scale.name if scale else '?'}`",
        "",
    ]
    if scale is not None:
        L += [f"**Set-up:** {scale.description}.", ""]
    if wall is not None:
        L += [
            f"**Wall time:** {wall:.0f} s ({wall / 60:.1f} min) on {platform.node()} "
            f"({platform.machine()}, {os.cpu_count()} CPUs).",
            "",
        ]
    failed = {n: r.error for n, r in records.items() if r.error}
    stopped = {n: r.stopped for n, r in records.items() if r.stopped}
    if scale is not None:
        missing = [e.name for e in experiments(scale) if e.name not in records]
        if missing:
            L += [f"**Not run:** {', '.join(missing)}.", ""]
    if failed:
        L += (
            ["**Runs stopped by a SimulationError or failed to start:**", ""]
            + [f"- `{n}`: {m}" for n, m in failed.items()]
            + [""]
        )
    if stopped:
        L += ["**Runs cut short:**", ""] + [f"- `{n}`: {m}" for n, m in stopped.items()] + [""]
    L += [
        "Differences are ours − paper (relative). Paper values marked *Fig. 10 fit* or *Table II "
        "start* are inferred (docs/equations.md §10, §12, item 7), not quoted numbers.",
        "",
        "## Main table",
        "",
        md_table(
            ["quantity", "paper", "ours", "difference", "agrees", "note"],
            [r[:4] + [agreement(r)] + r[4:] for r in rows],
        ),
        "",
        "*agrees*: within 15% (times, densities, temperatures) or 0.05 (exponents); "
        "'–' where the paper gives no number.",
        "",
    ]
    if scale is not None and scale.notes:
        L += (
            ["## What limits the agreement at this scale", ""]
            + [f"- {n}" for n in scale.notes]
            + [""]
        )
    L += remarks(analyses, scale, rows)
    if conduction:
        L += ["## Conduction test (Sec. III A, docs/equations.md §8)", ""]
        L.append(
            md_table(
                [
                    "N",
                    "thermostat",
                    "t",
                    "mean abs error",
                    "mean offset",
                    "initial ⟨T⟩",
                    "SPH ρ bias",
                    "wall [s]",
                    "error",
                ],
                [
                    [
                        r["n"],
                        fmt(r["thermostat"]),
                        fmt(r["t"]),
                        fmt(r["mae"], 3),
                        fmt(r["offset"], 3),
                        fmt(r["T_mean0"], 4),
                        f"{100 * r['rho_bias']:+.3f}%",
                        fmt(r["wall"]),
                        r["error"] or "",
                    ]
                    for r in conduction
                ],
            )
        )
        L.append("")
    if analyses:
        L += ["## Spinodal runs (Sec. III B)", ""]
        for name, a in analyses.items():
            L += _spinodal_section(name, a, records[name])
    L += ["## Figures", ""]
    for label, path in figs.items():
        if str(path).startswith("FAILED"):
            L.append(f"- {label}: {path}")
        else:
            L.append(f"- {label}: ![{label}]({path.relative_to(out_dir).as_posix()})")
    L.append("")
    report = out_dir / "report.md"
    report.write_text("\n".join(L), encoding="utf-8")
    return report


__all__ = ["write_report"]
