"""Time per step and memory per device of an ensemble sharded over D devices.

    python benchmarks/sharded_ensemble.py [--devices 1 2 4] [--members 8] [--n-side 16]
        [--dim 2] [--steps 50] [--force-host 4] [--dtype float64] [--json OUT.json]

For every D the members (2D or 3D jittered lattices, thermostat on, one T0 each) are set up as
one ensemble sharded over the first D devices (:class:`jaxsph.Ensemble`), one chunk of
``--steps`` steps is compiled and run once (warm-up), then run again and timed. Reported per
D: wall time per step (all members), member-steps per second, the compiled program's memory
per device (arguments + outputs + temporaries, from XLA's memory analysis) and, where the
device reports it (GPUs), the peak bytes in use. ``--force-host N`` makes N CPU devices
(``XLA_FLAGS=--xla_force_host_platform_device_count``): they share the CPU's cores, so they
show that the sharded program is right and how memory divides, not speed. Nothing is asserted.
"""

from __future__ import annotations

import json
import sys
import time

import device_options


def main(argv=None):
    ap = device_options.parser(__doc__.splitlines()[0], n_side=16, steps=50, dtype="float64")
    ap.add_argument("--members", type=int, default=8)
    args = ap.parse_args(argv)
    jax = device_options.start_jax(args)
    import jax.numpy as jnp  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415
    from jax.sharding import NamedSharding, PartitionSpec  # noqa: PLC0415

    import jaxsph  # noqa: PLC0415

    dtype = jnp.float64 if args.dtype == "float64" else jnp.float32
    n_ngb = args.n_ngb or (20.0 if args.dim == 2 else 64.0)
    cfg = jaxsph.Config(dim=args.dim, n_ngb=n_ngb, T0=0.8, thermostat=True, dt_max=1e-3)
    size = args.members
    pos = np.stack([jaxsph.lattice(args.n_side, args.dim, jitter=0.2, seed=s) for s in range(size)])
    T0 = [0.7 + 0.2 * b / max(1, size - 1) for b in range(size)]
    counts = args.devices or sorted({1, jax.device_count()})
    first = jax.devices()[0]
    print(
        f"{jax.device_count()} {first.platform} devices ({first.device_kind}); "
        f"{size} members of N = {pos.shape[1]} in {args.dim}D, {args.dtype}, {args.steps} steps"
    )
    rows = []
    for d in counts:
        ens, carry = jaxsph.setup_ensemble(
            cfg, pos, 0.5 / pos.shape[1], T=T0, dtype=dtype, devices=d
        )
        params = jaxsph.ensemble_params(cfg, size, dtype, T0=T0)
        inf = jnp.asarray(jnp.inf, dtype)
        run = ens.chunk_fn(args.steps)
        t0 = time.perf_counter()
        jax.block_until_ready(run(carry, params, inf))
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = jax.block_until_ready(run(carry, params, inf))
        wall = time.perf_counter() - t0
        assert int(np.max(np.asarray(out.status.code))) == 0
        assert np.all(np.asarray(out.state.step) == args.steps)

        # memory per device of the compiled sharded program
        sharding = NamedSharding(ens.mesh, PartitionSpec("members"))

        def padded(x, sharding=sharding, pad=ens.padded_size):
            x = np.asarray(x)
            x = np.concatenate([x, np.repeat(x[-1:], pad - x.shape[0], axis=0)])
            return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding)

        t_spec = jax.ShapeDtypeStruct((), dtype, sharding=NamedSharding(ens.mesh, PartitionSpec()))
        lowered = ens.chunk_program(args.steps).lower(
            jax.tree_util.tree_map(padded, carry), jax.tree_util.tree_map(padded, params), t_spec
        )
        mem = lowered.compile().memory_analysis()
        per_device = None
        if mem is not None:
            per_device = (
                mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes
            )
        stats = jax.devices()[0].memory_stats() or {}
        row = {
            "devices": d,
            "members": size,
            "padded": ens.padded_size,
            "n": int(pos.shape[1]),
            "ms_per_step": 1e3 * wall / args.steps,
            "member_steps_per_s": size * args.steps / wall,
            "compile_s": compile_s,
            "program_bytes_per_device": per_device,
            "peak_bytes_in_use": stats.get("peak_bytes_in_use"),
        }
        rows.append(row)
        mb = "-" if per_device is None else f"{per_device / 1e6:.2f} MB"
        print(
            f"D = {d}: {row['ms_per_step']:.2f} ms/step ({row['member_steps_per_s']:.0f} "
            f"member-steps/s), program memory per device {mb}, compile {compile_s:.1f} s"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return rows


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
