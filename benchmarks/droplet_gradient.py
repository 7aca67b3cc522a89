"""d(ΔP)/da of a 2D droplet by reverse mode through the Laplace route, against central
differences (docs/droplets.md).

    python benchmarks/droplet_gradient.py --radius 0.12 --t-relax 0.5 --steps 30 \
        --out runs/drop_grad.json

A ``droplet`` (T0 = 0.8, cohesion_range 1.5, the particle mass of the surface-tension runs,
``surface_tension._mass_ref``) is run on the host to ``--t-relax``. From that state the bulk
sets are fixed (the particles :func:`jaxsph.analysis.surface.laplace_pressure` counts as
inside, r < R - 2 h_l, and outside, r > R + 2 h_v), and

    ΔP(a) = mean_in P_i - mean_out P_i after ``--steps`` steps of :func:`jaxsph.rollout`,
    P_i = ρ_i k_B T_i / (1 - b ρ_i) - a ρ̄_i²  (Eq. 11, ρ̄ the cohesive density)

is differentiated with respect to the van der Waals ``a`` (a leaf of ``Params``) by
``jax.grad`` and by central differences (relative step ``--rel-step``). Means over fixed
particle sets, not the medians of laplace_pressure: a median is not smooth in a. σ_R = ΔP R
with R held at the relaxed state's equimolar radius. Also at 0 steps (the EOS term alone, the
state fixed) to separate the dynamical part of the derivative.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radius", type=float, default=0.12)
    ap.add_argument("--lam", type=float, default=1.5, help="cohesion_range")
    ap.add_argument("--n-ref", type=int, default=2000, help="sets the mass, as surface_tension")
    ap.add_argument("--t-relax", type=float, default=0.5)
    ap.add_argument("--steps", type=int, nargs="+", default=[30])
    ap.add_argument("--rel-step", type=float, default=1e-5)
    ap.add_argument("--out", default="runs/drop_grad.json")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from surface_tension import droplet_start

    import jaxsph
    from jaxsph import check
    from jaxsph.analysis.surface import laplace_pressure

    R0 = args.radius
    setup = droplet_start("droplet", R0, args.n_ref, cohesion_range=args.lam)[0]
    cfg = setup.config
    sim, carry = jaxsph.setup(cfg, setup.pos, setup.mass, T=setup.T)
    t0 = time.perf_counter()
    sim, carry = jaxsph.advance(sim, carry, args.t_relax)
    s = carry.state
    lap = laplace_pressure(
        s.pos, s.rho, s.T, s.h, s.mass, cfg.box, rho_coh=s.rho_coh, a=cfg.a, b=cfg.b
    )
    inside, outside = jnp.asarray(lap["inside"]), jnp.asarray(lap["outside"])
    result = {
        "n": int(len(setup.pos)),
        "radius": R0,
        "t_relax": float(s.time),
        "relax_wall_s": time.perf_counter() - t0,
        "R": lap["R"],
        "n_in": int(inside.sum()),
        "n_out": int(outside.sum()),
        "delta_P_median": lap["delta_P"],
        "cases": [],
    }
    p0 = sim.cfg.params()

    def delta_p(a, n):
        p = p0._replace(a=a)
        c = jaxsph.rollout(sim, carry, p, n) if n else carry
        st = c.state
        P = st.rho * p.k_B * st.T / (1.0 - p.b * st.rho) - a * st.rho_coh**2
        dP = jnp.sum(jnp.where(inside, P, 0.0)) / jnp.sum(inside) - jnp.sum(
            jnp.where(outside, P, 0.0)
        ) / jnp.sum(outside)
        return dP, c

    a0 = p0.a
    for n in [0, *args.steps]:
        fwd = jax.jit(lambda a, n=n: delta_p(a, n))
        grad = jax.jit(jax.grad(lambda a, n=n: delta_p(a, n), has_aux=True))
        t1 = time.perf_counter()
        val, c = fwd(a0)
        if n:
            check(c, n, start=carry)
        t_fwd = time.perf_counter() - t1
        t1 = time.perf_counter()
        g, c = grad(a0)
        if n:
            check(c, n, start=carry)
        t_grad = time.perf_counter() - t1
        d = args.rel_step * float(a0)
        fp, _ = fwd(a0 + d)
        fm, _ = fwd(a0 - d)
        fd = (float(fp) - float(fm)) / (2 * d)
        row = {
            "steps": n,
            "t_window": float(c.state.time - carry.state.time),
            "delta_P": float(val),
            "dDeltaP_da": float(g),
            "fd": fd,
            "rel_diff": abs(float(g) - fd) / abs(fd),
            "dsigmaR_da": float(g) * lap["R"],
            "fwd_s_incl_compile": t_fwd,
            "grad_s_incl_compile": t_grad,
        }
        result["cases"].append(row)
        print(json.dumps(row), flush=True)
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1))
    print(json.dumps({k: v for k, v in result.items() if k != "cases"}))


if __name__ == "__main__":
    main()
