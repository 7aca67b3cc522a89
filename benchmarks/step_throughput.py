"""Full-physics step throughput on a spinodal box: particle-steps and pair interactions per second.

    python benchmarks/step_throughput.py [--n-side 27] [--dim 3] [--n-ngb 64] [--steps 200]
        [--dtype float32] [--blocks 3] [--compact-skin 0.03|none] [--skin 0.1]
        [--multiplier 1.15] [--breakdown] [--json]
    python benchmarks/step_throughput.py --scan [--dims 2 3] [--dtypes float32 float64]
        [--sizes 1000 8000 20000 ...] [--steps 100]

The case: a jittered lattice (27^3 = 19,683 particles in 3D), N_ngb 64, T0 = 0.8
with the thermostat, kappa = 0.01, alpha = 1 (the Config defaults), float32.

One run prints particle-steps/s, pair interactions/s (whole step, and per pass timed alone),
compile time, cell-search rebuilds and re-compactions of the row-block list from the standing
list per 100 steps, neighbour storage per real pair (padded slots of all row blocks / pairs
within the support max(h_i, h_j)) and peak memory (host RSS; the
compiled chunk's XLA buffer sizes; device memory stats where the backend reports them).
``--breakdown`` adds the profile of :mod:`profile_step` (the step's pieces timed alone).
``--scan`` runs one fresh process per (dim, dtype, N) point (clean compile times and peak RSS)
and prints a table. Timings are wall clock after warm-up; nothing here is asserted. The machine
may be shared: compare ratios measured in one command, not absolute numbers across days.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import profile_step
from step_setup import DEFAULT_NGB, build, compile_chunk, pair_statistics, run_chunk


def peak_memory(compiled=None) -> dict:
    """Peak host RSS (MiB, whole process), the compiled chunk's buffer sizes (MiB) and the
    device's peak bytes in use where reported (GPU)."""
    out = {"rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    if compiled is not None:
        try:
            m = compiled.memory_analysis()
            out["xla_temp_mib"] = m.temp_size_in_bytes / 2**20
            out["xla_args_mib"] = m.argument_size_in_bytes / 2**20
        except Exception:  # not every backend reports it
            pass
    stats = jax.devices()[0].memory_stats() or {}
    if "peak_bytes_in_use" in stats:
        out["device_peak_mib"] = stats["peak_bytes_in_use"] / 2**20
    return out


def pass_rates(sim, carry, params, repeat: int = 10) -> dict:
    """Pair interactions/s of the density summation and of the force pass, each timed alone
    (best of ``repeat``; :func:`profile_step.time_pieces` does the full breakdown)."""
    pieces = profile_step.time_pieces(sim, carry, params, repeat=repeat, which=("density", "force"))
    st = pair_statistics(sim, carry)
    n = st["n"]
    return {
        "density_ms": 1e3 * pieces["density"].best,
        "force_ms": 1e3 * pieces["force"].best,
        "density_pairs_s": st["density_pp"] * n / pieces["density"].best,
        "force_pairs_s": st["real_pp"] * n / pieces["force"].best,
    }


def rebuild_cost(sim, carry, step_s: float, repeat: int = 3) -> dict:
    """One full neighbour rebuild (the cell search and the row blocks, what a step does when
    its list is due) timed alone (best of ``repeat``), in ms and in steps of ``step_s``."""
    rebuild = jax.jit(sim.builder.rebuild)
    s = carry.state
    jax.block_until_ready(rebuild(carry.nbrs, s.pos, s.h))
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(rebuild(carry.nbrs, s.pos, s.h))
        best = min(best, time.perf_counter() - t0)
    return {"rebuild_ms": 1e3 * best, "rebuild_steps": best / step_s}


def list_options(args) -> dict:
    """Config changes of the neighbour-list options given on the command line."""
    out = {}
    if args.compact_skin is not None:
        out["compact_skin"] = None if args.compact_skin == "none" else float(args.compact_skin)
    if args.skin is not None:
        out["skin"] = args.skin
    if args.multiplier is not None:
        out["capacity_multiplier"] = args.multiplier
    return out


def measure(args) -> dict:
    """One (dim, dtype, N) point: the numbers of the single-run output."""
    dtype = jnp.float32 if args.dtype == "float32" else jnp.float64
    n_ngb = args.n_ngb or DEFAULT_NGB[args.dim]
    cfg, sim, carry, params, t_setup = build(
        args.n_side, args.dim, dtype, n_ngb, args.blocks, **list_options(args)
    )
    compiled, t_lower, t_compile = compile_chunk(sim, carry, params, args.steps)
    warm, t_first = run_chunk(compiled, carry, params)  # the first steps (list growth, warm-up)
    out, wall = run_chunk(compiled, warm, params)
    steps = int(out.state.step) - int(warm.state.step)
    clean = not (int(out.status.code) or bool(out.nbrs.overflow) or bool(out.nbrs.cutoff_short))
    st = pair_statistics(sim, out)
    n = st["n"]
    step_s = wall / max(steps, 1)
    passes = (1 if cfg.h_linearised else cfg.h_iters + 1) + 1
    r = {
        "dim": args.dim,
        "dtype": args.dtype,
        "n_ngb": n_ngb,
        **st,
        "device": f"{jax.devices()[0].platform} ({jax.devices()[0].device_kind})",
        "setup_s": t_setup,
        "lower_s": t_lower,
        "compile_s": t_compile,
        "first_chunk_s": t_first,
        "steps": steps,
        "t_span": float(out.state.time) - float(warm.state.time),
        "step_ms": 1e3 * step_s,
        "particle_steps_s": n / step_s,
        "pair_evals_s": st["real_pp"] * n * passes / step_s,
        "passes": passes,
        "rebuilds_per_100": 100.0 * (int(out.nbrs.n_rebuilds) - int(warm.nbrs.n_rebuilds)) / steps,
        "compactions_per_100": 100.0
        * (int(out.nbrs.n_compactions) - int(warm.nbrs.n_compactions))
        / steps,
        "compact_skin": cfg.compact_skin,
        "clean": clean,
    }
    r.update(rebuild_cost(sim, out, step_s))
    if not args.no_pass_rates:
        r.update(pass_rates(sim, out, params))
    r.update(peak_memory(compiled))
    if args.breakdown:
        r["breakdown"] = profile_step.breakdown(sim, out, params, repeat=args.repeat)
    return r


def print_single(r: dict) -> None:
    print(f"device            {r['device']}, dtype {r['dtype']}, dim {r['dim']}")
    print(f"particles         {r['n']}, n_ngb {r['n_ngb']:g}, row blocks {r['layout']}")
    print(
        f"pairs/particle    {r['slots_pp']:.1f} slots, {r['listed_pp']:.1f} listed, "
        f"{r['real_pp']:.1f} within max(h_i, h_j), {r['density_pp']:.1f} within h_i"
    )
    print(
        f"storage           {r['slots_per_real']:.2f} slots per real pair "
        f"(listed {r['listed_per_real']:.2f}; target <= 1.5)"
    )
    print(
        f"setup             {r['setup_s']:.2f} s; lower {r['lower_s']:.2f} s, compile "
        f"{r['compile_s']:.2f} s; first chunk {r['first_chunk_s']:.2f} s"
    )
    print(f"step              {r['step_ms']:.2f} ms ({r['steps']} steps, t span {r['t_span']:.3g})")
    print(f"particle-steps/s  {r['particle_steps_s']:,.0f}")
    print(
        f"pair evals/s      {r['pair_evals_s']:,.0f} "
        f"(real pairs x {r['passes']} passes / step time)"
    )
    if "density_ms" in r:
        print(
            f"per pass alone    density {r['density_ms']:.2f} ms = {r['density_pairs_s']:.3g} "
            f"pairs/s; force {r['force_ms']:.2f} ms = {r['force_pairs_s']:.3g} pairs/s "
            "(numba ceiling 6.2e8)"
        )
    print(
        f"rebuilds/100      {r['rebuilds_per_100']:.1f} cell-search rebuilds, "
        f"{r['compactions_per_100']:.1f} re-compactions (compact skin {r['compact_skin']})"
    )
    print(
        f"rebuild           {r['rebuild_ms']:.1f} ms = {r['rebuild_steps']:.1f} steps "
        "(a full cell search and row blocks, timed alone)"
    )
    mem = f"peak host RSS     {r['rss_mib']:.0f} MiB"
    if "xla_temp_mib" in r:
        mem += f"; chunk buffers: temp {r['xla_temp_mib']:.1f} MiB"
        mem += f", args {r['xla_args_mib']:.1f} MiB"
    print(mem)
    if "device_peak_mib" in r:
        print(f"peak device mem   {r['device_peak_mib']:.0f} MiB")
    if not r["clean"]:
        print("warning: the timed chunk did not run cleanly (status or neighbour trouble)")
    if "breakdown" in r:
        profile_step.print_breakdown(r["breakdown"])


def n_side_for(n: int, dim: int) -> int:
    return max(2, round(n ** (1.0 / dim)))


def scan(args) -> list[dict]:
    """One subprocess per (dim, dtype, N); prints the table as the points arrive."""
    head = (
        "| dim | dtype | N | particle-steps/s | density pairs/s | force pairs/s | "
        "step pair evals/s | compile s | rebuilds/100 | re-compactions/100 | slots/real pair | "
        "peak RSS MiB | chunk temp MiB |"
    )
    print(head)
    print("|---" * 13 + "|")
    rows = []
    for dim in args.dims:
        for dtype in args.dtypes:
            for n in args.sizes:
                side = n_side_for(n, dim)
                cmd = [
                    sys.executable,
                    os.path.abspath(__file__),
                    "--json",
                    f"--dim={dim}",
                    f"--dtype={dtype}",
                    f"--n-side={side}",
                    f"--steps={args.steps}",
                    f"--blocks={args.blocks}",
                ]
                if args.n_ngb:
                    cmd.append(f"--n-ngb={args.n_ngb}")
                for flag in ("compact_skin", "skin", "multiplier"):
                    if getattr(args, flag) is not None:
                        cmd.append(f"--{flag.replace('_', '-')}={getattr(args, flag)}")
                t0 = time.perf_counter()
                try:
                    p = subprocess.run(
                        cmd, capture_output=True, text=True, timeout=args.point_timeout
                    )
                except subprocess.TimeoutExpired:
                    print(
                        f"| {dim} | {dtype} | {side**dim} | timed out after "
                        f"{args.point_timeout} s |"
                    )
                    break  # larger N will not fit either
                lines = [x for x in p.stdout.splitlines() if x.startswith("{")]
                if p.returncode or not lines:
                    tail = (p.stderr or p.stdout).strip().splitlines()[-1:] or ["?"]
                    print(f"| {dim} | {dtype} | {side**dim} | failed: {tail[0][:80]} |")
                    continue
                r = json.loads(lines[-1])
                r["wall_s"] = time.perf_counter() - t0
                rows.append(r)
                print(
                    f"| {dim} | {dtype} | {r['n']} | {r['particle_steps_s']:,.0f} | "
                    f"{r.get('density_pairs_s', math.nan):.3g} | "
                    f"{r.get('force_pairs_s', math.nan):.3g} | {r['pair_evals_s']:.3g} | "
                    f"{r['compile_s']:.1f} | {r['rebuilds_per_100']:.1f} | "
                    f"{r['compactions_per_100']:.1f} | "
                    f"{r['slots_per_real']:.2f} | {r['rss_mib']:.0f} | "
                    f"{r.get('xla_temp_mib', math.nan):.0f} |",
                    flush=True,
                )
                if r["wall_s"] > args.point_budget:
                    break  # the next N would take longer than the budget
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-side", type=int, default=27, help="particles per side (27^3 = 19683)")
    ap.add_argument("--dim", type=int, choices=[2, 3], default=3)
    ap.add_argument("--n-ngb", type=float, default=None, help="default: 64 in 3D, 30 in 2D")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    ap.add_argument("--blocks", type=int, default=3, help="Config.neighbour_blocks")
    ap.add_argument(
        "--compact-skin",
        default=None,
        help="Config.compact_skin (a number or none; default: Config's)",
    )
    ap.add_argument("--skin", type=float, default=None, help="Config.skin (cell-search list)")
    ap.add_argument("--multiplier", type=float, default=None, help="Config.capacity_multiplier")
    ap.add_argument("--breakdown", action="store_true", help="add the profile_step breakdown")
    ap.add_argument("--repeat", type=int, default=20, help="repetitions per breakdown piece")
    ap.add_argument("--no-pass-rates", action="store_true", help="skip the per-pass timings")
    ap.add_argument("--json", action="store_true", help="print one JSON line (for --scan)")
    ap.add_argument("--scan", action="store_true", help="table over --dims x --dtypes x --sizes")
    ap.add_argument("--dims", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--dtypes", nargs="+", default=["float32", "float64"])
    ap.add_argument(
        "--sizes", type=int, nargs="+", default=[1000, 4000, 10000, 20000, 50000, 100000]
    )
    ap.add_argument("--point-timeout", type=float, default=300.0, help="s per scan point")
    ap.add_argument(
        "--point-budget", type=float, default=120.0, help="stop growing N past a point this slow"
    )
    args = ap.parse_args(argv)
    if args.scan:
        scan(args)
        return
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    r = measure(args)
    if args.json:
        print(json.dumps({k: v for k, v in r.items() if k != "breakdown"}))
    else:
        print_single(r)


if __name__ == "__main__":
    main()
