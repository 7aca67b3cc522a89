"""Coalescence of two 2D droplets: the neck radius r_n(t) and the temperature at the neck
(docs/droplets.md).

    python benchmarks/coalescence.py --radius 0.12 --t-end 1.5 --out runs/coal/k001.json
    python benchmarks/coalescence.py --radius 0.12 --kappa 0 --t-end 1.5 --out runs/coal/k0.json
    python benchmarks/coalescence.py --report runs/coal/k001.json runs/coal/k0.json

The ``coalescence`` scene (two equal discs of radius R whose liquid lattices' edges are one
spacing apart, along x) at T0 = 0.8, cohesion_range 1.5, at the particle mass of the
surface-tension runs (m = 1.235e-4: N follows from R, ``surface_tension._mass_ref``). At
every output (``--out-every``):

- r_n, :func:`jaxsph.analysis.surface.neck_radius` at the liquid's centre (slice half-width
  two liquid spacings, the default), and r_n1 with a half-width of one spacing;
- the mean temperature of the liquid in the neck (|x - x_c| < 2 spacings), of the liquid far
  from it (|x - x_c| > R), and of the vapour.

``--report`` fits r_n ∝ t^b by least squares in log r_n against log t over
``--fit-window`` (t_1, t_2), against t - ``--t0`` (default 0), gives r_n(0) (the start's
neck: the discs' kernels overlap) and the fit of r_n - r_n(0) ∝ t^b as well, and tabulates
the temperatures at a few times.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np


def run(args):
    import jax

    jax.config.update("jax_enable_x64", True)
    from surface_tension import droplet_start, record_run

    import jaxsph
    from jaxsph.analysis.surface import droplet_centre, neck_radius

    R = args.radius
    keys = {"cohesion_range": args.lam, "kappa": args.kappa, "alpha": args.alpha}
    setup, m, rho_l, _ = droplet_start(
        "coalescence", R, args.n_ref, drops=2, t_end=args.t_end, out_every=args.out_every, **keys
    )
    cfg = setup.config
    sim, carry = jaxsph.setup(cfg, setup.pos, setup.mass, T=setup.T)
    step_l = (m / rho_l) ** 0.5
    rho_t = 2.0 / 3.0

    def measure(s):
        pos, rho = np.asarray(s.pos), np.asarray(s.rho)
        mass, T = np.asarray(s.mass), np.asarray(s.T)
        c = droplet_centre(pos, rho, cfg.box, rho_t)
        dx = np.abs(np.mod(pos[:, 0] - c[0] + 0.5 * cfg.box, cfg.box) - 0.5 * cfg.box)
        liq = rho > rho_t
        neck, far = liq & (dx < 2.0 * step_l), liq & (dx > R)
        return {
            "r_n": neck_radius(pos, rho, mass, cfg.box, x_neck=float(c[0])),
            "r_n1": neck_radius(pos, rho, mass, cfg.box, x_neck=float(c[0]), half_width=step_l),
            "T_neck": float(np.mean(T[neck])) if neck.any() else float("nan"),
            "n_neck": int(neck.sum()),
            "T_far": float(np.mean(T[far])) if far.any() else float("nan"),
            "T_vap": float(np.mean(T[~liq])),
            "T_mean": float(np.mean(T)),
        }

    meta = {"radius": R, "kappa": args.kappa, "alpha": args.alpha, "lam": args.lam}
    meta.update({"n": int(len(setup.pos)), "mass": m, "rho_l": rho_l, "step_l": step_l})
    record_run(sim, carry, args.t_end, args.out_every, measure, args.out, meta)


def power_fit(t, r):
    """(b, prefactor, b's standard error) of r = A t^b by least squares in log-log."""
    x, y = np.log(np.asarray(t)), np.log(np.asarray(r))
    (b, lnA), cov = np.polyfit(x, y, 1, cov=True)
    return float(b), float(math.exp(lnA)), float(math.sqrt(cov[0, 0]))


def report(paths, window, times, t0=0.0):
    for p in paths:
        c = json.loads(Path(p).read_text())
        rows = c["rows"]
        t = np.array([r["t"] for r in rows])
        r_n, r_n1 = np.array([r["r_n"] for r in rows]), np.array([r["r_n1"] for r in rows])
        sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9) & (t > t0)
        print(f"\n{p}: R = {c['radius']}, κ = {c['kappa']}, α = {c['alpha']}, N = {c['n']}")
        print(f"r_n(0) = {r_n[0]:.4f}, r_n1(0) = {r_n1[0]:.4f}, r_n(end) = {r_n[-1]:.4f}")
        for name, r in (("r_n", r_n), ("r_n1", r_n1)):
            b, A, e = power_fit(t[sel] - t0, r[sel])
            b0, A0, e0 = power_fit(t[sel] - t0, np.maximum(r[sel] - r[0], 1e-12))
            print(
                f"{name} over t in [{window[0]}, {window[1]}], against t - {t0:g}: "
                f"b = {b:.3f} ± {e:.3f} "
                f"(A = {A:.4f}); {name} - {name}(0): b = {b0:.3f} ± {e0:.3f} (A = {A0:.4f})"
            )
        print("| t | r_n | r_n / R | T neck | T far liquid | T vapour | T mean |")
        print("|---|---|---|---|---|---|---|")
        for tt in times:
            r = rows[int(np.argmin(np.abs(t - tt)))]
            print(
                f"| {r['t']:.2f} | {r['r_n']:.4f} | {r['r_n'] / c['radius']:.3f} | "
                f"{r['T_neck']:.4f} | {r['T_far']:.4f} | {r['T_vap']:.4f} | {r['T_mean']:.4f} |"
            )
        print(f"wall {rows[-1]['wall_s']:.0f} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=0.12)
    ap.add_argument("--kappa", type=float, default=0.01, help="conduction (0: none)")
    ap.add_argument("--alpha", type=float, default=1.0)
    ap.add_argument("--lam", type=float, default=1.5, help="cohesion_range")
    ap.add_argument("--n-ref", type=int, default=2000, help="sets the mass, as surface_tension")
    ap.add_argument("--t-end", type=float, default=1.5)
    ap.add_argument("--out-every", type=float, default=0.01)
    ap.add_argument("--out", default="runs/coal/coalescence.json")
    ap.add_argument("--report", nargs="+", metavar="JSON")
    ap.add_argument("--fit-window", type=float, nargs=2, default=(0.02, 0.2))
    ap.add_argument("--times", type=float, nargs="+", default=(0.0, 0.05, 0.1, 0.2, 0.5, 1.0))
    ap.add_argument("--t0", type=float, default=0.0, help="time origin of the power law")
    args = ap.parse_args(argv)
    if args.report:
        report(args.report, args.fit_window, args.times, args.t0)
    else:
        run(args)


if __name__ == "__main__":
    main()
