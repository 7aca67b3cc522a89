"""Demixing time and domain growth against the quench time τ_q and the thermostat's τ_T.

    python benchmarks/quench_rate.py [--n 1000] [--seeds 3] [--tau-q 0.001 0.5 1 2]
        [--tau-T 0.05 0.2] [--T-start 1.3] [--T0 0.8] [--t-end 3] [--json OUT.json]

The spinodal scene's 2D glass (one per seed) starts homogeneous at T_s = ``--T-start`` (above
T_c = 32/27) and the thermostat's target falls linearly to T0 over τ_q (``quench_from``,
``quench_time``); the ρ0 = 0.5 fluid enters its spinodal when the target passes
T_sp = 2 a ρ0 (1 − b ρ0)² / k_B = 1.125, at t = τ_q (T_s − T_sp) / (T_s − T0). One ensemble runs
every (τ_q, seed) member in one compiled program (τ_q is a member parameter); each τ_T of
``--tau-T`` (with the shortest τ_q) is an ensemble of its own, since τ_T decides what is
compiled. Per member, at every output (``--every``): max ρ (t_D, the first time it passes
ρ_c = 2/3) and ξ_l (paper Eq. 16). Printed: t_D mean ± standard deviation over the seeds and
ξ_l at a few times after it. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np


def sweep(cfg, starts, tau_q, tau_T, args):
    import jaxsph
    from jaxsph.analysis import characteristic_lengths, demixing_markers

    seeds = len(starts)
    cfg = dataclasses.replace(cfg, quench_from=args.T_start, quench_time=1.0, thermostat_tau=tau_T)
    members = [(q, s) for q in tau_q for s in range(seeds)]
    pos = np.stack([starts[s][0] for _, s in members])
    params = jaxsph.ensemble_params(cfg, len(members), quench_time=[q for q, _ in members])
    ens, carry = jaxsph.setup_ensemble(cfg, pos, starts[0][1], params=params, devices=1)
    times = np.arange(args.every, args.t_end + 1e-9, args.every)
    rho_max, xi_l = [], []
    started = time.perf_counter()
    for t in times:
        ens, carry = jaxsph.advance_ensemble(ens, carry, float(t), params=params)
        s = carry.state
        rho = np.asarray(s.rho)
        rho_max.append(rho.max(axis=1))
        xi_l.append(
            [
                characteristic_lengths(np.asarray(s.pos[b]), rho[b], cfg.box)[0]
                for b in range(len(members))
            ]
        )
    wall = time.perf_counter() - started
    rho_max, xi_l = np.array(rho_max), np.array(xi_l)
    rows = []
    for k, (q, s) in enumerate(members):
        ones = np.ones_like(times)
        t_D, _ = demixing_markers(times, rho_max[:, k], ones, ones, ones)
        rows.append(
            {"tau_q": q, "tau_T": tau_T, "seed": s, "t_D": t_D, "xi_l": xi_l[:, k].tolist()}
        )
    return {"times": times.tolist(), "members": rows, "wall_s": wall}


def summary(result, at):
    times = np.asarray(result["times"])
    lines = []
    keys = sorted({(m["tau_T"] or 0.0, m["tau_q"]) for m in result["members"]})
    for tau_T, q in keys:
        ms = [m for m in result["members"] if (m["tau_T"] or 0.0) == tau_T and m["tau_q"] == q]
        t_D = np.array([m["t_D"] for m in ms])
        xi = np.array([m["xi_l"] for m in ms])
        cols = []
        for t in at:
            k = int(np.argmin(np.abs(times - t)))
            cols.append(f"{np.nanmean(xi[:, k]):.4f} ± {np.nanstd(xi[:, k]):.4f}")
        lines.append(
            f"| {q:g} | {tau_T:g} | {np.nanmean(t_D):.3f} ± {np.nanstd(t_D):.3f} | "
            + " | ".join(cols)
            + " |"
        )
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--n-ngb", type=float, default=30.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--tau-q", type=float, nargs="+", default=[0.001, 0.5, 1.0, 2.0])
    ap.add_argument("--tau-T", type=float, nargs="*", default=[0.05, 0.2])
    ap.add_argument("--T-start", type=float, default=1.3)
    ap.add_argument("--T0", type=float, default=0.8)
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--every", type=float, default=0.05)
    ap.add_argument("--xi-at", type=float, nargs="+", default=[1.0, 2.0, 3.0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxsph

    starts = []
    for seed in range(args.seeds):
        s = jaxsph.build_scene("spinodal", n=args.n, n_ngb=args.n_ngb, T0=args.T0, seed=seed)
        starts.append((np.asarray(s.pos), s.mass))
    cfg = s.config
    results = {"args": vars(args), "runs": []}
    results["runs"].append(sweep(cfg, starts, args.tau_q, None, args))
    for tau_T in args.tau_T:
        results["runs"].append(sweep(cfg, starts, args.tau_q[:1], tau_T, args))
    head = " | ".join(f"ξ_l at t = {t:g}" for t in args.xi_at)
    print(f"| τ_q | τ_T | t_D | {head} |")
    print("|---|---|---|" + "---|" * len(args.xi_at))
    for r in results["runs"]:
        print("\n".join(summary(r, args.xi_at)))
    print("wall s per ensemble:", [round(r["wall_s"]) for r in results["runs"]])
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
