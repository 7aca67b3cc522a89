"""Bytes per particle of one compiled chunk, by XLA's own accounting (no run needed).

A jittered square or cubic lattice at rho0 = 0.5, T = 0.8 is set up (float32, one-level lists
unless ``--two-level``), then the chunk of ``--steps`` steps is compiled and its memory
analysis printed per particle: the input carry (state and lists), the output carry and the
temporaries. Two sizes separate the fixed part of the temporaries from the part per particle.

    python benchmarks/step_bytes.py --dim 2 --n-ngb 30 --side 100 200 --donate

``--donate``: the chunk the command line runs, whose output lists overwrite its input's
(``advance(..., donate=True)``); the last line gives the whole chunk's bytes (input, output
less what they share, temporaries) as a fixed part plus a part per particle.
"""

from __future__ import annotations

import argparse
import json


def probe(
    dim: int, side: int, n_ngb: float, steps: int, two_level: bool, donate: bool = False
) -> dict:
    import jax
    import jax.numpy as jnp

    import jaxsph
    from jaxsph.config import Config
    from jaxsph.scenes.lattice import lattice

    def nbytes(tree):
        return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(tree) if hasattr(x, "size"))

    pos = lattice(side, dim, jitter=0.1, seed=0)
    skin = {} if two_level else {"compact_skin": None}
    cfg = Config(dim=dim, T0=0.8, thermostat=True, n_ngb=n_ngb, **skin)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / len(pos), T=0.8, dtype=jnp.float32)
    n = sim.n
    params = cfg.params(jnp.float32)
    t = jnp.asarray(1.0, jnp.float32)
    ma = sim.chunk_fn(steps, donate).lower(carry, params, t).compile().memory_analysis()
    total = (
        ma.argument_size_in_bytes
        + ma.output_size_in_bytes
        - ma.alias_size_in_bytes
        + ma.temp_size_in_bytes
    )
    return {
        "n": n,
        "state": nbytes(carry.state) / n,
        "lists": nbytes(carry.nbrs) / n,
        "input": ma.argument_size_in_bytes / n,
        "output": ma.output_size_in_bytes / n,
        "donated": ma.alias_size_in_bytes / n,
        "temporaries": ma.temp_size_in_bytes / n,
        "temporaries_MB": ma.temp_size_in_bytes / 1e6,
        "total_MB": total / 1e6,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--side", type=int, nargs="+", default=[100, 200], help="lattice sides")
    ap.add_argument("--n-ngb", type=float, default=30.0)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--two-level", action="store_true")
    ap.add_argument(
        "--donate", action="store_true", help="the chunk the command line runs (lists donated)"
    )
    args = ap.parse_args(argv)
    rows = [
        probe(args.dim, s, args.n_ngb, args.steps, args.two_level, args.donate) for s in args.side
    ]
    for r in rows:
        print(json.dumps({k: round(v, 1) for k, v in r.items()}))
    if len(rows) >= 2:
        a, b = rows[0], rows[-1]
        per = (b["temporaries_MB"] - a["temporaries_MB"]) * 1e6 / (b["n"] - a["n"])
        fixed = a["temporaries_MB"] - per * a["n"] / 1e6
        print(f"temporaries: {fixed:.1f} MB fixed + {per:.0f} bytes per particle")
        per = (b["total_MB"] - a["total_MB"]) * 1e6 / (b["n"] - a["n"])
        fixed = a["total_MB"] - per * a["n"] / 1e6
        print(
            f"input + output - donated + temporaries: {fixed:.1f} MB fixed + {per:.0f} bytes "
            "per particle"
        )


if __name__ == "__main__":
    main()
