"""t_D with the paper's initial glass noise, beside the paper's 0.31 (docs/equations.md §9, §10).

    python benchmarks/paper_noise_td.py [--seeds 0 1 2 3] [--n 2000] [--baseline]
        [--sweep] [--sweep-n 1000] [--sweep-t-max 6] [--json OUT.json]

Spinodal decomposition starts from the glass's density noise, so t_D (the first time any
particle has rho_i > rho_c, :func:`jaxsph.analysis.demixing_markers`) depends on it. The glass
relaxes to sigma_rho/rho ~ 1.7e-4 (2D, N = 2000, n_ngb = 30), the paper's has ~1.1e-3; the
``spinodal`` scene's ``glass_noise`` key stops the relaxation at a target
(:func:`jaxsph.scenes.glass.glass`), by default the paper's level.

- Ensemble (2D, N = 2000, n_ngb = 30, T0 = 0.8, thermostat, float32): one run per seed at
  ``--noise`` (default the paper's 1.1e-3) and, with ``--baseline``, at ``glass_noise = 0`` (the
  fully relaxed glass every run used before; the README's 0.531 +- 0.011 is float64 with
  outputs every 0.05). Each run stops one output after rho_max passes rho_c; outputs every
  ``--dt-out`` (0.01), t_D interpolated between them.
- ``--sweep``: one seed at each of the paper's ten T0 (scenes.spinodal.PAPER_T0S) at
  ``--sweep-n`` particles, each to t_D or ``--sweep-t-max``, against the paper's Fig. 10 law
  t_D = 0.31 (eps / eps(0.8))^-2.28 (:func:`jaxsph.reproduction.paper.paper_t_D`), with a power
  law fitted to ours (T0 = 1.1 excluded, as in Fig. 10).

Prints markdown tables; ``--json`` writes every run's numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np


def demixing_time(n, n_ngb, T0, seed, noise, dt_out, t_max, dtype):
    """One spinodal run (2D) until rho_max exceeds rho_c: dict of t_D, start noise, wall time."""
    import jax

    from jaxsph import advance, analysis, build_scene, setup

    started = time.perf_counter()
    s = build_scene("spinodal", dim=2, n=n, n_ngb=n_ngb, T0=T0, seed=seed, glass_noise=noise)
    sim, carry = setup(s.config, s.pos, s.mass, T=s.T, dtype=dtype)
    rho = np.asarray(jax.device_get(carry.state.rho), np.float64)
    start_noise = float(np.std(rho) / np.mean(rho))
    rho_c = analysis.rho_threshold(s.config.b)
    times, rho_max = [0.0], [float(rho.max())]
    k = 0
    while times[-1] < t_max - 1e-12:
        k += 1
        sim, carry = advance(sim, carry, min(k * dt_out, t_max))
        times.append(float(carry.state.time))
        rho_max.append(float(np.max(jax.device_get(carry.state.rho))))
        if rho_max[-1] > rho_c:
            break
    nan = np.full(len(times), np.nan)
    zero = np.zeros(len(times))
    t_D, _ = analysis.demixing_markers(times, rho_max, nan, zero, zero, rho_c)
    return {
        "T0": T0,
        "seed": seed,
        "glass_noise": noise,
        "start_noise": start_noise,
        "t_D": t_D,
        "t_reached": times[-1],
        "steps": int(carry.state.step),
        "wall_s": time.perf_counter() - started,
    }


def _stats(values):
    v = np.asarray([x for x in values if math.isfinite(x)])
    if v.size == 0:
        return math.nan, math.nan, math.nan, math.nan
    return (
        float(v.mean()),
        float(v.std(ddof=1)) if v.size > 1 else 0.0,
        float(v.min()),
        float(v.max()),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--n-ngb", type=float, default=30.0)
    ap.add_argument("--T0", type=float, default=0.8)
    ap.add_argument("--noise", type=float, default=None, help="default: the paper's 1.1e-3")
    ap.add_argument("--baseline", action="store_true", help="also glass_noise = 0")
    ap.add_argument("--dt-out", type=float, default=0.01)
    ap.add_argument("--t-max", type=float, default=2.0)
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    ap.add_argument("--no-ensemble", action="store_true")
    ap.add_argument("--sweep", action="store_true")
    ap.add_argument("--sweep-n", type=int, default=1000)
    ap.add_argument("--sweep-t-max", type=float, default=6.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from jaxsph import analysis
    from jaxsph.reproduction.paper import PAPER_T_D_08, epsilon, paper_t_D
    from jaxsph.scenes.spinodal import PAPER_GLASS_NOISE, PAPER_T0S

    dtype = jnp.float32 if args.dtype == "float32" else jnp.float64
    noise = PAPER_GLASS_NOISE if args.noise is None else args.noise
    out = {"ensemble": [], "sweep": []}
    if not args.no_ensemble:
        levels = [noise] + ([0.0] if args.baseline else [])
        for level in levels:
            for seed in args.seeds:
                r = demixing_time(
                    args.n, args.n_ngb, args.T0, seed, level, args.dt_out, args.t_max, dtype
                )
                print(f"noise {level:g} seed {seed}: t_D = {r['t_D']:.4f}", file=sys.stderr)
                out["ensemble"].append(r)
        print(
            f"## t_D at T0 = {args.T0}: 2D, N = {args.n}, n_ngb = {args.n_ngb:g}, thermostat, "
            f"{args.dtype}, outputs every {args.dt_out}\n"
        )
        print("| glass_noise | seeds | start sigma_rho/rho | t_D mean ± sd | min–max | paper |")
        print("|---|---|---|---|---|---|")
        for level in levels:
            rs = [r for r in out["ensemble"] if r["glass_noise"] == level]
            m, sd, lo, hi = _stats([r["t_D"] for r in rs])
            s_mean = float(np.mean([r["start_noise"] for r in rs]))
            print(
                f"| {level:g} | {len(rs)} | {s_mean:.3g} | {m:.3f} ± {sd:.3f} | {lo:.3f}–{hi:.3f} "
                f"| {PAPER_T_D_08} |"
            )
        print()
    if args.sweep:
        for T0 in PAPER_T0S:
            r = demixing_time(
                args.sweep_n, args.n_ngb, T0, 0, noise, args.dt_out, args.sweep_t_max, dtype
            )
            r["paper_fit"] = paper_t_D(T0)
            print(f"sweep T0 {T0}: t_D = {r['t_D']:.4f}", file=sys.stderr)
            out["sweep"].append(r)
        print(
            f"## t_D against the quench depth: 2D, N = {args.sweep_n}, n_ngb = {args.n_ngb:g}, "
            f"glass_noise = {noise:g}, seed 0, {args.dtype}\n"
        )
        print("| T0 | eps | t_D | paper Fig. 10 fit | ratio | wall s |")
        print("|---|---|---|---|---|---|")
        for r in out["sweep"]:
            print(
                f"| {r['T0']} | {float(epsilon(r['T0'])):.4f} | {r['t_D']:.4f} "
                f"| {r['paper_fit']:.4f} | {r['t_D'] / r['paper_fit']:.2f} | {r['wall_s']:.0f} |"
            )
        pts = [
            (float(epsilon(r["T0"])), r["t_D"])
            for r in out["sweep"]
            if r["T0"] < 1.1 - 1e-9 and math.isfinite(r["t_D"])
        ]
        if len(pts) >= 3:
            e, t = np.array(pts).T
            fit = analysis.fit_power_law(e, t)
            out["fit"] = {"exponent": fit.exponent, "stderr": fit.exponent_stderr}
            print(
                f"\nfit t_D ∝ eps^alpha over {len(pts)} T0 (1.1 excluded): alpha = "
                f"{fit.exponent:.2f} ± {fit.exponent_stderr:.2f} (paper: -2.28 ± 0.08)"
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
