"""End-of-run analysis: per-output diagnostics, PNG figures and a short ``report.md``.

Everything here works from the snapshots in an output directory (``jaxsph analyze DIR``), with
:mod:`jaxsph.analysis` doing the physics: phase statistics and ξ_l, ξ_v (docs/equations.md §9), the
binodal (docs/equations.md §6) and the conduction profile (docs/equations.md §8). Spinodal-type runs
get density slices at several times, the (ρ, T) path of each phase over binodal and spinodal, ξ(t)
on log-log axes and E_kin(t); conduction runs get binned T(x) profiles against the analytic
solution.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from jaxsph import analysis
from jaxsph.core.state import kinetic_energy
from jaxsph.io import SnapshotError, list_snapshots, read_series, read_snapshot, series_path

REPORT_NAME = "report.md"
CONDUCTION_SCENES = ("conduction", "conduction-dynamic")

#: Scenes of phases already apart (an interface from the start): their report is the
#: evolution of their own series columns (name -> (column, label) pairs), not the demixing.
INTERFACE_SCENES = {
    "slab": (
        ("bulk_rho_liq", "bulk rho liquid"),
        ("bulk_rho_vap", "bulk rho vapour"),
        ("bulk_P_liq", "bulk P liquid"),
        ("bulk_P_vap", "bulk P vapour"),
        ("bulk_mu_liq", "bulk mu liquid"),
        ("bulk_mu_vap", "bulk mu vapour"),
        ("x_liq", "liquid mass fraction"),
    ),
    "droplet": (
        ("drop_R", "R"),
        ("drop_rho_in", "rho inside"),
        ("drop_rho_out", "rho outside"),
        ("drop_P_in", "P inside"),
        ("drop_P_out", "P outside"),
        ("drop_delta_P", "Delta P"),
    ),
    "collision": (("rho_max", "rho max"), ("T_mean", "mean T"), ("E_kin", "E_kin")),
}
INTERFACE_SCENES["coalescence"] = INTERFACE_SCENES["droplet"]

#: Rows of the over-time table of an interface scene (spread over the outputs).
TABLE_ROWS = 8


# ---------------------------------------------------------------------------------------------
# Diagnostics of one output


class _Particles(NamedTuple):
    """The two fields :func:`jaxsph.core.state.kinetic_energy` reads."""

    mass: np.ndarray
    vel: np.ndarray


def diagnostics(pos, vel, mass, u, rho, T, box, b=0.5) -> dict[str, float]:
    """Scalar diagnostics of one output (the series.csv columns besides time, step, dt).

    Phases split at rho_t = rho_c = 1/(3b); ``T_liq``/``T_vap`` are phase means, ``rho_med_*``
    phase medians, ``xi_l``/``xi_v`` the lengths of paper Eq. 16.
    """
    pos, vel, mass, u, rho, T = (np.asarray(x, np.float64) for x in (pos, vel, mass, u, rho, T))
    rho_t = analysis.rho_threshold(b)
    stats = analysis.phase_stats(rho, T, rho_t)
    xi_l, xi_v = analysis.characteristic_lengths(pos, rho, box, rho_t)
    e_kin = float(kinetic_energy(_Particles(mass, vel)))
    e_int = float(np.sum(mass * u))
    return {
        "E_kin": e_kin,
        "E_int": e_int,
        "E_tot": e_kin + e_int,
        "T_mean": float(np.mean(T)),
        "T_liq": stats["T_mean_liq"],
        "T_vap": stats["T_mean_vap"],
        "rho_med_liq": stats["rho_med_liq"],
        "rho_med_vap": stats["rho_med_vap"],
        "xi_l": xi_l,
        "xi_v": xi_v,
        "n_liq": stats["n_liq"],
        "n_vap": stats["n_vap"],
        "rho_max": float(np.max(rho)),
    }


def _table(snapshots) -> dict[str, np.ndarray]:
    """Per-snapshot diagnostics as arrays (plus ``time``)."""
    rows = []
    for s in snapshots:
        b = float(s.parameters.get("b", 0.5))
        diag = diagnostics(s.pos, s.vel, s.mass, s.u, s.rho, s.T, s.box, b)
        rows.append({"time": s.time, **diag})
    return {k: np.array([r[k] for r in rows], dtype=np.float64) for k in rows[0]}


def load_snapshots(outdir) -> list:
    """Every snapshot in ``outdir`` (SnapshotError for none, or for a damaged one)."""
    paths = list_snapshots(outdir)
    if not paths:
        raise SnapshotError(f"{outdir}: no snapshot_NNNN.hdf5 files; pass a run's output directory")
    return [read_snapshot(p) for p in paths]


# ---------------------------------------------------------------------------------------------
# Entry points


def analyze(outdir, *, wall_s: float | None = None) -> Path:
    """Figures and ``report.md`` for the run in ``outdir``; a sweep directory is handed to
    :func:`analyze_sweep`. **Returns:** the report's path."""
    outdir = Path(outdir)
    if (outdir / "sweep.json").is_file():
        return analyze_sweep(outdir)
    snaps = load_snapshots(outdir)
    params = snaps[-1].parameters
    info = _run_info(outdir)
    if wall_s is None:
        wall_s = info.get("wall_s")
    table = _table(snaps)
    if params.get("scene") in CONDUCTION_SCENES:
        figures, lines = _conduction(outdir, snaps, params)
    elif params.get("scene") in INTERFACE_SCENES:
        figures, lines = _interfaces(outdir, snaps, table, params)
    else:
        figures, lines = _spinodal(outdir, snaps, table, params)
    text = _header(outdir, snaps, params, wall_s, info) + lines + _figure_lines(outdir, figures)
    path = outdir / REPORT_NAME
    path.write_text("\n".join(text) + "\n")
    return path


