"""Per-step cost of a liquid slab (frozen start) in the paper's model and with the cohesion option.

    python benchmarks/cohesion_cost.py [--dim 2] [--n 2000] [--lam 1 2] [--steps 100]
        [--set compact_skin=0.1 ...]

For every λ in ``--lam`` the ``slab`` scene (frozen start 1.4615 / 0.116, T0 = 0.8) is set up,
a first chunk of 50 steps compiles the step and runs the start's transient, and the next
``--steps`` steps are timed. Prints one JSON line per λ: ms per step, compactions and jax-md
rebuilds (of the timed and first chunks). Run every λ in one command so the ratios compare
like with like (README, Phase coexistence).
"""

from __future__ import annotations

import argparse
import json
import time


def measure(dim: int, n: int, lam: float, steps: int, extra: dict) -> dict:
    """ms per step of ``steps`` steps after a 50-step warm-up chunk."""
    import jax

    from jaxsph.scenes.start import setup_scene

    sim, carry = setup_scene(
        "slab", dim=dim, n=n, cohesion_range=lam, rho_liq=1.4615, rho_vap=0.116, **extra
    )
    params = sim.cfg.params()
    chunk = jax.jit(lambda c: sim.run_steps(c, params, 50))
    carry = jax.block_until_ready(chunk(carry))
    started = time.perf_counter()
    for _ in range(max(1, steps // 50)):
        carry = chunk(carry)
    jax.block_until_ready(carry)
    ms = (time.perf_counter() - started) / (50 * max(1, steps // 50)) * 1e3
    return {
        "dim": dim,
        "n": sim.n,
        "lam": lam,
        "ms_per_step": round(ms, 1),
        "status": int(carry.status.code),
        "compactions": int(carry.nbrs.n_compactions),
        "rebuilds": int(carry.nbrs.n_rebuilds),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=2, choices=[2, 3])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--lam", type=float, nargs="+", default=[1.0, 2.0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    extra = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"invalid --set {item!r}: allowed key=value")
        extra[key] = float(value)
    import jax

    jax.config.update("jax_enable_x64", True)
    for lam in args.lam:
        print(json.dumps(measure(args.dim, args.n, lam, args.steps, extra)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
