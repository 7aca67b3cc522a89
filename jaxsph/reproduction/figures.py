"""The report's PNG figures, drawn from the run directories and their analyses.

Per run: T(x) profiles (conduction, Fig. 1), ξ(t) with fits and markers, the phase paths over
the binodal and density slices (spinodal); across runs: conduction error against N, E_kin(t)
(Fig. 5), mean temperatures, the ξ families (Figs. 9, 11) and t_D, t_ξ, t_x against ε (Fig. 10).
A figure that fails is listed as FAILED instead of sinking the report.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jaxsph import analysis as F
from jaxsph.io import read_snapshot
from jaxsph.reproduction.paper import ENERGY_BALANCE_T_NT, PAPER_FIG10, PAPER_T_D_08, epsilon


def _save(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=fig.dpi)
    return path


def _figure(nrows=1, ncols=1, figsize=(6.0, 4.0)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=100)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=True)


def _conduction_profiles(rec, path):
    paths = rec.snapshots()
    picks = sorted({int(i) for i in np.linspace(0, len(paths) - 1, min(4, len(paths)))})
    snaps = [read_snapshot(paths[i]) for i in picks]
    p = rec.params
    chi = float(p.get("kappa", 0.01)) / (float(p.get("rho0", 1.5)) * float(p.get("k_B", 1.0)))
    return F.plot_conduction_profiles(
        [s.time for s in snaps],
        [s.pos[:, 0] for s in snaps],
        [s.T for s in snaps],
        path,
        T_l=float(p.get("T_left", 0.8)),
        T_r=float(p.get("T_right", 1.0)),
        chi=chi,
        box=snaps[-1].box,
    )


def _conduction_error(conduction, path):
    fig, (ax1, ax2) = _figure(1, 2, (10.0, 4.0))
    for th, mk in ((False, "o-"), (True, "s--")):
        rr = sorted((r for r in conduction if r["thermostat"] == th), key=lambda r: r["n"])
        lab = "thermostat" if th else "no thermostat"
        ax1.plot([r["n"] for r in rr], [r["mae"] for r in rr], mk, label=lab)
        ax2.plot([r["n"] for r in rr], [r["offset"] for r in rr], mk, label=lab)
    for ax in (ax1, ax2):
        ax.set_xscale("log")
        ax.set_xlabel("N")
    ax1.set_yscale("log")
    ax2.axhline(0, color="0.5", lw=0.8)
    ax1.set_ylabel("mean |T - T_exact| (50 bins)")
    ax2.set_ylabel("mean (T - T_exact)")
    ax1.legend(fontsize="small")
    fig.tight_layout()
    return _save(fig, path)


def _temperatures(sd, path):
    fig, ax = _figure()
    for n, s in sd.items():
        ax.plot(s["time"][1:], s["T_mean"][1:], "-", lw=1, label=f"{n} mean")
        if n == "sd_T0.80_nt":
            ax.plot(s["time"][1:], s["T_liq"][1:], ":", lw=1, label=f"{n} liquid")
            ax.plot(s["time"][1:], s["T_vap"][1:], "--", lw=1, label=f"{n} vapour")
    ax.axhline(ENERGY_BALANCE_T_NT, color="0.5", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("t")
    ax.set_ylabel("T")
    ax.legend(fontsize="x-small")
    return _save(fig, path)


def _markers_vs_eps(analyses, sweep, path):
    fig, ax = _figure()
    wt = sorted((a for a in analyses.values() if a["thermostat"]), key=lambda a: a["T0"])
    e = [epsilon(a["T0"]) for a in wt]
    for key, mk in (("t_D", "o"), ("t_xi", "s"), ("t_x", "^")):
        line = ax.plot(e, [a[key] for a in wt], mk, label=key)[0]
        f = sweep.get(f"fit_{key}")
        if f:
            used = [x for x, a in zip(e, wt, strict=True) if np.isfinite(a[key])]
            ee = np.geomspace(min(used), max(used), 20)
            label = f"{key} ∝ ε^{f.exponent:.2f}"
            ax.plot(ee, f(ee), "-", color=line.get_color(), lw=0.8, label=label)
    ee = np.geomspace(epsilon(1.05), epsilon(0.6), 20)
    paper = PAPER_T_D_08 * (ee / epsilon(0.8)) ** PAPER_FIG10["t_D"][0]
    ax.plot(ee, paper, "k:", lw=0.8, label="paper t_D fit")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\epsilon = 1 - T_0/T_c$")
    ax.set_ylabel("t")
    ax.legend(fontsize="x-small")
    return _save(fig, path)


def _spinodal_figures(attempt, name, a, rec, fig_dir, snapshot_times):
    s = rec.series
    fits = {}
    for ph in ("l", "v"):
        fits[ph] = [f["fit"] for f in a["paper_interval_fits"] if f["phase"] == ph and f["fit"]]
        fits[ph] = fits[ph] or ([a[f"fit_{ph}"]] if a[f"fit_{ph}"] else [])
    marks = {k: a[k] for k in ("t_D", "t_xi", "t_x") if np.isfinite(a[k])}
    attempt(
        f"ξ(t), {name}",
        lambda: F.plot_lengths(
            s["time"][1:],
            s["xi_l"][1:],
            s["xi_v"][1:],
            fig_dir / f"{name}_lengths.png",
            fits_l=fits["l"],
            fits_v=fits["v"],
            markers=marks,
        ),
    )
    attempt(
        f"phase paths, {name}",
        lambda: F.plot_phase_paths(
            s["T_liq"],
            s["rho_med_liq"],
            s["T_vap"],
            s["rho_med_vap"],
            fig_dir / f"{name}_phases.png",
        ),
    )
    for ts in sorted({*(t for t in snapshot_times if t < a["t_last"]), a["t_last"]}):
        snap = rec.snapshot_near(ts)
        attempt(
            f"density at t = {snap.time:g}, {name}",
            lambda snap=snap: F.plot_density_slice(
                snap.pos,
                snap.rho,
                fig_dir / f"{name}_rho_t{snap.time:.2f}.png",
                box=snap.box,
                rho_range=(0.0, 1.7),
                title=f"{name}, t = {snap.time:.2f}",
            ),
        )


def draw_figures(
    records, analyses, conduction, sweep, fig_dir, snapshot_times: Sequence[float] = ()
) -> dict[str, Path]:
    """All PNGs under ``fig_dir``; returns {label: path} (a failed one: ``FAILED: ...``)."""
    fig_dir = Path(fig_dir)
    out: dict[str, Path] = {}

    def attempt(label, fn):
        try:
            out[label] = fn()
        except Exception as err:  # a figure must not sink the report
            out[label] = Path(f"FAILED: {type(err).__name__}: {err}")

    for name, rec in sorted(records.items()):
        if rec.exp.kind == "conduction" and rec.snapshots():
            attempt(
                f"T(x) profiles, {name}",
                lambda rec=rec, name=name: _conduction_profiles(rec, fig_dir / f"{name}.png"),
            )
    if conduction:
        attempt(
            "conduction error vs N",
            lambda: _conduction_error(conduction, fig_dir / "conduction_error.png"),
        )
    for name, a in sorted(analyses.items()):
        if np.isfinite(a["t_D"]):
            _spinodal_figures(attempt, name, a, records[name], fig_dir, snapshot_times)
    sd = {n: records[n].series for n in analyses}
    if sd:
        attempt(
            "E_kin(t), all runs",
            lambda: F.plot_kinetic_energy(
                [s["time"][1:] for s in sd.values()],
                [s["E_kin"][1:] for s in sd.values()],
                fig_dir / "kinetic_energy.png",
                labels=list(sd),
            ),
        )
        attempt("mean temperatures", lambda: _temperatures(sd, fig_dir / "temperatures.png"))
        wt = {a["T0"]: sd[n] for n, a in analyses.items() if a["thermostat"] and a["t_D"] > 0}
        for key, label in (("xi_l", r"$\xi_l$"), ("xi_v", r"$\xi_v$")):
            if wt:
                attempt(
                    f"{label} family (shifted by E_T)",
                    lambda key=key, label=label: F.plot_length_family(
                        {T: (s["time"][1:], s[key][1:]) for T, s in wt.items()},
                        fig_dir / f"{key}_family.png",
                        ylabel=label,
                    ),
                )
    if sweep is not None and sweep["T0"]:
        attempt(
            "t_D, t_ξ, t_x vs ε",
            lambda: _markers_vs_eps(analyses, sweep, fig_dir / "markers_vs_eps.png"),
        )
    return out


__all__ = ["draw_figures"]
