"""Liquid slab in its vapour from two starts: does a flat interface exchange mass?

    python benchmarks/slab_coexistence.py --out runs/slab [--dim 2] [--n 3000] [--t-end 5]
        [--T0 0.8] [--starts maxwell frozen] [--set cohesion_range=2 ...] [--figure]

Each start is a ``slab`` scene run (docs/equations.md §13) into OUT/<start>/ (an ordinary run
directory: restart it, ``jaxsph analyze`` it):

- ``maxwell``: the binodal densities at T0 (1.457342 / 0.071696 at T0 = 0.8, docs/equations.md §6);
- ``frozen``: the state the 2D spinodal runs freeze in (``--frozen``, default 1.4615 / 0.116).

The 2D defaults are the issue's (N = 3000, n_ngb = 30, thermostat, kappa = 0.01); with
``--dim 3`` they are N = 6000, n_ngb = 60. ``--set key=value`` passes any Config field or scene
key to every run (e.g. ``--set cohesion_range=2``). From every snapshot the bulk phases away
from the interfaces (:func:`jaxsph.scenes.slab.series_row`, i.e.
:func:`jaxsph.analysis.phases.bulk_phases`) are measured, with the number of particles whose
phase label (rho_i > rho_c) differs from their label at t = 0. Prints a markdown table per start
(selected times and the equilibrium, the mean and spread over the last quarter of the run) and
fits rho_vap(t) = rho_inf + A exp(-t / tau) (:func:`relaxation`), and
writes OUT/slab_coexistence.json (every output) and, with ``--figure``, OUT/slab_coexistence.png.
``--table-only`` re-analyses the run directories already in OUT.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

QUANTITIES = ("rho", "T", "P", "mu")


def _pair(text: str) -> tuple[float, float]:
    rho_l, rho_v = (float(v) for v in text.split(","))
    return rho_l, rho_v


def _sets(items) -> dict[str, str]:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"invalid --set {item!r}: allowed key=value")
        out[key.strip()] = value.strip()
    return out


def run_start(name, params, outdir: Path) -> float:
    """Run one start (unless its directory already holds a finished run); the wall time."""
    from jaxsph import run_scene

    info = outdir / "run.json"
    if info.is_file() and json.loads(info.read_text()).get("status") == "finished":
        return float(json.loads(info.read_text()).get("wall_s", math.nan))
    started = time.perf_counter()
    run_scene("slab", params, outdir)
    return time.perf_counter() - started


def measure(outdir: Path) -> dict[str, list]:
    """Bulk phases and label changes at every snapshot of the run in ``outdir``."""
    from jaxsph import list_snapshots, read_snapshot
    from jaxsph.scenes import slab

    rows, labels0 = [], None
    for path in list_snapshots(outdir):
        s = read_snapshot(path)
        b = float(s.parameters.get("b", 0.5))
        order = np.argsort(s.ids)
        liq = (np.asarray(s.rho) > 1.0 / (3.0 * b))[order]
        if labels0 is None:
            labels0 = liq
        row = {"time": float(s.time)}
        row.update(
            slab.series_row(
                s.pos, s.rho, s.T, s.P, s.h, s.mass, s.box, s.parameters, rho_coh=s.rho_coh
            )
        )
        row["n_to_liq"] = int(np.count_nonzero(liq & ~labels0))
        row["n_to_vap"] = int(np.count_nonzero(~liq & labels0))
        rows.append(row)
    return {k: [r[k] for r in rows] for k in rows[0]}


def equilibrium(series: dict[str, list], frac: float = 0.25) -> dict[str, tuple[float, float]]:
    """Mean and standard deviation of every column over the last ``frac`` of the run."""
    t = np.asarray(series["time"])
    late = t >= (1.0 - frac) * t[-1]
    out = {}
    for key, values in series.items():
        v = np.asarray(values, dtype=np.float64)[late]
        v = v[np.isfinite(v)]
        out[key] = (float(np.mean(v)), float(np.std(v))) if v.size else (math.nan, math.nan)
    return out


def relaxation(series: dict[str, list], key: str = "bulk_rho_vap", t_min: float = 0.2) -> dict:
    """Fit rho(t) = rho_inf + A exp(-t / tau) to one bulk column over t >= ``t_min`` (the
    first outputs carry the start's transient); NaNs where the fit fails or nothing moves."""
    from scipy.optimize import curve_fit

    t = np.asarray(series["time"], np.float64)
    y = np.asarray(series[key], np.float64)
    keep = (t >= t_min) & np.isfinite(y)
    t, y = t[keep], y[keep]
    nan = {"rho_inf": math.nan, "amplitude": math.nan, "tau": math.nan}
    if t.size < 5 or np.ptp(y) < 1e-4 * abs(np.mean(y)):
        return nan
    try:
        (c, a, tau), _ = curve_fit(
            lambda x, c, a, tau: c + a * np.exp(-(x - t[0]) / tau),
            t,
            y,
            p0=(y[-1], y[0] - y[-1], 0.5 * (t[-1] - t[0])),
            maxfev=20000,
        )
    except (RuntimeError, ValueError):
        return nan
    return {"rho_inf": float(c), "amplitude": float(a), "tau": float(abs(tau))}


def _f(x, digits=4):
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def table(name, start, series, eq, ref, times) -> list[str]:
    """Markdown rows: the selected times, then the equilibrium (mean ± sd, last quarter)."""
    rho_v, rho_l, P_sat = ref[:3]
    g_ref = ref_mu(ref, series)
    lines = [
        f"### {name}: start rho_liq = {start[0]:.4f}, rho_vap = {start[1]:.4f}",
        "",
        f"binodal {rho_l:.4f} / {rho_v:.4f}, P_sat = {P_sat:.4f}, mu_sat = {g_ref:.4f}",
        "",
        "| t | rho_liq | rho_vap | T_liq | T_vap | P_liq | P_vap | mu_liq | mu_vap "
        "| mu_l - mu_v | x_liq | phi_liq | n bulk l/v | crossed to l/v |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    t = np.asarray(series["time"])
    for want in times:
        k = int(np.argmin(np.abs(t - want)))
        g = {key: series[key][k] for key in series}
        lines.append(
            f"| {t[k]:.2f} | {_f(g['bulk_rho_liq'])} | {_f(g['bulk_rho_vap'])} "
            f"| {_f(g['bulk_T_liq'])} | {_f(g['bulk_T_vap'])} | {_f(g['bulk_P_liq'])} "
            f"| {_f(g['bulk_P_vap'])} | {_f(g['bulk_mu_liq'])} | {_f(g['bulk_mu_vap'])} "
            f"| {_f(g['bulk_mu_liq'] - g['bulk_mu_vap'])} | {_f(g['x_liq'])} "
            f"| {_f(g['phi_liq'])} | {g['bulk_n_liq']}/{g['bulk_n_vap']} "
            f"| {g['n_to_liq']}/{g['n_to_vap']} |"
        )
    pm = {k: f"{_f(m)} ± {_f(s)}" for k, (m, s) in eq.items()}
    t_late = (0.75 * t[-1], t[-1])
    lines.append(
        f"| eq. {t_late[0]:.2f}-{t_late[1]:.2f} | {pm['bulk_rho_liq']} | {pm['bulk_rho_vap']} "
        f"| {pm['bulk_T_liq']} | {pm['bulk_T_vap']} | {pm['bulk_P_liq']} | {pm['bulk_P_vap']} "
        f"| {pm['bulk_mu_liq']} | {pm['bulk_mu_vap']} | "
        f"{_f(eq['bulk_mu_liq'][0] - eq['bulk_mu_vap'][0])} | {pm['x_liq']} | {pm['phi_liq']} "
        f"| | max {max(series['n_to_liq'])}/{max(series['n_to_vap'])} |"
    )
    return lines


def ref_mu(ref, series) -> float:
    """The vdW chemical potential g at the binodal (both phases equal there,
    docs/equations.md §6)."""
    from jaxsph.analysis.thermo import gibbs

    return float(gibbs(ref[0], ref[3])) if len(ref) > 3 else math.nan


def figure(results, ref, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    rho_v, rho_l, P_sat = ref[:3]
    for (name, res), colour in zip(results.items(), ("C0", "C1", "C2", "C3"), strict=False):
        s, t = res["series"], np.asarray(res["series"]["time"])
        for ph, ls in (("liq", "-"), ("vap", "--")):
            axes[0, 0].plot(t, s[f"bulk_rho_{ph}"], ls, color=colour, label=f"{name} {ph}")
            axes[0, 1].plot(t, s[f"bulk_P_{ph}"], ls, color=colour, label=f"{name} {ph}")
        axes[1, 0].plot(t, np.subtract(s["bulk_mu_liq"], s["bulk_mu_vap"]), color=colour)
        axes[1, 1].plot(t, s["x_liq"], color=colour, label=name)
    axes[0, 0].axhline(rho_v, color="k", lw=0.6, ls=":")
    axes[0, 0].set_yscale("log")
    axes[0, 0].axhline(rho_l, color="k", lw=0.6, ls=":")
    axes[0, 1].axhline(P_sat, color="k", lw=0.6, ls=":")
    axes[1, 0].axhline(0.0, color="k", lw=0.6, ls=":")
    for ax, label in zip(
        axes.ravel(),
        ("bulk median ρ", "bulk median P", "μ_liq − μ_vap", "liquid mass fraction"),
        strict=True,
    ):
        ax.set_ylabel(label)
    for ax in axes[1]:
        ax.set_xlabel("t")
    axes[0, 0].legend(fontsize=7)
    axes[1, 1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--dim", type=int, default=2, choices=[2, 3])
    ap.add_argument("--n", type=int, default=None, help="particles (scene default per dim)")
    ap.add_argument("--n-ngb", type=float, default=None)
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--out-every", type=float, default=0.1)
    ap.add_argument("--T0", type=float, default=0.8)
    ap.add_argument("--starts", nargs="+", default=["maxwell", "frozen"])
    ap.add_argument("--frozen", type=_pair, default=(1.4615, 0.116), help="rho_liq,rho_vap")
    ap.add_argument("--set", action="append", dest="sets", metavar="KEY=VALUE")
    ap.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    ap.add_argument("--figure", action="store_true")
    ap.add_argument("--table-only", action="store_true")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxsph import scene_parameters
    from jaxsph.analysis.thermo import binodal

    rho_v, rho_l, P_sat = binodal(args.T0)
    ref = (rho_v, rho_l, P_sat, args.T0)
    sets = _sets(args.sets)
    starts = {"maxwell": (rho_l, rho_v), "frozen": args.frozen}
    results = {}
    for name in args.starts:
        if name not in starts:
            raise SystemExit(f"invalid start {name!r}: allowed {', '.join(starts)}")
        overrides = {"dim": args.dim, "T0": args.T0, "t_end": args.t_end}
        overrides.update(out_every=args.out_every, dtype=args.dtype)
        overrides.update(rho_liq=starts[name][0], rho_vap=starts[name][1])
        if args.n is not None:
            overrides["n"] = args.n
        if args.n_ngb is not None:
            overrides["n_ngb"] = args.n_ngb
        overrides.update(sets)
        params = scene_parameters("slab", **overrides)
        where = args.out / name
        if args.table_only:
            wall = float(json.loads((where / "run.json").read_text()).get("wall_s", math.nan))
        else:
            wall = run_start(name, params, where)
        if not args.table_only:
            print(f"{name}: wall {wall:.0f} s", file=sys.stderr)
        series = measure(where)
        results[name] = {
            "start": starts[name],
            "wall_s": wall,
            "series": series,
            "equilibrium": equilibrium(series),
            "vapour_relaxation": relaxation(series),
            "parameters": {k: v for k, v in params.items() if not isinstance(v, tuple)},
        }
    t_end = min(r["series"]["time"][-1] for r in results.values())
    times = [0.0, 0.1, 0.5, 1.0] + [float(x) for x in np.arange(2.0, t_end + 1e-9, 1.0)]
    times = sorted({t for t in times if t <= t_end + 1e-9} | {t_end})
    cfg_line = ", ".join(f"{k} = {v}" for k, v in sets.items()) or "none"
    p0 = next(iter(results.values()))["parameters"]
    print(
        f"## Slab coexistence: {args.dim}D, N = {p0['n']}, n_ngb = {p0['n_ngb']:g}, "
        f"T0 = {args.T0}, thermostat = {p0['thermostat']}, kappa = {p0['kappa']}, "
        f"{args.dtype}; --set: {cfg_line}\n"
    )
    for name, res in results.items():
        print("\n".join(table(name, res["start"], res["series"], res["equilibrium"], ref, times)))
        fit = res["vapour_relaxation"]
        print(
            f"\nvapour relaxation fit rho_vap = rho_inf + A exp(-t/tau), t >= 0.2: rho_inf = "
            f"{_f(fit['rho_inf'])} ({_f(fit['rho_inf'] / rho_v - 1.0, 3)} from the binodal), "
            f"tau = {_f(fit['tau'], 2)}; wall time {res['wall_s']:.0f} s\n"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    out = {"reference": {"rho_vap": rho_v, "rho_liq": rho_l, "P_sat": P_sat, "T0": args.T0}}
    out.update(sets=sets, runs=results)
    (args.out / "slab_coexistence.json").write_text(json.dumps(out, indent=1) + "\n")
    if args.figure:
        figure(results, ref, args.out / "slab_coexistence.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
