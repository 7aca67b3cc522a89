"""Where the compiled chunk's temporary memory goes (for sizing GPU runs): XLA's buffer sizes
of the neighbour rebuild (jax-md update, compaction), the two pair passes and a chunk.

    python benchmarks/prototypes/rebuild_memory.py [--n-side 20] [--n-ngb 64]

Nothing runs but the set-up: every function is lowered and compiled on the set-up state and
its ``memory_analysis()`` printed (MiB; temp = scratch XLA keeps for the call).
"""

from __future__ import annotations

import argparse

import common  # noqa: F401  (sys.path)
import jax
import jax.numpy as jnp

from jaxsph import forces
from jaxsph import neighbours as nb
from jaxsph.density import _evaluate


def mib(fn, *args):
    m = jax.jit(fn).lower(*args).compile().memory_analysis()
    return m.temp_size_in_bytes / 2**20, m.argument_size_in_bytes / 2**20


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-side", type=int, default=20)
    ap.add_argument("--n-ngb", type=float, default=64.0)
    args = ap.parse_args(argv)
    import step_throughput as st

    cfg, sim, carry, params, _ = st.build(args.n_side, 3, jnp.float32, args.n_ngb, 3)
    s, nbrs, b = carry.state, carry.nbrs, sim.builder
    n = sim.n
    print(f"N = {n}, n_ngb {args.n_ngb:g}; jax-md list {nbrs.big.idx.shape}, "
          f"cell list {'on' if nb.use_cell_list(sim.spec, n, 3) else 'off'}")  # fmt: skip

    def jaxmd(p, big):
        with nb.quiet_jaxmd():
            return b.fn.update(p, big.set(reference_position=p + 0.5 * sim.spec.box))

    def passes(s, pairs):
        rho, _, _ = _evaluate(s.h, s.pos, s.mass, params.n_ngb, pairs, cfg.box, cfg)
        return forces.all_rates(
            pairs, s.pos, s.vel, s.mass, s.h, rho, s.f, s.T, s.P, s.c, cfg.box, params,
            use_viscosity=True, use_conduction=True,
        )  # fmt: skip

    far = jnp.asarray(1e9, s.time.dtype)
    rows = {
        "rebuild (jax-md + compact)": mib(b.rebuild, nbrs, s.pos, s.h),
        "  jax-md update": mib(jaxmd, s.pos, nbrs.big),
        "  compaction": mib(lambda i, p, h: nb._compact(i, p, h, sim.spec), nbrs.big.idx, s.pos,
                            s.h),
        "pair passes (density + force)": mib(passes, s, nbrs.pairs),
        "chunk of 10 steps": mib(sim.chunk_fn(10), carry, params, far),
    }  # fmt: skip
    print("| function | temp MiB | temp KiB/particle | args MiB |")
    print("|---|---|---|---|")
    for k, (t, a) in rows.items():
        print(f"| {k} | {t:.0f} | {1024 * t / n:.0f} | {a:.1f} |")


if __name__ == "__main__":
    main()
