"""Late-time phase densities at T0 = 0.8 (thermostat) against resolution (issue #4).

    python benchmarks/phase_density_convergence.py --n 2000 4000 8000 --t-end 10 --out DIR

The study in the issue #4 note: ``--n 2000 --t-end 40``, ``--n 4000 --t-end 10``,
``--n 8000 --t-end 10`` and ``--n 2000 --n-ngb 48 --t-end 20`` into one DIR.

Runs the small scale's spinodal set-up (2D, rho0 = 0.5, N_ngb = 30, adaptive dt) at each N and
prints the late median liquid and vapour densities beside the binodal (1.457, 0.0717), the liquid
mass fraction beside the lever rule, the vapour density that volume conservation forces at that
split, and the EOS pressures of both phases beside P_sat. Each run is saved to
DIR/N<n>_ngb<k>_t<t>.npz; ``--table-only`` prints the table of every run saved in DIR.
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

    base = rp.SCALES["small"].spinodal
    for n in args.n:
        path = args.out / f"N{n}_ngb{args.n_ngb:g}_t{args.t_end:g}.npz"
        if args.table_only or path.exists():
            continue
        plan = dataclasses.replace(base, dim=args.dim, n=n, n_ngb=args.n_ngb, t_end=args.t_end)
        log(f"N = {n}: {args.dim}D, N_ngb = {args.n_ngb}, T0 = {args.T0}, t_end = {args.t_end}")
        res = rp.run_spinodal(plan, args.T0, True, args.t_end, args.dtype, log)
        res.update(n_ngb=args.n_ngb, dim=args.dim, rho0=plan.rho0)
        res["meta"] = dataclasses.asdict(
            rp.Experiment(f"N{n}", "spinodal", True, n=n, T0=args.T0, t_end=args.t_end)
        )
        rp.save_result(path, res)
        log(f"N = {n}: {res['wall']:.0f} s, {int(res['step'][-1])} steps, error {res['error']!r}")

    print(
        "| N | N_ngb | t_last | median ρ_liq | median ρ_vap | liquid fraction (lever) |"
        " ρ_vap from split | P_liq / P_vap (P_sat) | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for path in sorted(args.out.glob("N*_ngb*_t*.npz")):
        res = rp.load_result(path)
        a = rp.analyse_spinodal(res)
        if "split_rho_vap" not in a:
            continue
        print(
            f"| {int(res['meta']['n'])} | {float(res['n_ngb']):g} | {a['t_last']:.1f} | "
            f"{a['late_rho_med_liq']:.4f} | {a['late_rho_med_vap']:.4f} | "
            f"{a['liquid_fraction_end']:.3f} ({a['lever_liquid_fraction']:.3f}) | "
            f"{a['split_rho_vap']:.4f} | {a['late_P_liq']:.4f} / {a['late_P_vap']:.4f} "
            f"({a['P_sat']:.4f}) | {float(res['wall']):.0f} |"
        )
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
