"""Micro-benchmark: one neighbour-side gather x[idx] ([N] -> [N, K], the unit of every pair
pass) in the ways XLA:CPU can be asked for it, and 13 fields gathered separately, packed
[N, 16] row-major, and packed [16, N] field-major (a throughput lever).

    python benchmarks/prototypes/gather_modes.py [--n 19683] [--k 128] [--repeat 15]
"""

from __future__ import annotations

import argparse

import common
import jax
import jax.numpy as jnp
import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=19683)
    ap.add_argument("--k", type=int, default=128)
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args(argv)
    n, k = args.n, args.k
    rng = np.random.default_rng(0)
    # neighbour-like indices: near the row's own index (lattice order), sorted within a row
    idx = (np.arange(n)[:, None] + rng.integers(-800, 800, (n, k))) % n
    idx = jnp.asarray(np.sort(idx, axis=1), jnp.int32)
    x = jnp.asarray(rng.random(n), jnp.float32)
    fields = [jnp.asarray(rng.random(n), jnp.float32) for _ in range(13)]

    def reduce(gs):  # a pair pass reduces what it gathers; keep the work comparable
        return sum(jnp.sum(g, axis=1) for g in gs)

    fns = {
        "x[idx]": jax.jit(lambda x, i: jnp.sum(x[i], axis=1)),
        "take clip": jax.jit(lambda x, i: jnp.sum(jnp.take(x, i, mode="clip"), axis=1)),
        "at[].get promise_in_bounds": jax.jit(
            lambda x, i: jnp.sum(x.at[i].get(mode="promise_in_bounds"), axis=1)
        ),
        "13 separate": jax.jit(lambda fs, i: reduce([f[i] for f in fs])),
        "13 packed [N,16]": jax.jit(
            lambda fs, i: reduce(
                list(jnp.moveaxis(jnp.stack(fs + [fs[0]] * 3, axis=1)[i], -1, 0)[:13])
            )
        ),
        "13 packed [16,N]": jax.jit(
            lambda fs, i: reduce(list(jnp.stack(fs + [fs[0]] * 3, axis=0)[:, i][:13]))
        ),
    }
    args_of = {name: ((x, idx) if "13" not in name else (fields, idx)) for name in fns}
    t = common.interleaved(
        {name: (lambda f=f, a=args_of[name]: f(*a)) for name, f in fns.items()},
        repeat=args.repeat,
    )
    print(f"N = {n}, K = {k}, float32; ms (best, median), and ns per gathered element")
    for name, (best, med) in t.items():
        per = best / (n * k * (13 if "13" in name else 1)) * 1e9
        print(f"  {name:24s} {1e3 * best:8.2f} {1e3 * med:8.2f}   {per:.2f} ns/element")


if __name__ == "__main__":
    main()
