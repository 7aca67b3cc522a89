"""Peak memory per particle against N in a demixed liquid-vapour state, and the guard's estimate.

Each case runs in its own process (peak resident memory is per process): a liquid slab in its
vapour (the ``slab`` scene, float32), set up and advanced ``--steps`` steps. Printed per case:
the resident memory after start-up (JAX and jaxsph imported, one tiny function compiled), the
peak, the peak above the start-up per particle, the memory guard's estimate and its ratio to
the measured peak above start-up, the set-up time, the time per step, and the cost of one cell
search (a rebuild of both lists) in steps.

    python benchmarks/memory_scaling.py --dim 2 --n-ngb 30 --n 10000 100000 1000000
    python benchmarks/memory_scaling.py --dim 3 --n-ngb 64 --n 10000 100000 1000000
    python benchmarks/memory_scaling.py --dim 2 --n 10000 100000 --set compact_skin=null

``--set compact_skin=null``: one-level lists (filled by the search itself, the least memory).
``--scene lattice``: a jittered cubic lattice at rho0 = 0.5, T = 0.8 set up directly (no glass
to relax first), e.g. the paper's 3D configuration:

    python benchmarks/memory_scaling.py --scene lattice --dim 3 --n-ngb 250 --n 103823 \
        --steps 5 --set compact_skin=null --set dt_max=1e-4
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

CASE = r"""
import json, resource, sys, time
import jax, jax.numpy as jnp
import jaxsph
from jaxsph.engine import memory

def rss():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024

args = json.loads(sys.argv[1])
jax.jit(lambda x: x + 1)(jnp.ones(3)).block_until_ready()
base = rss()
t0 = time.perf_counter()
if args["scene"] == "lattice":  # a jittered cubic lattice at rho0 = 0.5, T = 0.8: no glass
    from jaxsph.config import Config
    from jaxsph.scenes.lattice import lattice

    keys = dict(args["keys"])
    dim, n_req = keys.pop("dim"), keys.pop("n")
    keys.pop("dtype", None)
    pos = lattice(round(n_req ** (1.0 / dim)), dim, jitter=0.1, seed=0)
    cfg = Config(dim=dim, T0=0.8, thermostat=True, **keys)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / len(pos), T=0.8, dtype=jnp.float32)
else:
    sim, carry = jaxsph.setup_scene(args["scene"], **args["keys"])
jax.block_until_ready(carry)
t_setup = time.perf_counter() - t0
peak_setup = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
n = sim.n
itemsize = carry.state.pos.dtype.itemsize
steps = args["steps"]
dt = sim.cfg.dt_max
# the host loop as the command line runs it (lists donated, the start not kept; a chunk
# whose lists overflowed is redone); the second advance is timed
t1 = float(carry.state.time) + steps * dt
sim, out = jaxsph.advance(sim, carry, t1, steps_per_chunk=steps, donate=True)
del carry
jax.block_until_ready(out)
step0 = int(out.state.step)
t0 = time.perf_counter()
t2 = float(out.state.time) + steps * dt
sim, out = jaxsph.advance(sim, out, t2, steps_per_chunk=steps, donate=True)
jax.block_until_ready(out)
t_step = (time.perf_counter() - t0) / max(1, int(out.state.step) - step0)
peak_steps = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
counts = {"code": int(out.status.code), "overflow": bool(out.nbrs.overflow),
          "rebuilds": int(out.nbrs.n_rebuilds), "compactions": int(out.nbrs.n_compactions)}
# a full rebuild as a run does it: the old lists given up to the new ones (donated)
rebuild = jax.jit(sim.builder.rebuild, donate_argnums=0)
pos, h = jnp.array(out.state.pos, copy=True), jnp.array(out.state.h, copy=True)
nbrs = out.nbrs
del out
nbrs = jax.block_until_ready(rebuild(nbrs, pos, h))
t0 = time.perf_counter()
for _ in range(args["rebuilds"]):
    nbrs = jax.block_until_ready(rebuild(nbrs, pos, h))
t_rebuild = (time.perf_counter() - t0) / args["rebuilds"]
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
est = memory.estimate(sim.spec, n, sim.cfg.dim, itemsize)
print(json.dumps({
    "n": n, "base": base, "peak": peak, "peak_setup": peak_setup, "peak_steps": peak_steps,
    "estimate": est.bytes, "t_setup": t_setup,
    "t_step": t_step, "t_rebuild": t_rebuild, **counts, "slots": sim.spec.slots(n),
    "parts": {k: getattr(est, k) for k in ("search", "lists", "passes", "state")},
}))
"""


def run_case(scene: str, keys: dict, steps: int, rebuilds: int = 3) -> dict:
    arg = json.dumps({"scene": scene, "keys": keys, "steps": steps, "rebuilds": rebuilds})
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", CASE, arg], capture_output=True, text=True, check=False
    )
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1:], "wall": time.perf_counter() - t0}
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["wall"] = time.perf_counter() - t0
    return out


def case_keys(args, n: int) -> dict:
    """The scene keys of the case with ``n`` particles (``--set`` values parsed as JSON where
    they look like numbers, booleans or null)."""
    keys = {"dim": args.dim, "n": n, "n_ngb": args.n_ngb, "dtype": "float32"}
    for kv in args.set:
        k, v = kv.split("=", 1)
        keys[k] = json.loads(v) if v[:1].isdigit() or v in ("true", "false", "null") else v
    return keys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--n-ngb", type=float, default=30)
    ap.add_argument("--n", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--rebuilds", type=int, default=3, help="timed rebuilds (after one warm-up)")
    ap.add_argument("--scene", default="slab")
    ap.add_argument("--set", action="append", default=[], help="extra scene key=value")
    ap.add_argument("--json", action="store_true", help="one JSON object per case, no table")
    args = ap.parse_args(argv)
    if args.json:
        for n in args.n:
            r = run_case(args.scene, case_keys(args, n), args.steps, args.rebuilds)
            print(json.dumps(r), flush=True)
        return 0
    print(
        "| dim | N_ngb | N | start-up GB | peak GB (set-up / steps / with a rebuild) "
        "| (peak - start-up) / N | estimate / measured | set-up s | s / step | rebuild / step |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    done = []
    for n in args.n:
        r = run_case(args.scene, case_keys(args, n), args.steps, args.rebuilds)
        if "error" in r:
            print(f"| {args.dim} | {args.n_ngb:g} | {n} | failed: {r['error']} |")
            continue
        above = r["peak"] - r["base"]
        peaks = " / ".join(f"{r[k] / 1e9:.2f}" for k in ("peak_setup", "peak_steps", "peak"))
        print(
            f"| {args.dim} | {args.n_ngb:g} | {r['n']} | {r['base'] / 1e9:.2f} | {peaks} | "
            f"{above / r['n']:.0f} B | {r['estimate'] / above:.2f} | "
            f"{r['t_setup']:.1f} | {r['t_step']:.3g} | {r['t_rebuild'] / r['t_step']:.1f} |",
            flush=True,
        )
        done.append(r)
    for r in done:  # what the estimate counts
        parts = ", ".join(f"{k} {v / 1e6:.0f} MB" for k, v in r["parts"].items())
        print(f"N = {r['n']}: estimate {r['estimate'] / 1e9:.3g} GB ({parts})")
    for a, b in zip(done, done[1:], strict=False):  # the part that grows with N
        for key in ("peak_setup", "peak_steps", "peak"):
            per = (b[key] - a[key]) / (b["n"] - a["n"])
            print(f"{key}: {per:.0f} bytes per particle between N = {a['n']} and {b['n']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
