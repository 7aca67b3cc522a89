"""Time per step and memory per device of one run sharded over D devices (``jaxsph.shard``).

    python benchmarks/sharded_run.py [--devices 1 2 4] [--n-side 200] [--dim 2] [--n-ngb 30]
        [--steps 10] [--force-host 4] [--dtype float32] [--json OUT.json]

A jittered lattice (rho0 = 0.5, T = 0.8, thermostat, one-level lists) is set up once; for
every D it is sharded over the first D devices, the chunk of ``--steps`` steps is compiled
and its memory analysis read (per device: the arguments, i.e. the carry, the outputs and the
temporaries), then run once (warm-up) and again, timed. Printed per D: bytes per particle of
each part, the time per step and particle-steps per second, and where the device reports it
(GPUs) the peak bytes in use. ``--force-host N`` makes N CPU devices sharing the CPU's cores:
they show that the sharded run is right and how memory divides, not speed. Nothing asserted.
"""

from __future__ import annotations

import json
import time

import device_options


def main(argv=None):
    ap = device_options.parser(__doc__.splitlines()[0], n_side=200, steps=10, dtype="float32")
    args = ap.parse_args(argv)
    jax = device_options.start_jax(args)
    import jax.numpy as jnp  # noqa: PLC0415

    import jaxsph  # noqa: PLC0415

    dtype = jnp.float64 if args.dtype == "float64" else jnp.float32
    n_ngb = args.n_ngb or (30.0 if args.dim == 2 else 64.0)
    cfg = jaxsph.Config(
        dim=args.dim, n_ngb=n_ngb, T0=0.8, thermostat=True, dt_max=1e-3, compact_skin=None
    )
    pos = jaxsph.lattice(args.n_side, args.dim, jitter=0.1, seed=0)
    n = len(pos)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / n, T=0.8, dtype=dtype)
    params = cfg.params(dtype)
    inf = jnp.asarray(jnp.inf, dtype)
    counts = args.devices or sorted({1, jax.device_count()})
    first = jax.devices()[0]
    print(
        f"{jax.device_count()} {first.platform} devices ({first.device_kind}); one run of "
        f"N = {n} in {args.dim}D, N_ngb {n_ngb:g}, {args.dtype}, {args.steps} steps"
    )
    rows = []
    for d in counts:
        ssim, scarry = jaxsph.shard(sim, carry, devices=d)
        run = ssim.chunk_fn(args.steps)
        mem = run.lower(scarry, params, inf).compile().memory_analysis()
        t0 = time.perf_counter()
        jax.block_until_ready(run(scarry, params, inf))
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = jax.block_until_ready(run(scarry, params, inf))
        wall = time.perf_counter() - t0
        jaxsph.check(out)
        steps = int(out.state.step) - int(scarry.state.step)
        stats = jax.devices()[0].memory_stats() or {}
        row = {
            "devices": d,
            "n": n,
            "carry_B_per_particle": mem.argument_size_in_bytes / n,
            "output_B_per_particle": mem.output_size_in_bytes / n,
            "temp_B_per_particle": mem.temp_size_in_bytes / n,
            "ms_per_step": 1e3 * wall / steps,
            "particle_steps_per_s": n * steps / wall,
            "first_call_s": compile_s,
            "peak_bytes_in_use": stats.get("peak_bytes_in_use"),
        }
        rows.append(row)
        print(
            f"D = {d}: per device and particle: carry {row['carry_B_per_particle']:.0f} B, "
            f"outputs {row['output_B_per_particle']:.0f} B, temporaries "
            f"{row['temp_B_per_particle']:.0f} B; {row['ms_per_step']:.1f} ms/step "
            f"({row['particle_steps_per_s']:.3g} particle-steps/s)"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return rows


if __name__ == "__main__":
    main()
