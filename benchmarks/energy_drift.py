"""Total-energy drift per unit time of each remaining approximation (issue 8 benchmark).

    python benchmarks/energy_drift.py [--out runs/energy_drift.json] [--t-end 0.1]
        [--cases name,name,...] [--splitting]

E = E_kin + sum m u on a one-phase van der Waals fluid (rho0 = 0.5, T = 1.5 > T_c, random
velocities of rms 0.3 per component, jittered lattice), thermostat and conduction off, fixed
Δt. The isentropic energy is conserved exactly by the continuous equations (paper Eqs. 6, 8,
with Eq. 10 the viscous terms are pairwise conservative too), so any change of E is the
integrator's (KDK, docs/equations.md §7) or one of the approximations varied here:

- the per-step linearised h solve (``h_linearised=True``, the default) against the exact
  solve (``h_linearised=False``, Newton to h_tol = 1e-12);
- in 3D, the Dehnen-Aly correction with the consistent ∂ρ/∂h (default) against Gadget-4's;
- float32 against float64;
- Δt = 1e-4 (the paper's Δt_max), 2e-4, 4e-4.

Reported per run: the slope of a least-squares line through (E(t) - E0) / M (energy per unit
mass per unit time; M = 0.5), the largest |E - E0| / M, the slope of (E - E_ref) / M against
the run that differs only in the approximation ("vs ref": what that approximation adds; the
runs start from one state and stay close over t_end) and the wall time (set-up and compile
included). ``--splitting`` adds the thermostat's splitting error against a fine-Δt
reference (2D, N = 400; with and without thermostat and conduction). Nothing is asserted.
Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

import jaxsph  # noqa: E402
from jaxsph.config import Config  # noqa: E402
from jaxsph.core.state import internal_energy_total, kinetic_energy  # noqa: E402
from jaxsph.scenes.lattice import lattice  # noqa: E402

RHO0, T_INIT, V_RMS = 0.5, 1.5, 0.3
#: dim -> (lattice side, N_ngb): 1024 particles in 2D, 2197 in 3D
SYSTEMS = {2: (32, 30), 3: (13, 40)}
EXACT = {"h_linearised": False, "h_iters": 3, "h_tol": 1e-12}

#: name -> (dim, dtype, dt, Config changes, reference case): the "vs ref" column is the
#: drift of E_case - E_ref, what the one approximation that differs adds
CASES = {
    "2d_exact": (2, "float64", 1e-4, EXACT, None),
    "2d_linearised": (2, "float64", 1e-4, {}, "2d_exact"),
    "2d_float32_exact": (2, "float32", 1e-4, EXACT, "2d_exact"),
    "2d_float32": (2, "float32", 1e-4, {}, "2d_linearised"),
    "2d_dt2e-4": (2, "float64", 2e-4, {}, "2d_linearised"),
    "2d_dt4e-4": (2, "float64", 4e-4, {}, "2d_linearised"),
    "2d_viscosity_exact": (2, "float64", 1e-4, {"viscosity": True, **EXACT}, None),
    "2d_viscosity": (2, "float64", 1e-4, {"viscosity": True}, "2d_viscosity_exact"),
    "3d_exact": (3, "float64", 1e-4, EXACT, None),
    "3d_linearised": (3, "float64", 1e-4, {}, "3d_exact"),
    "3d_exact_gadget4_dh": (3, "float64", 1e-4, {"bias_dh_consistent": False, **EXACT}, "3d_exact"),
    "3d_exact_no_correction": (3, "float64", 1e-4, {"bias_correction": False, **EXACT}, None),
}


def run_case(name, t_end, n_out=20):
    dim, dtype_name, dt, changes, _ = CASES[name]
    dtype = jnp.float32 if dtype_name == "float32" else jnp.float64
    n_side, n_ngb = SYSTEMS[dim]
    base = dict(dim=dim, n_ngb=n_ngb, T0=T_INIT, viscosity=False, conduction=False)
    cfg = Config(**{**base, "fixed_dt": True, "dt_max": dt, **changes})
    pos = lattice(n_side, dim, jitter=0.15, seed=1)
    n = len(pos)
    vel = np.random.default_rng(7).normal(0.0, V_RMS, pos.shape)
    vel -= vel.mean(axis=0)
    t0 = time.perf_counter()
    sim, carry = jaxsph.setup(cfg, pos, RHO0 / n, vel=vel, T=T_INIT, dtype=dtype)

    def energy(s):  # accumulated in float64 whatever the run's dtype
        return float(kinetic_energy(s).astype(jnp.float64)) + float(
            internal_energy_total(s).astype(jnp.float64)
        )

    mass = float(jnp.sum(carry.state.mass.astype(jnp.float64)))
    times, dE = [0.0], [0.0]
    E0 = energy(carry.state)
    for k in range(1, n_out + 1):
        sim, carry = jaxsph.advance(sim, carry, t_end * k / n_out)
        times.append(float(carry.state.time))
        dE.append((energy(carry.state) - E0) / mass)
    wall = time.perf_counter() - t0
    slope = float(np.polyfit(times, dE, 1)[0])
    return {
        "case": name,
        "dim": dim,
        "n": n,
        "n_ngb": n_ngb,
        "dtype": dtype_name,
        "dt": dt,
        "changes": changes,
        "steps": int(carry.state.step),
        "t_end": float(carry.state.time),
        "E0_per_mass": E0 / mass,
        "drift_per_mass_per_time": slope,
        "max_abs_dE_per_mass": float(np.max(np.abs(dE))),
        "dE_per_mass": dE,
        "times": times,
        "wall_s": wall,
    }


def splitting(t_end=0.04, dts=(4e-4, 2e-4, 1e-4), dt_ref=2.5e-5):
    """Thermostat splitting: max |u - u_ref|, |x - x_ref| at t_end against a dt_ref run, 2D
    N = 400, T0 = 1.3, viscosity on, conduction off/on, thermostat off/on."""
    out = []
    pos = lattice(20, 2, jitter=0.15, seed=1)
    vel = np.random.default_rng(7).normal(0.0, 0.5, pos.shape)
    vel -= vel.mean(axis=0)
    for conduction in (False, True):
        for thermostat in (False, True):
            cfg = Config(dim=2, n_ngb=30, T0=1.3, thermostat=thermostat, fixed_dt=True,
                         dt_max=dt_ref, conduction=conduction)  # fmt: skip
            sim, carry = jaxsph.setup(cfg, pos, RHO0 / len(pos), vel=vel, T=1.3)
            chunk, params = sim.chunk_fn(int(round(t_end / dt_ref)) + 1), cfg.params()
            ends = {}
            for dt in (dt_ref, *dts):
                start = carry._replace(state=carry.state._replace(dt=jnp.asarray(dt)))
                ends[dt] = chunk(start, params._replace(dt_max=jnp.asarray(dt)), t_end).state
            ref = ends[dt_ref]
            du = [float(jnp.max(jnp.abs(ends[dt].u - ref.u))) for dt in dts]
            dx = [float(jnp.max(jnp.abs(ends[dt].pos - ref.pos))) for dt in dts]
            row = {"conduction": conduction, "thermostat": thermostat, "dts": list(dts)}
            row |= {"du": du, "dx": dx, "order_u": list(np.log2(np.divide(du[:-1], du[1:])))}
            print(row, flush=True)
            out.append(row)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/energy_drift.json"))
    ap.add_argument("--t-end", type=float, default=0.1)
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    ap.add_argument("--splitting", action="store_true", help="also the thermostat splitting")
    args = ap.parse_args(argv)
    results = {}
    head = f"{'case':24s} {'N':>5s} {'dtype':7s} {'dt':>7s} {'dE/dt / M':>10s} "
    print(head + f"{'max|dE|/M':>10s} {'vs ref':>10s} {'ref':>16s} {'wall s':>6s}")
    for name in args.cases.split(","):
        r = run_case(name, args.t_end)
        ref = CASES[name][4]
        r["reference"] = ref
        r["drift_vs_reference"] = None
        if ref in results and np.allclose(results[ref]["times"], r["times"], rtol=1e-6):
            diff = np.asarray(r["dE_per_mass"]) - np.asarray(results[ref]["dE_per_mass"])
            r["drift_vs_reference"] = float(np.polyfit(r["times"], diff, 1)[0])
        results[name] = r
        vs = "" if r["drift_vs_reference"] is None else f"{r['drift_vs_reference']:10.2e}"
        print(
            f"{name:24s} {r['n']:5d} {r['dtype']:7s} {r['dt']:7.0e} "
            f"{r['drift_per_mass_per_time']:10.2e} {r['max_abs_dE_per_mass']:10.2e} "
            f"{vs:>10s} {ref or '':>16s} {r['wall_s']:6.1f}",
            flush=True,
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"rho0": RHO0, "T": T_INIT, "v_rms": V_RMS, "t_end": args.t_end}
    doc = {"setup": meta, "runs": list(results.values())}
    if args.splitting:
        doc["splitting"] = splitting()
    args.out.write_text(json.dumps(doc, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
