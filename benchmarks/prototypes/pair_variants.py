"""Levers: one packed per-particle record gather, and pair geometry shared by the density
and force passes. A replica of the engine's two pair passes, in four variants.

    python benchmarks/prototypes/pair_variants.py [--n-side 27] [--blocks 3] [--repeat 15]
        [--dtype float32]

The replica does what :func:`jaxsph.density._evaluate` + :func:`jaxsph.forces.hydro_pass`
(viscosity and conduction on) do per row block, with the engine's own kernel, EOS-free term
functions; only how the neighbour-side values reach the pairs differs:

- ``separate``: one gather ``x[idx]`` per neighbour-side field (the engine's way: 4 in the
  density pass, 13 in the force pass);
- ``packed``: the fields stacked into one [N, R] record (R padded to 8 or 16 for alignment),
  one gather ``rec[idx]`` -> [N_b, K, R], then sliced;
- ``shared``: the separations (dx, r^2) and m_j gathered and computed once per step, used by
  both passes (the density and force passes see the same drifted positions in a step);
- ``packed+shared``;
- ``in_bounds`` / ``clip``: separate gathers as ``x.at[idx].get(mode="promise_in_bounds")``
  / ``jnp.take(x, idx, mode="clip")`` instead of ``x[idx]`` (whose default mode adds a
  negative-index fix-up and an out-of-bounds fill to every gathered element);
  ``in_bounds+shared``.

``engine`` is the engine's own functions, for reference; every variant is checked against it
(max relative difference of the accelerations and density). Timed interleaved in one process.
"""

from __future__ import annotations

import argparse

import common
import jax
import jax.numpy as jnp

from jaxsph import conduction, forces, hydro, kernel, viscosity
from jaxsph.density import _corrected, _evaluate
from jaxsph.neighbours import map_blocks, minimum_image, row_values


def gather_separate(fields, idx):
    return [x[idx] for x in fields]


def gather_in_bounds(fields, idx):
    """Separate gathers that promise in-bounds indices (no negative-index fix-up, no fill)."""
    return [x.at[idx].get(mode="promise_in_bounds") for x in fields]


def gather_clip(fields, idx):
    return [jnp.take(x, idx, mode="clip") for x in fields]


def gather_packed(fields, idx):
    r = len(fields)
    pad = 8 if r <= 8 else 16
    rec = jnp.stack(list(fields) + [jnp.zeros_like(fields[0])] * (pad - r), axis=1)
    g = rec[idx]
    return [g[..., k] for k in range(r)]


def geometry(pos, mass, b, box, gather):
    """(dxs, r2, mj) of one block."""
    dim = pos.shape[1]
    own = [row_values(pos[:, k], b.rows) for k in range(dim)]
    gj = gather([pos[:, k] for k in range(dim)] + [mass], b.idx)
    dxs = [minimum_image(own[k][:, None] - gj[k], box) for k in range(dim)]
    r2 = sum(d * d for d in dxs)
    mj = jnp.where(b.mask, gj[dim], 0.0)
    return dxs, r2, mj


def density_block(b, geo, h, mass, dim):
    # the engine's summation, gathering m_j itself; the shared variants pass m_j in
    _, r2, mj = geo
    r = jnp.where(b.mask, jnp.sqrt(jnp.where(b.mask, r2, 1.0)), 0.0)
    hi, mi = row_values(h, b.rows), row_values(mass, b.rows)
    w, dwdh = kernel.w_and_dw_dh(r, hi[:, None], dim)
    rho = mi * kernel.w_self(hi, dim) + jnp.sum(mj * w, axis=1)
    drho = mi * kernel.dw_dh(0.0, hi, dim) + jnp.sum(mj * dwdh, axis=1)
    return rho, drho


def force_block(b, geo, pos, vel, mass, h, rho, f, T, P, c, params, box, gather, shared):
    """hydro_pass(use_viscosity=True, use_conduction=True) for one block."""
    dim = pos.shape[1]
    own = lambda x: row_values(x, b.rows)  # noqa: E731
    inv_h, inv_rho = 1.0 / h, 1.0 / rho
    A = hydro.pressure_factor(f, P, rho)
    per_j = [vel[:, k] for k in range(dim)] + [inv_h, A, c, rho, T, inv_rho]
    if shared:
        dxs, r2, mj = geo
        gj = gather(per_j, b.idx)
    else:
        gj = gather([pos[:, k] for k in range(dim)] + [mass] + per_j, b.idx)
        dxs = [minimum_image(row_values(pos[:, k], b.rows)[:, None] - gj[k], box)
               for k in range(dim)]  # fmt: skip
        r2 = sum(d * d for d in dxs)
        mj = jnp.where(b.mask, gj[dim], 0.0)
        gj = gj[dim + 1 :]
    vj = gj[:dim]
    inv_h_j, A_j, c_j, rho_j, T_j, inv_rho_j = gj[dim:]
    mask = b.mask
    ok = mask & (r2 > 0)
    inv_r = jnp.where(ok, jax.lax.rsqrt(jnp.where(ok, r2, 1.0)), 0.0)
    r = r2 * inv_r
    F_i = jnp.where(mask, kernel.f_grad_inv(r, own(inv_h)[:, None], dim), 0.0)
    F_j = jnp.where(mask, kernel.f_grad_inv(r, inv_h_j, dim), 0.0)
    vdotr = sum((own(vel[:, k])[:, None] - vj[k]) * dxs[k] for k in range(dim))
    coef = hydro.pair_coefficient(own(A), A_j, F_i, F_j)
    flux = hydro.velocity_flux(mj, F_i, vdotr)
    dudt = own(A) * flux
    w = viscosity.approach_speed(vdotr, inv_r)
    c_i = own(c)
    vsig_ij = viscosity.signal_velocity(c_i[:, None], c_j, w)
    interacting = (F_i < 0) | (F_j < 0)
    vsig = jnp.maximum(jnp.max(jnp.where(interacting, vsig_ij, 0.0), axis=1), 2.0 * c_i)
    pi = viscosity.viscous_pi(params.alpha, vsig_ij, w, own(rho)[:, None], rho_j)
    fbar = 0.5 * (F_i + F_j)
    coef_v = viscosity.pair_coefficient(pi, fbar)
    dudt = dudt + viscosity.heating(mj, coef_v, vdotr)
    coef = coef + coef_v
    mc = mj * coef
    acc = jnp.stack([-jnp.sum(mc * d, axis=1) for d in dxs], axis=1)
    kij = conduction.pair_conductivity(params.kappa, b.idx, b.rows)
    dcond = conduction.conduction_rate(kij, own(T), T_j, own(inv_rho), inv_rho_j, mj, fbar)
    return forces.Rates(acc, dudt, dcond, vsig, own(f) * flux)


