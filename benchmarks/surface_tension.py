"""Surface tension of the SPH van der Waals fluid two ways (docs/droplets.md).

    python benchmarks/surface_tension.py --case slab --out runs/sigma      # mechanical route
    python benchmarks/surface_tension.py --case 0.2 --out runs/sigma       # one droplet radius
    python benchmarks/surface_tension.py --report --out runs/sigma         # tables + fits
    python benchmarks/surface_tension.py --tension-fit runs/sigma_T*       # sigma(T), exponent

Every case runs at the same particle mass (the resolution): m = m_ref, the mass of a 2D
``droplet`` with R = 0.2 and ``--n-ref`` particles (1981 for N = 2000), so each droplet's N
follows from its R and the slab's from its mean density ``--slab-rho0``. Defaults: 2D,
T0 = 0.8, cohesion_range 1.5, thermostat, kappa = 0.01, alpha = 1, n_ngb = 30, float64, runs to
``--t-end`` 2 and averages over the outputs (every 0.05) from ``--t-avg`` 1 on; the error bars
are the standard error over those outputs (correlated outputs: an underestimate, about 2x).

- **droplet R**: the ``droplet`` scene; at each output the bulk pressures inside and outside,
  away from the interface, and the equimolar radius
  (:func:`jaxsph.analysis.surface.laplace_pressure`); ΔP and R averaged.
- **slab**: the ``slab`` scene (a flat liquid slab, two interfaces); at each output the
  box-averaged pressure tensor of the SPH pair forces
  (:func:`jaxsph.analysis.surface.pressure_tensor`) and sigma = (L/2)(Pi_xx - Pi_yy).
- ``--report``: sigma from the Laplace fit ΔP = sigma / R (through the origin, and with an
  offset) against the mechanical sigma; writes OUT/surface_tension.md and .json.
- ``--tension-fit DIR...``: the slab cases of several run directories (one T0 each, see
  ``--slab-fraction`` and ``--mass-T0``): sigma(T) beside the sharp-kink estimate
  (:func:`jaxsph.analysis.surface.kink_tension`) and the fit sigma = A (1 - T/T_c)^mu.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np


def _mass_ref(n_ref, T0, a=2.0, b=0.5, k_B=1.0, R=0.2, dim=2):
    from jaxsph.analysis.thermo import binodal
    from jaxsph.scenes.droplet import droplets

    rho_v, rho_l, _ = binodal(T0, a, b, k_B)
    _, m, _ = droplets(n_ref, dim, [[0.5] * dim], R, rho_l, rho_v)
    return m, rho_l, rho_v


def _n_for(m, rho_mean):
    return int(round(rho_mean / m))


def droplet_start(name, radius, n_ref=2000, drops=1, **keys):
    """The ``name`` scene ("droplet", or "coalescence" with ``drops`` = 2) of 2D discs of
    ``radius`` at the particle mass of the reference droplet (:func:`_mass_ref` at T0 = 0.8,
    so N follows from R), with scene ``keys``: (setup, m, rho_l, rho_v)."""
    from jaxsph import scenes

    m, rho_l, rho_v = _mass_ref(n_ref, 0.8)
    rho_mean = rho_v + (rho_l - rho_v) * drops * math.pi * radius**2
    scene = scenes.get_scene(name)
    params = scenes.resolve(scene, {"radius": radius, "n": _n_for(m, rho_mean), **keys})
    return scene.build(params), m, rho_l, rho_v


def record_run(sim, carry, t_end, out_every, measure, out, meta):
    """Advance to ``t_end``, measuring at t = 0 and every ``out_every``: each row (t, step,
    ``measure(state)``, wall time) is printed and the rows are written with ``meta`` to the
    JSON file ``out``, rewritten at every output so that a cut-short run keeps its rows.
    **Returns:** (sim, carry, rows)."""
    import jaxsph

    rows, started = [], time.perf_counter()

    def record(c):
        s = c.state
        row = {"t": float(s.time), "step": int(s.step), **measure(s)}
        row["wall_s"] = time.perf_counter() - started
        rows.append(row)
        print(json.dumps(row), flush=True)
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({**meta, "rows": rows}, indent=1))

    record(carry)
    for t in np.arange(out_every, t_end + 1e-9, out_every):
        sim, carry = jaxsph.advance(sim, carry, float(t))
        record(carry)
    return sim, carry, rows


def run_case(case, args):
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxsph
    from jaxsph import scenes
    from jaxsph.analysis.surface import laplace_pressure, mechanical_tension, pressure_tensor
    from jaxsph.analysis.thermo import binodal

    # the resolution: the mass of the reference droplet at --mass-T0 (default: T0 itself)
    m = _mass_ref(args.n_ref, args.mass_T0 or args.T0)[0]
    rho_v, rho_l, _ = binodal(args.T0, 2.0, 0.5, 1.0)
    if args.slab_fraction is not None:  # the slab's liquid fills this fraction of the box
        args.slab_rho0 = rho_v + args.slab_fraction * (rho_l - rho_v)
    common = {
        "T0": args.T0,
        "cohesion_range": args.lam,
        "n_ngb": args.n_ngb,
        "t_end": args.t_end,
        "out_every": args.out_every,
        "jitter": args.jitter,
    }
    if case == "slab":
        scene = scenes.get_scene("slab")
        params = scenes.resolve(
            scene, {**common, "rho0": args.slab_rho0, "n": _n_for(m, args.slab_rho0)}
        )
    else:
        R = float(case)
        rho_mean = rho_v + (rho_l - rho_v) * math.pi * R**2
        scene = scenes.get_scene("droplet")
        params = scenes.resolve(scene, {**common, "radius": R, "n": _n_for(m, rho_mean)})
    setup = scene.build(params)
    cfg = setup.config
    sim, carry = jaxsph.setup(cfg, setup.pos, setup.mass, T=setup.T)
    p = cfg.params()
    rows, started = [], time.perf_counter()
    times = np.arange(args.out_every, args.t_end + 1e-9, args.out_every)
    for t in times:
        sim, carry = jaxsph.advance(sim, carry, float(t))
        s = carry.state
        row = {"t": float(s.time), "step": int(s.step)}
        if case == "slab":
            Pi = np.asarray(pressure_tensor(cfg, s, p, sim.fresh_neighbours(s)))
            row.update(Pi_xx=float(Pi[0, 0]), Pi_yy=float(Pi[1, 1]), Pi_xy=float(Pi[0, 1]))
            row["sigma"] = mechanical_tension(Pi, cfg.box, axis=0)
        else:
            out = laplace_pressure(
                s.pos, s.rho, s.T, s.h, s.mass, cfg.box, rho_coh=s.rho_coh, a=cfg.a, b=cfg.b
            )
            row.update({k: out[k] for k in ("R", "P_in", "P_out", "delta_P", "rho_in", "rho_out")})
        rows.append(row)
        print(json.dumps(row), flush=True)
        result = {  # rewritten at every output: a cut-short run keeps what it measured
            "case": case,
            "n": int(len(setup.pos)),
            "mass": m,
            "h_liq": float(np.median(np.asarray(s.h)[np.asarray(s.rho) > 2 / 3])),
            "wall_s": time.perf_counter() - started,
            "params": {k: v for k, v in vars(args).items() if k not in ("case", "report", "out")},
            "rows": rows,
        }
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / f"case_{case}.json").write_text(json.dumps(result, indent=1))
    return result


def _mean_se(x):
    x = np.asarray(x, dtype=np.float64)
    return float(np.mean(x)), float(np.std(x, ddof=1) / math.sqrt(len(x)))


def report(args):
    from jaxsph.analysis.surface import laplace_fit

    out = Path(args.out)
    cases = [json.loads(f.read_text()) for f in sorted(out.glob("case_*.json"))]
    lines, summary = [], {}
    drops = sorted((c for c in cases if c["case"] != "slab"), key=lambda c: float(c["case"]))
    lines += [
        "| R (start) | N | h_liq | R (equimolar) | rho_in | rho_out | P_in | P_out | ΔP | ΔP R |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    Rs, dPs, errs = [], [], []
    for c in drops:
        late = [r for r in c["rows"] if r["t"] >= c["params"]["t_avg"] - 1e-9]
        if len(late) < 2:
            print(f"R = {c['case']}: {len(late)} outputs after t_avg so far, skipped")
            continue
        q = {k: _mean_se([r[k] for r in late]) for k in late[0] if k not in ("t", "step")}
        Rs.append(q["R"][0])
        dPs.append(q["delta_P"][0])
        errs.append(q["delta_P"][1])
        lines.append(
            f"| {float(c['case']):.2f} | {c['n']} | {c['h_liq']:.4f} | {q['R'][0]:.4f} | "
            f"{q['rho_in'][0]:.4f} | {q['rho_out'][0]:.4f} | {q['P_in'][0]:.4f} | "
            f"{q['P_out'][0]:.4f} | {q['delta_P'][0]:.5f} ± {q['delta_P'][1]:.5f} | "
            f"{q['delta_P'][0] * q['R'][0]:.5f} |"
        )
        summary[f"R={c['case']}"] = {k: v for k, v in q.items()} | {"wall_s": c["wall_s"]}
    if len(Rs) >= 2:
        w = 1.0 / np.asarray(errs) ** 2
        fit0 = laplace_fit(Rs, dPs, 2, weights=w)
        fit1 = laplace_fit(Rs, dPs, 2, offset=True, weights=w)
        summary["laplace"] = fit0._asdict()
        summary["laplace_offset"] = fit1._asdict()
        lines += [
            "",
            f"Laplace fit ΔP = σ/R: σ = {fit0.sigma:.5f} ± {fit0.sigma_err:.5f}",
            f"with an offset c: σ = {fit1.sigma:.5f} ± {fit1.sigma_err:.5f}, "
            f"c = {fit1.offset:.5f} ± {fit1.offset_err:.5f}",
        ]
    for c in cases:
        if c["case"] != "slab":
            continue
        late = [r for r in c["rows"] if r["t"] >= c["params"]["t_avg"] - 1e-9]
        sig = _mean_se([r["sigma"] for r in late])
        pxx, pyy = _mean_se([r["Pi_xx"] for r in late]), _mean_se([r["Pi_yy"] for r in late])
        summary["mechanical"] = {"sigma": sig, "Pi_xx": pxx, "Pi_yy": pyy, "n": c["n"]}
        lines += [
            "",
            f"Mechanical (flat slab, N = {c['n']}, h_liq = {c['h_liq']:.4f}): "
            f"Pi_xx = {pxx[0]:.5f}, Pi_yy = {pyy[0]:.5f}, "
            f"σ = (L/2)(Pi_xx - Pi_yy) = {sig[0]:.5f} ± {sig[1]:.5f}",
        ]
        if "laplace" in summary:
            for key in ("laplace", "laplace_offset"):
                rel = summary[key]["sigma"] / sig[0] - 1.0
                lines.append(f"{key}: σ_Laplace / σ_mech - 1 = {rel:+.3f}")
    text = "\n".join(lines)
    print(text)
    (out / "surface_tension.md").write_text(text + "\n")
    (out / "surface_tension.json").write_text(json.dumps(summary, indent=1))


def tension_fit(dirs, a=2.0, b=0.5, k_B=1.0, dim=2):
    """sigma(T) from the slab case of each directory, the kink estimate at its own H, and
    power-law fits in 1 - T/T_c over all points and over the three nearest T_c; at one
    temperature, a power law in h (one λ) or in λ = cohesion_range (several)."""
    from jaxsph.analysis.surface import kink_tension, tension_exponent
    from jaxsph.analysis.thermo import binodal, critical_point

    T_c = critical_point(a, b, k_B)[0]
    rows = []
    for d in dirs:
        c = json.loads((Path(d) / "case_slab.json").read_text())
        p = c["params"]
        late = [r for r in c["rows"] if r["t"] >= p["t_avg"] - 1e-9]
        sig, err = _mean_se([r["sigma"] for r in late])
        rho_v, rho_l, _ = binodal(p["T0"], a, b, k_B)
        H = p["lam"] * c["h_liq"]
        kink = kink_tension(a, rho_l - rho_v, H, dim)
        rows.append((p["T0"], p["lam"], c["n"], c["h_liq"], sig, err, kink))
    rows.sort()
    lines = [
        f"T_c = {T_c:.6f}; sigma = (L/2)(Pi_xx - Pi_yy), mean ± standard error over the outputs",
        "",
        "| T0 | 1 - T0/T_c | λ | N | h_liq | sigma | kink (a/2) Δrho² <|x|>_W λ h_liq "
        "| sigma / kink |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for T, lam, n, h, sig, err, kink in rows:
        lines.append(
            f"| {T:.3f} | {1 - T / T_c:.4f} | {lam:g} | {n} | {h:.4f} | {sig:.5f} ± {err:.5f} | "
            f"{kink:.5f} | {sig / kink:.3f} |"
        )
    T, lam, h, sig, err = (np.array([r[i] for r in rows]) for i in (0, 1, 3, 4, 5))
    w = (sig / np.maximum(err, 1e-3 * sig)) ** 2  # 1 / variance of log sigma
    if len(set(T)) == 1 and len(T) >= 2:  # one temperature: sigma against h or against λ
        x, name = (lam, "λ") if len(set(lam)) > 1 else (h, "h_liq")
        slope = np.polyfit(np.log(x), np.log(sig), 1, w=np.sqrt(w))[0]
        lines.append(f"\nat T0 = {T[0]:g}: sigma ∝ {name}^p, p = {slope:.3f} (weighted log fit)")
        print("\n".join(lines))
        return
    for label, keep in (("all", slice(None)), ("three nearest T_c", slice(-3, None))):
        if len(set(T[keep])) >= 3:
            fit = tension_exponent(T[keep], sig[keep], T_c, weights=w[keep])
            lines.append(
                f"\nfit ({label}): sigma = {fit.amplitude:.4f} (1 - T/T_c)^mu, "
                f"mu = {fit.exponent:.3f} ± {fit.exponent_err:.3f}"
            )
    print("\n".join(lines))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", help="'slab' or a droplet radius R")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--out", default="runs/sigma")
    ap.add_argument("--T0", type=float, default=0.8)
    ap.add_argument("--lam", type=float, default=1.5, help="cohesion_range")
    ap.add_argument("--n-ngb", type=float, default=30.0)
    ap.add_argument("--n-ref", type=int, default=2000)
    ap.add_argument("--slab-rho0", type=float, default=0.3)
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--t-avg", type=float, default=1.0)
    ap.add_argument("--out-every", type=float, default=0.05)
    ap.add_argument(
        "--mass-T0", type=float, default=None, help="T0 whose reference droplet sets the mass"
    )
    ap.add_argument(
        "--slab-fraction", type=float, default=None, help="liquid fraction (sets --slab-rho0)"
    )
    ap.add_argument("--jitter", type=float, default=0.1, help="lattice noise of the start")
    ap.add_argument("--tension-fit", nargs="+", metavar="DIR", help="sigma(T) over run dirs")
    args = ap.parse_args(argv)
    if args.case:
        run_case(args.case, args)
    if args.report:
        report(args)
    if args.tension_fit:
        tension_fit(args.tension_fit)


if __name__ == "__main__":
    main()
