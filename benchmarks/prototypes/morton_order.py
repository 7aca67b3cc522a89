"""Lever: particle order by cell. Pair-pass time for three particle orders.

    python benchmarks/prototypes/morton_order.py [--n-side 27] [--blocks 1 3] [--repeat 15]

Orders of the same particles (the issue's 3D lattice, N_ngb 64, float32): ``lattice`` (the
row-major order the scene makes), ``random`` (what long runs drift towards: neighbours far apart
in memory), ``morton`` (sorted along a Z-order curve). Each gets its own ``integrate.setup`` and
the two pair passes of a step are timed on it (the density summation of
:func:`jaxsph.density._evaluate` + :func:`jaxsph.forces.all_rates` with viscosity and
conduction), interleaved in one process. With row blocks (B = 3) the rows are in count order,
which scatters them in space whatever the particle order; ``+rows`` re-sorts every block's rows
by particle index (the same pairs, so the same results up to summation order: checked).
"""

from __future__ import annotations

import argparse

import common  # noqa: F401  (sys.path)
import jax
import jax.numpy as jnp
import numpy as np

from jaxsph import forces, integrate
from jaxsph.config import Config
from jaxsph.density import _evaluate
from jaxsph.neighbours import Block, PairList
from jaxsph.scenes.lattice import lattice


def rows_sorted(pairs: PairList) -> PairList:
    """The same pairs with every block's rows in particle order."""
    if pairs.inverse is None:
        return pairs
    blocks = []
    for b in pairs.blocks:
        p = jnp.argsort(b.rows)
        blocks.append(Block(b.rows[p], b.idx[p], b.mask[p]))
    rows = jnp.concatenate([b.rows for b in blocks])
    inverse = jnp.zeros_like(rows).at[rows].set(jnp.arange(rows.shape[0], dtype=rows.dtype))
    return PairList(tuple(blocks), inverse)


def make_passes(cfg, params):
    @jax.jit
    def passes(s, pairs):
        rho, _, _ = _evaluate(s.h, s.pos, s.mass, params.n_ngb, pairs, cfg.box, cfg)
        return forces.all_rates(
            pairs, s.pos, s.vel, s.mass, s.h, rho, s.f, s.T, s.P, s.c, cfg.box, params,
            use_viscosity=True, use_conduction=True,
        )  # fmt: skip

    return passes


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-side", type=int, default=27)
    ap.add_argument("--blocks", type=int, nargs="+", default=[1, 3])
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args(argv)
    pos0 = lattice(args.n_side, 3, jitter=0.1, seed=0)
    n = len(pos0)
    orders = {
        "lattice": np.arange(n),
        "random": np.random.default_rng(1).permutation(n),
        "morton": common.morton_order(pos0, 1.0),
    }
    print(f"N = {n}, 3D, n_ngb 64, float32; pair passes (density sum + force), ms")
    for blocks in args.blocks:
        cfg = Config(dim=3, n_ngb=64.0, T0=0.8, thermostat=True, neighbour_blocks=blocks)
        params = cfg.params(jnp.float32)
        passes = make_passes(cfg, params)
        fns, ref = {}, {}
        for name, perm in orders.items():
            sim, carry = integrate.setup(cfg, pos0[perm], 0.5 / n, T=0.8, dtype=jnp.float32)
            s, pairs = carry.state, carry.nbrs.pairs
            fns[name] = lambda s=s, p=pairs, f=passes: f(s, p)
            ref[name] = (perm, s, pairs)
            if blocks > 1:
                sp = rows_sorted(pairs)
                fns[name + "+rows"] = lambda s=s, p=sp, f=passes: f(s, p)
                a = np.asarray(passes(s, pairs).acc)
                b = np.asarray(passes(s, sp).acc)
                err = np.max(np.abs(a - b)) / np.max(np.abs(a))
                print(f"  B={blocks} {name}: rows re-sorted, max |d acc| / max |acc| = {err:.1e}")
        t = common.interleaved(fns, repeat=args.repeat)
        base = t["lattice"][0]
        layout = " + ".join(f"{r}x{k}" for r, k in sim.spec.layout(n))
        print(f"B = {blocks} ({layout})")
        for k, (best, med) in t.items():
            print(f"  {k:14s} best {1e3 * best:7.2f}  median {1e3 * med:7.2f}  "
                  f"lattice/this {base / best:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
