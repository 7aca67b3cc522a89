"""Full-physics step throughput on a 3D spinodal box (issue #2 benchmark).

    python benchmarks/step_throughput.py [--n-side 27] [--n-ngb 64] [--steps 200] [--dtype float32]
        [--blocks 3]

Prints particle-steps/s, pair interactions/s per pass, compile time, neighbour rebuilds per
100 steps and peak memory (host RSS; device memory stats where the backend reports them).
Timings are wall clock after warm-up; nothing here is asserted.
"""

from __future__ import annotations

import argparse
import resource
import time

import jax
import jax.numpy as jnp


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-side", type=int, default=27, help="particles per side (27^3 = 19683)")
    ap.add_argument("--n-ngb", type=float, default=64.0)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    ap.add_argument("--blocks", type=int, default=3, help="Config.neighbour_blocks")
    args = ap.parse_args(argv)
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from jaxsph import integrate
    from jaxsph.config import Config
    from jaxsph.scenes.lattice import lattice

    dtype = jnp.float32 if args.dtype == "float32" else jnp.float64
    pos = lattice(args.n_side, 3, jitter=0.1, seed=0)
    n = len(pos)
    cfg = Config(dim=3, n_ngb=args.n_ngb, T0=0.8, thermostat=True, neighbour_blocks=args.blocks)
    t0 = time.perf_counter()
    sim, carry = integrate.setup(cfg, pos, 0.5 / n, T=0.8, dtype=dtype)
    t_setup = time.perf_counter() - t0
    params = cfg.params(dtype)
    chunk = sim.chunk_fn(args.steps)
    far = jnp.asarray(1e9, dtype)
    t0 = time.perf_counter()
    warm = chunk(carry, params, far)
    jax.block_until_ready(warm.state.pos)
    t_compile = time.perf_counter() - t0
    rebuilds0 = int(warm.nbrs.n_rebuilds)
    t0 = time.perf_counter()
    out = chunk(warm, params, far)
    jax.block_until_ready(out.state.pos)
    wall = time.perf_counter() - t0
    steps = int(out.state.step) - int(warm.state.step)
    if int(out.status.code) or bool(out.nbrs.overflow) or bool(out.nbrs.cutoff_short):
        print("warning: the timed chunk did not run cleanly", out.status, out.nbrs.overflow)
    pairs = sum(float(jnp.sum(b.mask)) for b in out.nbrs.pairs.blocks)
    # density summations per step (1 when linearised) plus the force pass
    passes = (1 if cfg.h_linearised else cfg.h_iters + 1) + 1
    step_s = wall / steps
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    dev = jax.devices()[0]
    mem = dev.memory_stats() or {}
    print(f"device            {dev.platform} ({dev.device_kind}), dtype {args.dtype}")
    layout = " + ".join(f"{r}x{k}" for r, k in sim.spec.layout(n))
    print(f"particles         {n}, n_ngb {args.n_ngb:g}, row blocks {layout}")
    print(f"listed pairs      {pairs:.0f} ({pairs / n:.1f} per particle)")
    print(f"list slots        {sim.spec.slots(n) / n:.1f} per particle")
    print(
        f"setup             {t_setup:.2f} s; compile + first {args.steps} steps {t_compile:.2f} s"
    )
    print(f"step              {step_s * 1e3:.2f} ms ({steps} steps timed)")
    print(f"particle-steps/s  {n / step_s:,.0f}")
    print(f"pair evals/s      {pairs * passes / step_s:,.0f} over {passes} passes per step")
    print(f"rebuilds/100      {100 * (int(out.nbrs.n_rebuilds) - rebuilds0) / steps:.1f}")
    print(f"peak host RSS     {rss:.0f} MiB")
    if "peak_bytes_in_use" in mem:
        print(f"peak device mem   {mem['peak_bytes_in_use'] / 2**20:.0f} MiB")


if __name__ == "__main__":
    main()
