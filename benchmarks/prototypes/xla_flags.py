"""Lever: XLA CPU flags and threads. The pair passes (+ optionally a chunk of
steps) in fresh processes under different XLA_FLAGS / CPU sets, rounds interleaved.

    python benchmarks/prototypes/xla_flags.py [--n-side 27] [--rounds 2] [--step]
        [--sets base fast_math ...]

XLA_FLAGS are read once per process, so every setting is its own child process; the children
run one after another, in rounds (A B C ... A B C ...), and the table gives the best of the
rounds and the ratio to ``base`` (> 1: faster). Each child also reports its CPU time / wall
time over the timed calls (about 1: XLA ran the passes on one thread). Flags checked against
the strings of jaxlib 0.10.2 (an unknown flag aborts the child; it is then reported failed).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

SETS = {
    "base": ("", None),
    "fast_math": ("--xla_cpu_enable_fast_math=true", None),
    "no_eigen_threads": ("--xla_cpu_multi_thread_eigen=false", None),
    "one_core": ("", "0"),  # taskset: what two cores give at all
    "vector_512": ("--xla_cpu_prefer_vector_width=512", None),
    "legacy_runtime": ("--xla_cpu_use_thunk_runtime=false", None),
    "no_new_fusion_emitters": ("--xla_cpu_disable_new_fusion_emitters=true", None),
    "concurrency_scheduler": ("--xla_cpu_enable_concurrency_optimized_scheduler=true", None),
}


def child(args):
    import common
    import jax
    import jax.numpy as jnp
    import step_throughput as st

    from jaxsph import forces
    from jaxsph.density import _evaluate

    cfg, sim, carry, params, _ = st.build(args.n_side, 3, jnp.float32, 64.0, 3)
    s, pairs = carry.state, carry.nbrs.pairs

    @jax.jit
    def passes(s, pairs):
        rho, _, _ = _evaluate(s.h, s.pos, s.mass, params.n_ngb, pairs, cfg.box, cfg)
        return forces.all_rates(
            pairs, s.pos, s.vel, s.mass, s.h, rho, s.f, s.T, s.P, s.c, cfg.box, params,
            use_viscosity=True, use_conduction=True,
        )  # fmt: skip

    c0, w0 = time.process_time(), time.perf_counter()
    best, _ = common.bench(passes, s, pairs, repeat=args.repeat)
    cpu_ratio = (time.process_time() - c0) / (time.perf_counter() - w0)
    out = {"passes_ms": 1e3 * best, "cpu_per_wall": cpu_ratio}
    if args.step:
        compiled = st.compile_chunk(sim, carry, params, args.steps)[0]
        warm, _ = st.run_chunk(compiled, carry, params)
        walls = [st.run_chunk(compiled, warm, params)[1] for _ in range(2)]
        out["step_ms"] = 1e3 * min(walls) / args.steps
    print(json.dumps(out))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-side", type=int, default=27)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--step", action="store_true", help="also time a chunk of --steps steps")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--sets", nargs="+", default=list(SETS), choices=list(SETS))
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args)
        return
    res = {k: [] for k in args.sets}
    for _ in range(args.rounds):
        for k in args.sets:
            flags, cpus = SETS[k]
            env = dict(os.environ, XLA_FLAGS=flags)
            cmd = [
                sys.executable,
                os.path.abspath(__file__),
                "--child",
                f"--n-side={args.n_side}",
                f"--repeat={args.repeat}",
                f"--steps={args.steps}",
            ]
            if args.step:
                cmd.append("--step")
            if cpus is not None:
                cmd = ["taskset", "-c", cpus, *cmd]
            p = subprocess.run(cmd, env=env, capture_output=True, text=True)  # fmt: skip
            line = [x for x in p.stdout.splitlines() if x.startswith("{")]
            if p.returncode or not line:
                err = (p.stderr.strip().splitlines() or ["?"])[-1]
                res[k].append({"error": err[:100]})
            else:
                res[k].append(json.loads(line[-1]))
    print(f"N = {args.n_side**3}, float32, 3 row blocks; best of {args.rounds} rounds")
    print("| setting | XLA_FLAGS / CPUs | passes ms | base/this | cpu/wall | step ms | base/this |")
    print("|---|---|---|---|---|---|---|")

    def best(k, key):
        v = [r[key] for r in res[k] if key in r]
        return min(v) if v else None

    b0 = best("base", "passes_ms") if "base" in res else None
    s0 = best("base", "step_ms") if "base" in res else None
    for k in args.sets:
        flags, cpus = SETS[k]
        what = flags or "-"
        if cpus is not None:
            what += f" (taskset -c {cpus})"
        errs = [r["error"] for r in res[k] if "error" in r]
        pm, sm = best(k, "passes_ms"), best(k, "step_ms")
        if pm is None:
            print(f"| {k} | {what} | failed: {errs[0] if errs else '?'} | | | | |")
            continue
        cw = max(r["cpu_per_wall"] for r in res[k] if "cpu_per_wall" in r)
        ratio = f"{b0 / pm:.2f}" if b0 else ""
        srat = f"{s0 / sm:.2f}" if (s0 and sm) else ""
        smt = f"{sm:.2f}" if sm else ""
        print(f"| {k} | {what} | {pm:.2f} | {ratio} | {cw:.2f} | {smt} | {srat} |")


if __name__ == "__main__":
    main()
