"""Step time with one padded neighbour list (B = 1) against count-sorted row blocks (B = 3).

    python benchmarks/blocked_lists.py [--case slab2d lattice3d] [--steps 100] [--repeat 3]
        [--n-slab 2000] [--n-side 20] [--dtype float32]

- ``slab2d``: a liquid slab (rho = 1.45) in its vapour (rho = 0.1), 2D, n_ngb = 30, T = 0.8:
  phase separated, vapour rows next to the slab hold ~4x the liquid's neighbours.
- ``lattice3d``: the homogeneous jittered 3D lattice of ``step_throughput.py`` (n_ngb = 64),
  where blocks save little and must not cost time.

Per case and B: the row blocks (rows x width), listed slots sum_b N_b K_b per particle, valid
pairs per particle, the best of ``--repeat`` timed chunks of ``--steps`` steps (after a
warm-up through :func:`~jaxsph.engine.simulation.advance`, which re-plans on overflow), and, timed
alone, one pair pass (linearised density + hydro with viscosity and conduction) and one
neighbour rebuild (jax-md update + compaction). Nothing here is asserted.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np


def _system(case: str, args):
    from jaxsph.config import Config
    from jaxsph.scenes.lattice import lattice, slab

    if case == "slab2d":
        pos = slab(args.n_slab, 2)
        cfg = Config(dim=2, n_ngb=30.0, T0=0.8, thermostat=True, dt_max=2e-3)
    else:
        pos = lattice(args.n_side, 3, jitter=0.1, seed=0)
        cfg = Config(dim=3, n_ngb=64.0, T0=0.8, thermostat=True)
    return cfg, pos


def _best_ms(fn, *args, repeat=5):
    """Best wall time of ``fn(*args)`` in ms, after a compiling call."""
    jax.block_until_ready(fn(*args))
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def _parts_ms(sim, carry, params):
    """(one pair pass: linearised density + hydro, one rebuild) in ms at ``carry``."""
    from jaxsph.physics import forces
    from jaxsph.physics.density import solve_h

    cfg, s, nbrs = sim.cfg, carry.state, carry.nbrs
    terms = {"use_viscosity": cfg.use_viscosity, "use_conduction": cfg.use_conduction}
    cap = nbrs.h_ref * (1 + sim.spec.margin)

    def passes(pairs):
        dens = solve_h(s.pos, s.mass, s.h, pairs, cfg.box, params.n_ngb, cfg, cap, 1, 20, True)
        args = (s.pos, s.vel, s.mass, dens.h, dens.rho, dens.f, s.T, s.P, s.c, cfg.box, params)
        return forces.all_rates(pairs, *args, **terms)

    rebuild = jax.jit(sim.builder.rebuild)
    return _best_ms(jax.jit(passes), nbrs.pairs), _best_ms(rebuild, nbrs, s.pos, s.h)


def _measure(cfg, pos, args, dtype):
    import jaxsph

    n = len(pos)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / n, T=0.8, dtype=dtype)
    sim, carry = jaxsph.advance(sim, carry, 0.5 * args.steps * cfg.dt_max)  # warm, re-plan
    params = cfg.params(dtype)
    chunk = sim.chunk_fn(args.steps)
    far = jnp.asarray(1e9, dtype)
    jax.block_until_ready(chunk(carry, params, far).state.pos)  # compile
    best = np.inf
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        out = chunk(carry, params, far)
        jax.block_until_ready(out.state.pos)
        best = min(best, time.perf_counter() - t0)
    clean = not (int(out.status.code) or bool(out.nbrs.overflow) or bool(out.nbrs.cutoff_short))
    steps = int(out.state.step) - int(carry.state.step)
    pairs = sum(float(jnp.sum(b.mask)) for b in out.nbrs.pairs.blocks)
    pass_ms, rebuild_ms = _parts_ms(sim, carry, params)
    return {
        "pass_ms": pass_ms,
        "rebuild_ms": rebuild_ms,
        "layout": " + ".join(f"{r}x{k}" for r, k in sim.spec.layout(n)),
        "slots": sim.spec.slots(n) / n,
        "pairs": pairs / n,
        "ms": 1e3 * best / steps,
        "rebuilds": int(out.nbrs.n_rebuilds) - int(carry.nbrs.n_rebuilds),
        "steps": steps,
        "clean": clean,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", nargs="+", choices=["slab2d", "lattice3d"], default=["slab2d"])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--n-slab", type=int, default=2000)
    ap.add_argument("--n-side", type=int, default=20, help="3D lattice particles per side")
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    args = ap.parse_args(argv)
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    dtype = jnp.float32 if args.dtype == "float32" else jnp.float64
    dev = jax.devices()[0]
    print(f"device {dev.platform} ({dev.device_kind}), dtype {args.dtype}, {args.steps} steps")
    print(
        "| case | N | B | blocks (rows x width) | slots/particle | pairs/particle | ms/step "
        "| rebuilds/100 steps | pass ms | rebuild ms |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for case in args.case:
        cfg, pos = _system(case, args)
        for blocks in (1, 3):
            r = _measure(cfg.replace(neighbour_blocks=blocks), pos, args, dtype)
            note = "" if r["clean"] else " (chunk hit trouble: not comparable)"
            print(
                f"| {case} | {len(pos)} | {blocks} | {r['layout']} | {r['slots']:.1f} | "
                f"{r['pairs']:.1f} | {r['ms']:.2f}{note} | {100 * r['rebuilds'] / r['steps']:.0f} "
                f"| {r['pass_ms']:.2f} | {r['rebuild_ms']:.1f} |"
            )


if __name__ == "__main__":
    main()