def analyze_sweep(outdir) -> Path:
    """Member reports plus ξ_l(t), ξ_v(t) of all members (Figs. 9, 11) and a summary table."""
    outdir = Path(outdir)
    try:
        info = json.loads((outdir / "sweep.json").read_text())
        members = list(info["members"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise SnapshotError(f"{outdir}/sweep.json: unreadable sweep description ({err})") from None
    rows, xi_l, xi_v, stats = [], {}, {}, []
    for member in members:
        where = outdir / member
        if not list_snapshots(where):
            continue
        analyze(where)
        snaps = load_snapshots(where)
        table = _table(snaps)
        T0 = float(snaps[-1].parameters["T0"])
        t = table["time"]
        sel = _both_phases(table) & (t > 0)
        if np.count_nonzero(sel) >= 2:
            xi_l[T0], xi_v[T0] = (t[sel], table["xi_l"][sel]), (t[sel], table["xi_v"][sel])
        rows.append(_sweep_row(member, T0, table, snaps[-1].parameters))
        stats.append(_member_stats(table, snaps[-1].parameters))
    figures = []
    if xi_l:
        figures.append(analysis.plot_length_family(xi_l, outdir / "xi_l_family.png"))
        figures.append(
            analysis.plot_length_family(xi_v, outdir / "xi_v_family.png", ylabel=r"$\xi_v$")
        )
    text = [
        f"# jaxsph quench sweep: {len(rows)} of {len(members)} members with output",
        "",
        "| member | T0 | t | median rho_liq | binodal rho_liq | median rho_vap | binodal rho_vap "
        "| t_D | t_xi |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        *_ensemble_lines(stats),
    ]
    path = outdir / REPORT_NAME
    path.write_text("\n".join(text + _figure_lines(outdir, figures)) + "\n")
    return path


# ---------------------------------------------------------------------------------------------
# Report sections


def _run_info(outdir: Path) -> dict[str, Any]:
    try:
        return json.loads((outdir / "run.json").read_text())
    except (OSError, ValueError):
        return {}


def _fmt(x, digits=4) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{float(x):.{digits}g}"


def _header(outdir, snaps, params, wall_s, info) -> list[str]:
    last = snaps[-1]
    steps = None
    if series_path(outdir).is_file():
        steps = int(read_series(series_path(outdir))["step"][-1])
    scene = params.get("scene", "?")
    return [
        f"# jaxsph run report: {scene} ({last.dim}D, N = {last.n})",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| wall time | {_fmt(wall_s, 4)} s |",
        f"| status | {info.get('status', 'unknown')} |",
        f"| particles | {last.n} |",
        f"| final time | {_fmt(last.time, 6)} |",
        f"| steps | {steps if steps is not None else 'n/a'} |",
        f"| outputs | {len(snaps)} |",
        f"| T0, thermostat | {params.get('T0')}, {params.get('thermostat')} |",
        f"| rho0, n_ngb, kappa, alpha | {params.get('rho0')}, {params.get('n_ngb')}, "
        f"{params.get('kappa')}, {params.get('alpha')} |",
        f"| dtype, dt_max | {params.get('dtype')}, {params.get('dt_max')} |",
    ]


def _binodal(T0, params):
    a, b, k_B = (float(params.get(k, d)) for k, d in (("a", 2.0), ("b", 0.5), ("k_B", 1.0)))
    T_c = analysis.critical_point(a, b, k_B)[0]
    if not 0.0 < T0 < T_c:
        return math.nan, math.nan
    rho_v, rho_l, _ = analysis.binodal(T0, a, b, k_B)
    return rho_v, rho_l


def _both_phases(table) -> np.ndarray:
    return (table["n_liq"] > 0) & (table["n_vap"] > 0)


def _markers(table, b=0.5) -> dict[str, float]:
    """t_D and t_xi of :func:`jaxsph.analysis.demixing_markers` (the finite ones)."""
    t_D, t_xi = analysis.demixing_markers(
        table["time"],
        table["rho_max"],
        table["xi_v"],
        table["n_liq"],
        table["n_vap"],
        analysis.rho_threshold(b),
    )
    return {k: v for k, v in (("t_D", t_D), ("t_xi", t_xi)) if math.isfinite(v)}


def _late_fits(table, start: float):
    """Power-law fits of ξ_l, ξ_v from ``start`` to the end (None where too few points)."""
    t = table["time"]
    fits = []
    for key in ("xi_l", "xi_v"):
        ok = _both_phases(table) & (t >= start) & (t > 0)
        try:
            fits.append(analysis.fit_power_law(t[ok], table[key][ok]))
        except ValueError:
            fits.append(None)
    return fits


def _density_slices(outdir, snaps, params) -> list[Path]:
    """Density slices at up to four times spread logarithmically over the run."""
    times = np.array([s.time for s in snaps])
    picks = {len(snaps) - 1}
    positive = np.flatnonzero(times > 0)
    if positive.size:
        for t in np.geomspace(times[positive[0]], times[-1], 4)[:-1]:
            picks.add(int(positive[np.argmin(np.abs(np.log(times[positive] / t)))]))
    top = 0.8 / float(params.get("b", 0.5))
    out = []
    for i in sorted(picks):
        s = snaps[i]
        out.append(
            analysis.plot_density_slice(
                s.pos,
                s.rho,
                outdir / f"density_{i:04d}.png",
                box=s.box,
                rho_range=(0.0, top),
                title=f"t = {s.time:.3g}",
            )
        )
    return out


def _spinodal(outdir: Path, snaps, table, params):
    """Figures and report lines of a spinodal / nucleation run."""
    T0 = float(params.get("T0", math.nan))
    rho_v, rho_l = _binodal(T0, params)
    figures = _density_slices(outdir, snaps, params)
    both = _both_phases(table)
    if np.count_nonzero(both) >= 2:
        figures.append(
            analysis.plot_phase_paths(
                table["T_liq"][both],
                table["rho_med_liq"][both],
                table["T_vap"][both],
                table["rho_med_vap"][both],
                outdir / "phase_paths.png",
                a=float(params.get("a", 2.0)),
                b=float(params.get("b", 0.5)),
                k_B=float(params.get("k_B", 1.0)),
            )
        )
    markers = _markers(table, float(params.get("b", 0.5)))
    fit_l, fit_v = _late_fits(table, markers.get("t_xi", 0.0))
    t = table["time"]
    if np.count_nonzero(both & (t > 0)) >= 2:
        sel = both & (t > 0)
        figures.append(
            analysis.plot_lengths(
                t[sel],
                table["xi_l"][sel],
                table["xi_v"][sel],
                outdir / "lengths.png",
                fits_l=[f for f in (fit_l,) if f is not None],
                fits_v=[f for f in (fit_v,) if f is not None],
                markers=markers,
            )
        )
    if np.count_nonzero(t > 0) >= 2:
        figures.append(
            analysis.plot_kinetic_energy(t[t > 0], table["E_kin"][t > 0], outdir / "e_kin.png")
        )
    last = {k: v[-1] for k, v in table.items()}
    lines = [
        f"| median rho liquid (binodal at T0 = {T0:g}) | {_fmt(last['rho_med_liq'])} "
        f"({_fmt(rho_l)}) |",
        f"| median rho vapour (binodal) | {_fmt(last['rho_med_vap'])} ({_fmt(rho_v)}) |",
        f"| mean T all / liquid / vapour | {_fmt(last['T_mean'])} / {_fmt(last['T_liq'])} / "
        f"{_fmt(last['T_vap'])} |",
        f"| liquid fraction of particles | {_fmt(last['n_liq'] / len(snaps[-1].rho))} |",
        f"| xi_l, xi_v at the end | {_fmt(last['xi_l'])}, {_fmt(last['xi_v'])} |",
        f"| t_D (rho_max reaches rho_c), t_xi (min xi_v) | {_fmt(markers.get('t_D'))}, "
        f"{_fmt(markers.get('t_xi'))} |",
        f"| growth exponent alpha_l, alpha_v after t_xi | {_fit_text(fit_l)}, {_fit_text(fit_v)} |",
    ]
    return figures, lines


def _interfaces(outdir: Path, snaps, table, params):
    """Figures and report lines of a run whose phases start apart (slab, droplets, colliding
    slabs): the scene's own measurements over time, with the binodal at T0 beside them."""
    scene = str(params.get("scene"))
    T0 = float(params.get("T0", math.nan))
    rho_v, rho_l = _binodal(T0, params)
    figures = _density_slices(outdir, snaps, params)
    t = table["time"]
    if np.count_nonzero(t > 0) >= 2:
        figures.append(
            analysis.plot_kinetic_energy(t[t > 0], table["E_kin"][t > 0], outdir / "e_kin.png")
        )
    b = float(params.get("b", 0.5))
    lines = [
        f"| binodal rho vapour, liquid at T0 = {T0:g} | {_fmt(rho_v)}, {_fmt(rho_l)} |",
        f"| 1/b (no density reaches it) | {_fmt(1.0 / b)} |",
    ]
    if not series_path(outdir).is_file():
        return figures, lines
    series = read_series(series_path(outdir))
    columns = [(c, label) for c, label in INTERFACE_SCENES[scene] if c in series]
    times = np.asarray(series["time"])
    rows = sorted({int(i) for i in np.linspace(0, len(times) - 1, min(TABLE_ROWS, len(times)))})
    lines += [
        "",
        f"{scene} measurements over time (series.csv has every output):",
        "",
        "| t | " + " | ".join(label for _, label in columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for i in rows:
        values = " | ".join(_fmt(series[c][i]) for c, _ in columns)
        lines.append(f"| {_fmt(times[i], 6)} | {values} |")
    return figures, lines


def _fit_text(fit) -> str:
    return "n/a" if fit is None else f"{fit.exponent:.3f} ± {fit.exponent_stderr:.3f}"


def _conduction(outdir: Path, snaps, params):
    """Binned T(x) against the analytic two-interface solution (docs/equations.md §8)."""
    T_l, T_r = float(params.get("T_left", 0.8)), float(params.get("T_right", 1.0))
    rho0, k_B = float(params.get("rho0", 1.5)), float(params.get("k_B", 1.0))
    chi = float(params.get("kappa", 0.01)) / (rho0 * k_B)
    picks = sorted({int(i) for i in np.linspace(0, len(snaps) - 1, min(5, len(snaps)))})
    sel = [snaps[i] for i in picks]
    box = snaps[-1].box
    kw = {"T_l": T_l, "T_r": T_r, "chi": chi, "box": box}
    times, xs, Ts = [s.time for s in sel], [s.pos[:, 0] for s in sel], [s.T for s in sel]
    figures = [analysis.plot_conduction_profiles(times, xs, Ts, outdir / "conduction.png", **kw)]
    if params.get("scene") == "conduction-dynamic":

        def exact(x, t):
            return analysis.conduction_profile(x / box, t, T_l, T_r, chi / box**2)

        us, rhos = [s.u for s in sel], [s.rho for s in sel]
        figures.append(
            analysis.plot_profiles(times, xs, Ts, us, rhos, outdir / "profiles.png", T_exact=exact)
        )
    lines = []
    for s in (snaps[0], snaps[-1]):
        centres, mean, _ = analysis.binned_profile(s.pos[:, 0], s.T, 50, box)
        exact = analysis.conduction_profile(centres / box, s.time, T_l, T_r, chi / box**2)
        dev = mean - exact
        lines.append(
            f"| T(x) - analytic at t = {s.time:.4g}: mean, rms, max | {_fmt(np.nanmean(dev))}, "
            f"{_fmt(np.sqrt(np.nanmean(dev**2)))}, {_fmt(np.nanmax(np.abs(dev)))} |"
        )
    lines.append(f"| mean T at the end | {_fmt(np.mean(snaps[-1].T), 6)} |")
    return figures, lines


def _sweep_row(member: str, T0: float, table, params: Mapping[str, Any]) -> str:
    rho_v, rho_l = _binodal(T0, params)
    m = _markers(table, float(params.get("b", 0.5)))
    return (
        f"| {member} | {T0:g} | {_fmt(table['time'][-1])} | {_fmt(table['rho_med_liq'][-1])} | "
        f"{_fmt(rho_l)} | {_fmt(table['rho_med_vap'][-1])} | {_fmt(rho_v)} | "
        f"{_fmt(m.get('t_D'))} | {_fmt(m.get('t_xi'))} |"
    )


def _member_stats(table, params: Mapping[str, Any]) -> dict[str, float]:
    """t_D and the late growth exponent of ξ_l (after t_xi) of one sweep member."""
    m = _markers(table, float(params.get("b", 0.5)))
    fit_l, _ = _late_fits(table, m.get("t_xi", math.inf))
    return {"t_D": m.get("t_D", math.nan), "alpha_l": math.nan if fit_l is None else fit_l.exponent}


def _ensemble_lines(stats: list[dict[str, float]]) -> list[str]:
    """Mean and spread over the members (meaningful for a seed sweep: one T0, many glasses)."""
    if len(stats) < 2:
        return []
    lines = ["", "| over the members | n | mean | std | min | max |", "|---|---|---|---|---|---|"]
    for key, label in (("t_D", "t_D"), ("alpha_l", "growth exponent alpha_l after t_xi")):
        v = np.array([s[key] for s in stats], float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            lines.append(f"| {label} | 0 | n/a | n/a | n/a | n/a |")
            continue
        std = float(np.std(v, ddof=1)) if v.size > 1 else math.nan
        lines.append(
            f"| {label} | {v.size} | {_fmt(v.mean())} | {_fmt(std)} | {_fmt(v.min())} | "
            f"{_fmt(v.max())} |"
        )
    return lines


def _figure_lines(outdir: Path, figures) -> list[str]:
    if not figures:
        return []
    return ["", "Figures:", "", *(f"- ![{Path(f).stem}]({Path(f).name})" for f in figures)]


__all__ = ["analyze", "analyze_sweep", "diagnostics", "load_snapshots"]