def make_variant(cfg, params, gather, shared):
    dim = cfg.dim

    @jax.jit
    def run(s, pairs, h_d, h_f, T, P, c, f):
        geos = [geometry(s.pos, s.mass, b, cfg.box, gather) for b in pairs.blocks]
        rho, drho = map_blocks(lambda b, g: density_block(b, g, h_d, s.mass, dim), pairs, geos)
        rho, _, _ = _corrected(rho, drho, s.mass, h_d, dim, params.n_ngb, cfg.use_bias_correction)
        if not shared:
            geos = [None] * len(pairs.blocks)
        return rho, map_blocks(
            lambda b, g: force_block(b, g, s.pos, s.vel, s.mass, h_f, rho, f, T, P, c, params,
                                     cfg.box, gather, shared),
            pairs, geos,
        )  # fmt: skip

    return run


def make_engine(cfg, params):
    @jax.jit
    def run(s, pairs, h_d, h_f, T, P, c, f):
        rho, _, _ = _evaluate(h_d, s.pos, s.mass, params.n_ngb, pairs, cfg.box, cfg)
        return rho, forces.all_rates(
            pairs, s.pos, s.vel, s.mass, h_f, rho, f, T, P, c, cfg.box, params,
            use_viscosity=True, use_conduction=True,
        )  # fmt: skip

    return run


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-side", type=int, default=27)
    ap.add_argument("--blocks", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--steps", type=int, default=100, help="warm-up steps (velocities)")
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    ap.add_argument(
        "--variants",
        nargs="+",
        default=["packed", "shared", "packed+shared", "in_bounds", "clip", "in_bounds+shared"],
    )
    args = ap.parse_args(argv)
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import step_throughput as st

    dtype = jnp.float32 if args.dtype == "float32" else jnp.float64
    cfg, sim, carry, params, _ = st.build(args.n_side, 3, dtype, 64.0, args.blocks)
    compiled = st.compile_chunk(sim, carry, params, args.steps)[0]
    carry, _ = st.run_chunk(compiled, carry, params)
    s = carry.state
    h_d = s.h * 1.001  # the density pass at a predicted h, the force pass at the solved one
    fargs = (s, carry.nbrs.pairs, h_d, s.h, s.T, s.P, s.c, s.f)
    variants = {"engine": make_engine(cfg, params)}
    for name, g, sh in (
        ("separate", gather_separate, False),
        ("packed", gather_packed, False),
        ("shared", gather_separate, True),
        ("packed+shared", gather_packed, True),
        ("in_bounds", gather_in_bounds, False),
        ("clip", gather_clip, False),
        ("in_bounds+shared", gather_in_bounds, True),
    ):
        if name in args.variants or name == "separate":
            variants[name] = make_variant(cfg, params, g, sh)
    ref_rho, ref = variants["engine"](*fargs)
    for name, fn in variants.items():
        rho, r = fn(*fargs)
        ea = float(jnp.max(jnp.abs(r.acc - ref.acc)) / jnp.max(jnp.abs(ref.acc)))
        er = float(jnp.max(jnp.abs(rho - ref_rho) / ref_rho))
        ec = float(jnp.max(jnp.abs(r.dudt_cond - ref.dudt_cond)) / jnp.max(jnp.abs(ref.dudt_cond)))
        print(f"  {name:14s} vs engine: acc {ea:.1e}, rho {er:.1e}, dudt_cond {ec:.1e}")
    t = common.interleaved({k: (lambda f=f: f(*fargs)) for k, f in variants.items()},
                           repeat=args.repeat)  # fmt: skip
    n = sim.n
    layout = " + ".join(f"{r}x{k}" for r, k in sim.spec.layout(n))
    print(f"N = {n}, {args.dtype}, blocks {layout}; density sum + force pass, ms")
    base = t["separate"][0]
    for k, (best, med) in t.items():
        print(f"  {k:14s} best {1e3 * best:7.2f}  median {1e3 * med:7.2f}  "
              f"separate/this {base / best:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
