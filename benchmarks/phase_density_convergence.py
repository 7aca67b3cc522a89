"""Late-time phase densities at T0 = 0.8 (thermostat) against resolution.

    python benchmarks/phase_density_convergence.py --n 2000 4000 8000 --t-end 10 --out DIR

The study behind docs/coexistence.md: ``--n 2000 --t-end 40``, ``--n 4000 --t-end 10``,
``--n 8000 --t-end 10`` and ``--n 2000 --n-ngb 48 --t-end 20`` into one DIR.

Runs the small scale's spinodal set-up (2D, rho0 = 0.5, N_ngb = 30, adaptive dt) at each N as
a ``jaxsph run`` into DIR/N<n>_ngb<k>_t<t>/ and prints the late median liquid and vapour
densities beside the binodal (1.457, 0.0717), the liquid mass fraction beside the lever rule,
the vapour density that volume conservation forces at that split, and the EOS pressures of both
phases beside P_sat. ``--table-only`` prints the table of every run in DIR.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 4000, 8000])
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--n-ngb", type=float, default=30.0)
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--T0", type=float, default=0.8)
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--table-only", action="store_true")
    args = ap.parse_args(argv)

    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from jaxsph import reproduction as rp

    args.out.mkdir(parents=True, exist_ok=True)

    def log(msg):
        print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)

    small = rp.SCALES["small"]
    plan = dataclasses.replace(small.spinodal, dim=args.dim, n_ngb=args.n_ngb)
    for n in args.n:
        name = f"N{n}_ngb{args.n_ngb:g}_t{args.t_end:g}"
        if args.table_only or (args.out / name / "run.json").exists():
            continue
        scale = dataclasses.replace(
            small, dtype=args.dtype, spinodal=dataclasses.replace(plan, n=n, t_end=args.t_end)
        )
        exp = rp.Experiment(name, "spinodal", True, T0=args.T0, t_end=args.t_end)
        log(f"N = {n}: {args.dim}D, N_ngb = {args.n_ngb}, T0 = {args.T0}, t_end = {args.t_end}")
        rec = rp.run_experiment(scale, exp, args.out, log=log)
        log(f"N = {n}: {rec.wall:.0f} s, {rec.status} {rec.message}")

    print(
        "| N | N_ngb | t_last | median ρ_liq | median ρ_vap | liquid fraction (lever) |"
        " ρ_vap from split | P_liq / P_vap (P_sat) | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name, rec in rp.load_results(args.out).items():
        if not name.startswith("N") or not len(rec.series.get("time", ())):
            continue
        a = rp.analyse_spinodal(rec)
        if "split_rho_vap" not in a:
            continue
        print(
            f"| {int(rec.params['n'])} | {float(rec.params['n_ngb']):g} | {a['t_last']:.1f} | "
            f"{a['late_rho_med_liq']:.4f} | {a['late_rho_med_vap']:.4f} | "
            f"{a['liquid_fraction_end']:.3f} ({a['lever_liquid_fraction']:.3f}) | "
            f"{a['split_rho_vap']:.4f} | {a['late_P_liq']:.4f} / {a['late_P_vap']:.4f} "
            f"({a['P_sat']:.4f}) | {rec.wall:.0f} |"
        )
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
