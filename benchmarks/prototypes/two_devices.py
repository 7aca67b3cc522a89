"""Lever: both CPU cores for the pair passes. XLA:CPU runs a fusion on one thread;
two host devices (``--xla_force_host_platform_device_count=2``) with the rows of every block
split between them (``shard_map``) run the two halves at once.

    python benchmarks/prototypes/two_devices.py [--n-side 27] [--blocks 3] [--repeat 15]

Timed interleaved in one process: ``one`` = the engine's density summation + force pass
(viscosity, conduction) on device 0; ``two`` = the same functions per half of every block's
rows, one half per device (particle arrays replicated, per-row results gathered back), checked
against ``one``. On a machine shared with other jobs the gain is bounded by the free core.
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
).strip()

import argparse  # noqa: E402

import common  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh, NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

from jaxsph import forces  # noqa: E402
from jaxsph.density import summation  # noqa: E402
from jaxsph.neighbours import pair_separations  # noqa: E402


def split_blocks(pairs, n):
    """Every block with explicit rows, padded to an even row count (padding rows: particle 0,
    no pairs); returns [(rows, idx, mask, n_real)]."""
    out = []
    for b in pairs.blocks:
        rows = jnp.arange(n, dtype=b.idx.dtype) if b.rows is None else b.rows
        m = rows.shape[0]
        if m % 2:
            rows = jnp.concatenate([rows, rows[:1]])
            idx = jnp.concatenate([b.idx, jnp.broadcast_to(rows[:1, None], (1, b.idx.shape[1]))])
            mask = jnp.concatenate([b.mask, jnp.zeros((1, b.mask.shape[1]), bool)])
        else:
            idx, mask = b.idx, b.mask
        out.append((rows, idx, mask, m))
    return out


def block_passes(cfg, params, s, rows, idx, mask):
    """Density sum then force pass for one block's rows (rho of the rows from the summation;
    the force pass uses the state's rho for neighbours, as a timing stand-in)."""
    _, r2 = pair_separations(s.pos, idx, cfg.box, rows)
    rho, drho = summation(r2, mask, s.mass, idx, s.h, cfg.dim, rows)
    r = forces.hydro_pass(
        s.pos, s.vel, s.mass, s.h, s.rho, s.f, s.T, s.P, s.c, idx, mask, cfg.box, params,
        use_viscosity=True, use_conduction=True, rows=rows,
    )  # fmt: skip
    return rho, r


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-side", type=int, default=27)
    ap.add_argument("--blocks", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args(argv)
    import step_throughput as st

    devs = jax.devices()
    print(f"devices: {devs}")
    cfg, sim, carry, params, _ = st.build(args.n_side, 3, jnp.float32, 64.0, args.blocks)
    s, n = carry.state, sim.n
    blocks = split_blocks(carry.nbrs.pairs, n)
    mesh = Mesh(np.array(devs[:2]), ("x",))
    rep = NamedSharding(mesh, P())
    shard = NamedSharding(mesh, P("x"))

    @jax.jit
    def one(s, blocks):
        outs = [block_passes(cfg, params, s, rows, idx, mask) for rows, idx, mask in blocks]
        return outs

    def local(s, rows, idx, mask):
        return block_passes(cfg, params, s, rows, idx, mask)

    sharded = jax.shard_map(
        local, mesh=mesh, in_specs=(P(), P("x"), P("x"), P("x")), out_specs=P("x")
    )

    @jax.jit
    def two(s, blocks):
        return [sharded(s, rows, idx, mask) for rows, idx, mask in blocks]

    b1 = [(r, i, m) for r, i, m, _ in blocks]
    b2 = [tuple(jax.device_put(a, shard) for a in blk) for blk in b1]
    s2 = jax.device_put(s, rep)
    o1, o2 = one(s, b1), two(s2, b2)
    err = max(
        float(jnp.max(jnp.abs(a[1].acc - b[1].acc)) / jnp.max(jnp.abs(a[1].acc)))
        for a, b in zip(o1, o2, strict=True)
    )
    print(f"two vs one: max |d acc| / max |acc| = {err:.1e}")
    t = common.interleaved(
        {"one": lambda: one(s, b1), "two": lambda: two(s2, b2)}, repeat=args.repeat
    )
    import time

    for name, f in (("one", lambda: one(s, b1)), ("two", lambda: two(s2, b2))):
        c0, w0 = time.process_time(), time.perf_counter()
        for _ in range(5):
            jax.block_until_ready(f())
        ratio = (time.process_time() - c0) / (time.perf_counter() - w0)
        print(f"  {name}: process CPU time / wall = {ratio:.2f} (2 = both cores busy)")
    for k, (best, med) in t.items():
        print(f"  {k:4s} best {1e3 * best:7.2f} ms  median {1e3 * med:7.2f} ms  "
              f"one/this {t['one'][0] / best:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
