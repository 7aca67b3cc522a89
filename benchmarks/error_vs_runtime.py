"""Error against run time: the conduction test and the T0 = 0.8 spinodal over N, Δt and dtype.

    python benchmarks/error_vs_runtime.py [--out DIR] [--quick] [--only conduction|spinodal]

Conduction (docs/equations.md §8, static, κ = 0.01, to t = 1): 2D N = 1024 ... 16384 (N_ngb 40)
and 3D N = 2000, 8000 (N_ngb 60) at Δt_max = 1e-3, 1e-2 and 1 (the Eq. 13 criteria alone
decide; 1e-4, the paper's, at N = 1024 and 4096), float64 and float32. Error: mean
|T - T_exact| over 50 bins. Spinodal (2D, T0 = 0.8, N_ngb 30, float64, to t = 1.5, seeds 0-2
batched): t_D, ξ_l(t = 1.2) and the late phase densities against the finest run (N = 2000), as
ensemble means with their standard errors.

Writes ``error_vs_runtime.json``, ``error_vs_runtime.md`` and ``pareto.png`` into DIR; prints
the tables, the Pareto fronts and the measured orders. Nothing is asserted (a report).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jaxsph.studies import accuracy  # noqa: E402

CONDUCTION_DTS = (1e-4, 1e-3, 1e-2, 1.0)


def conduction_grid(quick: bool) -> list[dict]:
    if quick:
        return [
            dict(dim=2, n=n, n_ngb=40, dt_max=dt, dtype="float64")
            for n in (400, 1024)
            for dt in (2e-4, 1e-3, 1.0)
        ]
    grid = []
    for n in (1024, 4096, 16384):  # the paper's 1e-4 (the dt reference) only below 16384
        dts = (1e-4, 1e-3, 1e-2, 1.0) if n < 16384 else (1e-3, 1e-2, 1.0)
        grid += [dict(dim=2, n=n, n_ngb=40, dt_max=dt, dtype="float64") for dt in dts]
    grid += [dict(dim=2, n=4096, n_ngb=40, dt_max=dt, dtype="float32") for dt in (1e-3, 1.0)]
    for n in (2000, 8000):
        grid += [dict(dim=3, n=n, n_ngb=60, dt_max=dt, dtype="float64") for dt in (1e-3, 1.0)]
    return grid


def spinodal_grid(quick: bool) -> list[dict]:
    """The last row is the reference (the largest N at the smaller Δt_max)."""
    if quick:
        return [dict(n=300, dt_max=2e-3), dict(n=600, dt_max=2e-3)]
    return [
        dict(n=700, dt_max=2e-3),
        dict(n=700, dt_max=5e-4),
        dict(n=1000, dt_max=2e-3),
        dict(n=2000, dt_max=1e-3),
    ]


def _conduction_orders(rows) -> dict:
    """Order in N (finest Δt, against the analytic solution) and in Δt (against the finest
    Δt at the same N: the temporal part of the error), per dimension, float64."""
    out = {}
    for dim in (2, 3):
        r64 = [r for r in rows if r["dim"] == dim and r["dtype"] == "float64"]
        if not r64:
            continue
        # the finest dt_max that every N has (1e-3: its dt part is < 1e-3 of the error)
        per_n = [{r["dt_max"] for r in r64 if r["n"] == n} for n in {r["n"] for r in r64}]
        finest_dt = min(set.intersection(*per_n))
        finest = [r for r in r64 if r["dt_max"] == finest_dt]
        spacing = [r["n"] ** (-1.0 / dim) for r in finest]
        out[f"{dim}D order in particle spacing N^(-1/d)"] = accuracy.convergence_order(
            spacing, [r["error_mae"] for r in finest]
        )
        for n in sorted({r["n"] for r in r64}):
            at_n = sorted((r for r in r64 if r["n"] == n), key=lambda r: r["dt_max"])
            if len(at_n) < 3:
                continue
            ref = np.asarray(at_n[0]["profile"])
            steps = [r["t_end"] / r["steps"] for r in at_n[1:]]  # the mean Δt actually taken
            diffs = [float(np.mean(np.abs(np.asarray(r["profile"]) - ref))) for r in at_n[1:]]
            ref_dt = at_n[0]["t_end"] / at_n[0]["steps"]
            if len(set(steps)) < 2 or 5.0 * ref_dt > min(steps):
                continue  # no reference 5x finer, or the criteria set one Δt for all rows
            out[f"{dim}D N={n} order in mean dt"] = accuracy.convergence_order(steps, diffs)
            out[f"{dim}D N={n} dt part of the error (largest dt)"] = diffs[-1]
    return out


def _spinodal_errors(rows) -> None:
    """Add, per row, |mean - reference mean| of each observable (reference: the last row)."""
    ref = rows[-1]
    for r in rows:
        for key in ("t_D", "xi_l", "rho_liq", "rho_vap"):
            r[f"{key}_err"] = abs(r[key][0] - ref[key][0])


def _md(cond, spin, orders, fronts) -> str:
    lines = ["## Conduction (static, t = 1)", ""]
    lines += [
        "| dim | N | N_ngb | dt_max | dtype | steps | wall s | run s | compile s | MAE | max |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in cond:
        lines.append(
            f"| {r['dim']} | {r['n']} | {r['n_ngb']:g} | {r['dt_max']:g} | {r['dtype']} | "
            f"{r['steps']} | {r['wall_s']:.1f} | {r['run_s']:.2f} | {r['compile_s']:.1f} | "
            f"{r['error_mae']:.2e} | {r['error_max']:.2e} |"
        )
    lines += ["", "Measured orders:", ""]
    lines += [f"- {k}: {v:.3g}" for k, v in orders.items()]
    for name, idx in fronts.items():
        rows = cond if name.startswith("conduction") else spin
        lines += ["", f"Pareto front ({name}, wall time against error):", ""]
        for i in idx:
            r = rows[i]
            err = r["error_mae"] if name.startswith("conduction") else r["t_D_err"]
            lines.append(
                f"- dim {r['dim']}, N {r['n']}, dt_max {r['dt_max']:g}, {r['dtype']}: "
                f"{r['wall_s']:.1f} s, error {err:.3g}"
            )
    if spin:
        lines += ["", "## Spinodal T0 = 0.8 (2D, seeds batched; mean ± standard error)", ""]
        lines += [
            "| N | dt_max | dtype | steps | wall s | t_D | xi_l(1) | rho_liq | rho_vap "
            "| t_D err | rho_vap err |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in spin:
            pm = {
                k: f"{r[k][0]:.4g} ± {r[k][1]:.2g}" for k in ("t_D", "xi_l", "rho_liq", "rho_vap")
            }
            lines.append(
                f"| {r['n']} | {r['dt_max']:g} | {r['dtype']} | {r['steps']} | {r['wall_s']:.0f} "
                f"| {pm['t_D']} | {pm['xi_l']} | {pm['rho_liq']} | {pm['rho_vap']} | "
                f"{r['t_D_err']:.3g} | {r['rho_vap_err']:.3g} |"
            )
    return "\n".join(lines) + "\n"


def _figure(cond, spin, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 2, 1)
    for dim in (2, 3):
        for dtype, mark in (("float64", "o"), ("float32", "s")):
            rs = [r for r in cond if r["dim"] == dim and r["dtype"] == dtype]
            if rs:
                ax.loglog(
                    [r["wall_s"] for r in rs],
                    [r["error_mae"] for r in rs],
                    mark,
                    label=f"{dim}D {dtype}",
                )
    idx = accuracy.pareto_front([r["wall_s"] for r in cond], [r["error_mae"] for r in cond])
    ax.loglog([cond[i]["wall_s"] for i in idx], [cond[i]["error_mae"] for i in idx], "k-")
    ax.set(xlabel="wall time [s]", ylabel="mean |T - T_exact|", title="conduction, t = 1")
    ax.legend(fontsize=8)
    if spin:
        ax = fig.add_subplot(1, 2, 2)
        for r in spin[:-1]:
            ax.loglog(r["wall_s"], max(r["t_D_err"], 1e-4), "o")
            ax.annotate(
                f"N={r['n']} dt={r['dt_max']:g} {r['dtype'][-2:]}",
                (r["wall_s"], r["t_D_err"]),
                fontsize=7,
            )
        ax.set(xlabel="wall time [s]", ylabel="|t_D - t_D(ref)|", title="spinodal T0 = 0.8")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="a small grid (minutes)")
    ap.add_argument("--only", choices=["conduction", "spinodal"], default=None)
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="accuracy_"))
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    cond, spin = [], []
    if args.only in (None, "conduction"):
        for c in conduction_grid(args.quick):
            r = accuracy.conduction_case(**c)
            cond.append(r)
            print(f"conduction {c}: {r['wall_s']:.1f} s, MAE {r['error_mae']:.3e}", flush=True)
    if args.only in (None, "spinodal"):
        for c in spinodal_grid(args.quick):
            r = accuracy.spinodal_case(n_ngb=30, t_end=1.5, t_xi=1.2, **c)
            spin.append(r)
            print(f"spinodal {c}: {r['wall_s']:.0f} s, t_D {r['t_D']}", flush=True)
        _spinodal_errors(spin)
    orders = _conduction_orders(cond) if cond else {}
    fronts = {}
    for dim in (2, 3):
        sel = [i for i, r in enumerate(cond) if r["dim"] == dim]
        if sel:
            f = accuracy.pareto_front(
                [cond[i]["wall_s"] for i in sel], [cond[i]["error_mae"] for i in sel]
            )
            fronts[f"conduction {dim}D"] = [sel[i] for i in f]
    if spin:
        f = accuracy.pareto_front(
            [r["wall_s"] for r in spin[:-1]], [r["t_D_err"] for r in spin[:-1]]
        )
        fronts["spinodal t_D"] = list(f)
    total = time.perf_counter() - start
    data = {"conduction": cond, "spinodal": spin, "orders": orders, "fronts": fronts}
    data["total_s"] = total
    (out / "error_vs_runtime.json").write_text(json.dumps(data, indent=1, default=float))
    text = _md(cond, spin, orders, fronts) + f"\nTotal {total:.0f} s.\n"
    (out / "error_vs_runtime.md").write_text(text)
    _figure(cond, spin, out / "pareto.png")
    print(text)
    print(f"wrote {out}")
    return 0 if math.isfinite(total) else 1


if __name__ == "__main__":
    main()
