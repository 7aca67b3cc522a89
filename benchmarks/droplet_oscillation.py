"""The n = 2 oscillation of a 2D droplet against Rayleigh–Lamb (docs/droplets.md).

    python benchmarks/droplet_oscillation.py --radius 0.12 --t-end 3.2 --out runs/osc/a1.json
    python benchmarks/droplet_oscillation.py --report runs/osc/a1.json [runs/osc/a05.json ...]

A ``droplet`` at T0 = 0.8, cohesion_range 1.5, at the particle mass of the surface-tension
runs (m = 1.235e-4: N follows from R, ``surface_tension._mass_ref``), stretched into its n = 2
shape by ``--eps`` (x -> x (1 + ε), y -> y / (1 + ε)), or, with ``--kick`` A (and
``--eps 0``), relaxed round for ``--t-relax`` and then set moving in the n = 2 flow
v = A (x, -y) of its liquid about its centre (the time restarts at 0). At every output
(``--out-every``) the mode amplitude (I_xx - I_yy) / (I_xx + I_yy) of the liquid
(:func:`jaxsph.analysis.surface.mode_amplitude`) and the equimolar radius and bulk pressures
(:func:`jaxsph.analysis.surface.laplace_pressure`). ``--report`` fits a(t) = A e^{-γt}
cos(ωt + φ) + c over the window ``--t-fit`` (t_1, t_2)
(:func:`jaxsph.analysis.surface.oscillation_fit`) and compares ω with the inviscid 2D
ω² = 6 σ / ((ρ_l + ρ_v) R³) at the mean equimolar R, for the
Laplace-fit σ (0.00750) and the mechanical σ of the thick slab (0.00792).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

#: σ at T0 = 0.8, λ = 1.5, m = 1.235e-4 (docs/droplets.md): Laplace fit, mechanical (thick slab)
SIGMAS = {"laplace": 0.00750, "mechanical": 0.00792}


def run(args):
    import jax

    jax.config.update("jax_enable_x64", True)
    from surface_tension import droplet_start, record_run

    import jaxsph
    from jaxsph.analysis.surface import laplace_pressure, mode_amplitude

    R = args.radius
    keys = {"cohesion_range": args.lam, "alpha": args.alpha, "mode_amplitude": args.eps}
    setup, m, rho_l, rho_v = droplet_start(
        "droplet", R, args.n_ref, t_end=args.t_end, out_every=args.out_every,
        dtype=args.dtype, **keys,
    )  # fmt: skip
    cfg = setup.config
    sim, carry = jaxsph.setup(cfg, setup.pos, setup.mass, T=setup.T)
    if args.kick:  # relax the (round) drop, then start the mode by its flow v = A (x, -y)
        from jaxsph.analysis.surface import droplet_centre

        sim, carry = jaxsph.advance(sim, carry, args.t_relax)
        s = carry.state
        pos, rho = np.asarray(s.pos), np.asarray(s.rho)
        dx = np.mod(pos - droplet_centre(pos, rho, cfg.box) + 0.5 * cfg.box, cfg.box)
        dx -= 0.5 * cfg.box
        vel = np.where((rho > 2.0 / 3.0)[:, None], args.kick * dx * np.array([1.0, -1.0]), 0.0)
        sim, carry = jaxsph.setup(cfg, pos, np.asarray(s.mass), vel=vel, u=np.asarray(s.u))

    def measure(s):
        pos, rho = np.asarray(s.pos), np.asarray(s.rho)
        lap = laplace_pressure(
            s.pos, s.rho, s.T, s.h, s.mass, cfg.box, rho_coh=s.rho_coh, a=cfg.a, b=cfg.b
        )
        row = {
            "a2": mode_amplitude(pos, rho, np.asarray(s.mass), cfg.box),
            "T_mean": float(np.mean(np.asarray(s.T))),
        }
        row.update({k: lap[k] for k in ("R", "delta_P", "rho_in", "rho_out")})
        return row

    meta = {"radius": R, "eps": args.eps, "kick": args.kick}
    meta.update({"t_relax": args.t_relax if args.kick else 0.0, "alpha": args.alpha})
    meta.update({"lam": args.lam, "dtype": args.dtype, "n": int(len(setup.pos)), "mass": m})
    meta.update({"rho_l": rho_l, "rho_v": rho_v})
    record_run(sim, carry, args.t_end, args.out_every, measure, args.out, meta)


def report(paths, t_fit=(0.0, math.inf)):
    from jaxsph.analysis.surface import oscillation_fit, rayleigh_lamb_omega

    lines = [
        "| α | R (start) | N | ε | R (equimolar) | ω measured | γ | A | "
        + " | ".join(f"ω RL (σ {k} {v})" for k, v in SIGMAS.items())
        + " | "
        + " | ".join(f"ω / ω_RL ({k})" for k in SIGMAS)
        + " |",
        "|" + "---|" * (7 + 2 * len(SIGMAS)),
    ]
    out = []
    for p in paths:
        c = json.loads(Path(p).read_text())
        rows = [r for r in c["rows"] if t_fit[0] - 1e-9 <= r["t"] <= t_fit[1] + 1e-9]
        t = np.array([r["t"] for r in rows])
        a = np.array([r["a2"] for r in rows])
        w, g, A, phi, off = oscillation_fit(t, a)
        R = float(np.mean([r["R"] for r in rows]))
        rl = {k: rayleigh_lamb_omega(s, R, c["rho_l"], c["rho_v"]) for k, s in SIGMAS.items()}
        lines.append(
            f"| {c['alpha']:g} | {c['radius']:g} | {c['n']} | {c['eps']:g} | {R:.4f} | "
            f"{w:.3f} | {g:.3f} | {A:.4f} | "
            + " | ".join(f"{v:.3f}" for v in rl.values())
            + " | "
            + " | ".join(f"{w / v:.3f}" for v in rl.values())
            + " |"
        )
        resid = a - (A * np.exp(-g * t) * np.cos(w * t + phi) + off)
        out.append(
            {
                "path": str(p),
                "omega": w,
                "gamma": g,
                "A": A,
                "offset": off,
                "R": R,
                "omega_rl": rl,
                "t_span": [float(t[0]), float(t[-1])],
                "rms_resid": float(np.sqrt(np.mean(resid**2))),
                "wall_s": c["rows"][-1]["wall_s"],
            }  # fmt: skip
        )
    print("\n".join(lines))
    print(json.dumps(out, indent=1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=0.12)
    ap.add_argument("--eps", type=float, default=0.08, help="n = 2 stretch of the start")
    ap.add_argument(
        "--kick",
        type=float,
        default=0.0,
        help="instead of a stretch: relax a round drop for --t-relax, then give its liquid "
        "the n = 2 flow v = A (x, -y) about its centre (da/dt = 2A at the start)",
    )
    ap.add_argument("--t-relax", type=float, default=0.5)
    ap.add_argument("--alpha", type=float, default=1.0)
    ap.add_argument("--lam", type=float, default=1.5, help="cohesion_range")
    ap.add_argument("--n-ref", type=int, default=2000, help="sets the mass, as surface_tension")
    ap.add_argument("--t-end", type=float, default=3.2)
    ap.add_argument("--out-every", type=float, default=0.02)
    ap.add_argument("--dtype", default="float64")
    ap.add_argument("--out", default="runs/osc/droplet_oscillation.json")
    ap.add_argument("--report", nargs="+", metavar="JSON")
    ap.add_argument(
        "--t-fit", type=float, nargs=2, default=(0.0, math.inf), help="fit window (t_1, t_2)"
    )
    args = ap.parse_args(argv)
    if args.report:
        report(args.report, args.t_fit)
    else:
        run(args)


if __name__ == "__main__":
    main()
