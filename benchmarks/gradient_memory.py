"""Memory and time of reverse-mode gradients through long runs, and the gradient horizon.

    python benchmarks/gradient_memory.py --out runs/gradmem [--n-side 32] [--steps 100 1000 10000]
        [--horizon-steps 10 30 100 300 1000 3000] [--skip-memory] [--skip-horizon]

**Memory table.** 2D, n_side^2 particles (1,024 by default) in a supercritical state
(T = T0 = 1.5 > T_c, rho0 = 0.5, thermostat, conduction and viscosity on) with a *fixed*
Δt = 1e-4, so that every case runs the same steps. For each number of steps, in a fresh
subprocess each: the forward run (``jaxsph.rollout(..., levels=0)``, the plain scan
of ``run_steps``) and ``jax.grad`` of E_kin at the end with respect to (κ, α, T0) through the
checkpointed rollout (``levels=2``; ``levels=3`` too at >= 10,000 steps). Reported: compile
and run wall time, XLA's compiled memory analysis (temporaries + arguments + outputs of the
compiled program) and the subprocess's peak RSS (``ru_maxrss``; includes compilation). The
un-checkpointed gradient (``levels=0``) is compiled only, for its memory estimate.

**Gradient horizon.** A spinodal state (T0 = 0.8, rho0 = 0.5, thermostat on, adaptive Δt,
400 particles): d/d(κ, α, T0) of E_kin(t), of the sigmoid-weighted liquid and vapour mean
temperatures at t and of the time integral of var(ρ) up to t, for several rollout lengths.
Computed by chaining the vector-Jacobian products of one compiled piece of ``--piece`` steps
backwards from each horizon (one compilation for all horizons).

Writes ``gradient_memory.json`` and ``gradient_memory.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np


def _jax():
    import jax

    jax.config.update("jax_enable_x64", True)
    return jax


# ---------------------------------------------------------------------------------------------
# one memory case (run in its own subprocess)


def _memory_system(n_side: int):
    import jaxsph
    from jaxsph.config import Config
    from jaxsph.scenes.lattice import lattice

    pos = lattice(n_side, 2, jitter=0.15, seed=3)
    n = len(pos)
    vel = np.random.default_rng(4).normal(0.0, 0.2, pos.shape)
    vel -= vel.mean(axis=0)
    cfg = Config(dim=2, n_ngb=24, T0=1.5, thermostat=True, fixed_dt=True, dt_max=1e-4)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / n, vel=vel, T=1.5)
    return cfg, sim, carry


def _analysis(compiled) -> dict:
    m = compiled.memory_analysis()
    if m is None:
        return {}
    keys = ("temp_size_in_bytes", "argument_size_in_bytes", "output_size_in_bytes")
    out = {k: int(getattr(m, k, 0) or 0) for k in keys}
    out["total_bytes"] = sum(out.values())
    return out


def case(mode: str, n_steps: int, n_side: int, levels: int) -> dict:
    jax = _jax()
    import jax.numpy as jnp

    from jaxsph.core.state import kinetic_energy
    from jaxsph.engine.differentiable import rollout

    cfg, sim, carry = _memory_system(n_side)
    p0 = cfg.params()
    theta = jnp.array([p0.kappa, p0.alpha, p0.T0])

    def run(th, lev):
        out = rollout(
            sim, carry, p0._replace(kappa=th[0], alpha=th[1], T0=th[2]), n_steps, levels=lev
        )
        return out

    if mode == "forward":

        def fn(th):
            out = run(th, 0)
            return kinetic_energy(out.state), out.status.code, out.nbrs.overflow

    else:

        def fn(th):
            return jax.value_and_grad(lambda t: kinetic_energy(run(t, levels).state))(th)

    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(theta).compile()
    t_compile = time.perf_counter() - t0
    rec = {"mode": mode, "steps": n_steps, "levels": levels, "n": sim.n, "compile_s": t_compile}
    rec.update(_analysis(compiled))
    if mode != "compile-only":
        t0 = time.perf_counter()
        res = jax.block_until_ready(compiled(theta))
        rec["run_s"] = time.perf_counter() - t0
        if mode == "forward":
            rec["healthy"] = int(res[1]) == 0 and not bool(res[2])
            rec["E_kin"] = float(res[0])
        else:
            rec["E_kin"] = float(res[0])
            rec["grad"] = [float(g) for g in res[1]]
    rec["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return rec


def _subprocess(args: list[str], timeout: float) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--case", *args]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout:.0f} s"}
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    if res.returncode != 0 or not lines:
        return {"error": (res.stderr or res.stdout).strip().splitlines()[-1:]}
    return json.loads(lines[-1])


# ---------------------------------------------------------------------------------------------
# gradient horizon


def horizon(horizons: list[int], piece: int, n_side: int) -> list[dict]:
    jax = _jax()
    import jax.numpy as jnp

    import jaxsph
    from jaxsph.config import Config
    from jaxsph.core.state import kinetic_energy
    from jaxsph.engine.differentiable import trajectory
    from jaxsph.scenes.lattice import lattice

    pos = lattice(n_side, 2, jitter=0.15, seed=5)
    n = len(pos)
    cfg = Config(dim=2, n_ngb=24, T0=0.8, thermostat=True, dt_max=2e-3)
    sim, carry = jaxsph.setup(cfg, pos, 0.5 / n, T=0.8)
    # size the neighbour list for the whole run first (demixing changes the counts): the host
    # driver grows it on overflow; the pure rollout then starts from fresh lists of that size
    sim, _ = jaxsph.advance(sim, carry, 1.2 * max(horizons) * cfg.dt_max)
    carry = carry._replace(nbrs=sim.fresh_neighbours(carry.state))
    p0 = cfg.params()
    names = ("kappa", "alpha", "T0")

    def var_rho(s, p):
        return jnp.var(s.rho)

    def piece_fn(c, p):
        return trajectory(sim, c, p, piece, levels=1, integrand=var_rho)[:2]

    fwd = jax.jit(piece_fn)

    def state_obs(c):
        s = c.state
        w = jax.nn.sigmoid((s.rho - 2.0 / 3.0) / 0.05)
        t_liq = jnp.sum(w * s.T) / jnp.sum(w)
        t_vap = jnp.sum((1 - w) * s.T) / jnp.sum(1 - w)
        return jnp.stack([kinetic_energy(s), t_liq, t_vap])

    obs_names = ("E_kin", "T_liq", "T_vap", "int_var_rho")
    leaves, treedef = jax.tree.flatten(carry)
    is_float = [jnp.issubdtype(x.dtype, jnp.inexact) for x in leaves]

    def split(c):
        ls = jax.tree.leaves(c)
        return (
            [x for x, f in zip(ls, is_float, strict=True) if f],
            [x for x, f in zip(ls, is_float, strict=True) if not f],
        )

    def merge(fl, il):
        fl, il = iter(fl), iter(il)
        return jax.tree.unflatten(treedef, [next(fl) if f else next(il) for f in is_float])

    @jax.jit
    def back(fl, il, p, ct_f, ct_i):
        def f(fl_, p_):
            out, integral = piece_fn(merge(fl_, il), p_)
            return (split(out)[0], integral)

        _, vjp = jax.vjp(f, fl, p)
        return jax.vmap(lambda a, b: vjp((a, b)))(ct_f, ct_i)

    @jax.jit
    def obs_ct(fl, il):
        _, vjp = jax.vjp(lambda fl_: jnp.append(state_obs(merge(fl_, il)), 0.0), fl)
        return jax.vmap(vjp)(jnp.eye(4))[0]

    n_max = max(horizons)
    carries, values = [carry], []
    c = carry
    t0 = time.perf_counter()
    integral = 0.0
    for _ in range(n_max // piece):
        c, val = fwd(c, p0)
        integral += float(val)
        carries.append(c)
        values.append(integral)
    t_fwd = time.perf_counter() - t0
    rows = []
    for hz in sorted(horizons):
        k = hz // piece
        ch = carries[k]
        ok = int(ch.status.code) == 0 and not bool(ch.nbrs.overflow | ch.nbrs.cutoff_short)
        ct_f = obs_ct(*split(ch))
        ct_i = jnp.array([0.0, 0.0, 0.0, 1.0])
        total = None
        t1 = time.perf_counter()
        for i in range(k - 1, -1, -1):
            ct_f, ct_p = back(*split(carries[i]), p0, ct_f, ct_i)
            total = ct_p if total is None else jax.tree.map(jnp.add, total, ct_p)
        t_back = time.perf_counter() - t1
        vals = [float(v) for v in state_obs(ch)] + [values[k - 1]]
        row = {
            "steps": hz,
            "time": float(ch.state.time),
            "healthy": ok,
            "backward_s": t_back,
            "values": dict(zip(obs_names, vals, strict=True)),
        }
        for j, on in enumerate(obs_names):
            row[on] = {nm: float(getattr(total, nm)[j]) for nm in names}
        rows.append(row)
        print(json.dumps(row), flush=True)
    rows.append({"forward_s_all_pieces": t_fwd})
    return rows


# ---------------------------------------------------------------------------------------------


def _mb(b):
    return f"{b / 2**20:,.0f}" if b else "–"


def _hardware() -> str:
    """The machine a table was measured on, in words (cores, architecture, memory)."""
    import platform

    gb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 1e9
    return f"{os.cpu_count()}-core {platform.machine()} CPU, {gb:.0f} GB"


def _markdown(mem: list[dict], hor: list[dict], args) -> str:
    out = []
    if mem:
        out += [
            f"Reverse mode through a run, 2D, {args.n_side**2} particles, fixed Δt = 1e-4, "
            "float64, T = T0 = 1.5 (thermostat, conduction, viscosity on); each case in its own "
            f"process ({_hardware()}). Memory: XLA's compiled-program analysis (temporaries + "
            "arguments + outputs) and the process peak RSS (includes compilation).",
            "",
            "| steps | run | levels | compile s | run s | XLA memory MB | peak RSS MB |",
            "|---:|---|---:|---:|---:|---:|---:|",
        ]
        for r in mem:
            if "error" in r:
                out.append(
                    f"| {r.get('steps')} | {r.get('mode')} | {r.get('levels')} | "
                    f"{r['error']} | | | |"
                )
                continue
            run_s = f"{r['run_s']:.1f}" if "run_s" in r else "not run"
            out.append(
                f"| {r['steps']:,} | {r['mode']} | {r['levels']} | {r['compile_s']:.1f} | "
                f"{run_s} | {_mb(r.get('total_bytes'))} | {_mb(r.get('peak_rss_bytes'))} |"
            )
        out.append("")
    rows = [r for r in hor if "steps" in r]
    if rows:
        out += [
            "Gradient horizon: spinodal state (T0 = 0.8, rho0 = 0.5, thermostat, adaptive Δt, "
            f"{args.horizon_side**2} particles).",
            "",
            "| steps | t | dE_kin/dκ | dE_kin/dα | dE_kin/dT0 | dT_liq/dκ | dT_vap/dκ | "
            "d∫var ρ/dκ | d∫var ρ/dα | d∫var ρ/dT0 | E_kin | healthy |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
        ]
        for r in rows:
            out.append(
                f"| {r['steps']} | {r['time']:.3g} | {r['E_kin']['kappa']:.3g} | "
                f"{r['E_kin']['alpha']:.3g} | {r['E_kin']['T0']:.3g} | "
                f"{r['T_liq']['kappa']:.3g} | {r['T_vap']['kappa']:.3g} | "
                f"{r['int_var_rho']['kappa']:.3g} | {r['int_var_rho']['alpha']:.3g} | "
                f"{r['int_var_rho']['T0']:.3g} | {r['values']['E_kin']:.3g} | "
                f"{'yes' if r['healthy'] else 'NO: stopped early, see check()'} |"
            )
        out.append("")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/gradient_memory")
    ap.add_argument("--n-side", type=int, default=32)
    ap.add_argument("--steps", type=int, nargs="*", default=[100, 1000, 10000])
    ap.add_argument("--horizon-steps", type=int, nargs="*", default=[10, 30, 100, 300, 1000, 3000])
    ap.add_argument("--horizon-side", type=int, default=20)
    ap.add_argument("--piece", type=int, default=10)
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--skip-horizon", action="store_true")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per subprocess, seconds")
    ap.add_argument("--case", nargs=4, metavar=("MODE", "STEPS", "N_SIDE", "LEVELS"))
    args = ap.parse_args(argv)
    if args.case:
        mode, steps, side, lev = args.case
        print(json.dumps(case(mode, int(steps), int(side), int(lev))), flush=True)
        return
    os.makedirs(args.out, exist_ok=True)
    mem, hor = [], []
    path = os.path.join(args.out, "gradient_memory.json")
    if os.path.exists(path):
        with open(path) as fh:
            old = json.load(fh)
        mem, hor = old.get("memory", []), old.get("horizon", [])

    def save():
        with open(path, "w") as fh:
            json.dump({"memory": mem, "horizon": hor, "n_side": args.n_side}, fh, indent=1)
        with open(os.path.join(args.out, "gradient_memory.md"), "w") as fh:
            fh.write(_markdown(mem, hor, args))

    if not args.skip_memory:
        for n_steps in args.steps:
            cases = [("forward", 0), ("reverse", 2)]
            if n_steps >= 10000:
                cases.append(("reverse", 3))
            if n_steps <= 1000:
                cases.append(("compile-only", 0))
            for mode, lev in cases:
                rec = _subprocess([mode, str(n_steps), str(args.n_side), str(lev)], args.timeout)
                rec.setdefault("mode", mode)
                rec.setdefault("steps", n_steps)
                rec.setdefault("levels", lev)
                print(json.dumps(rec), flush=True)
                mem = [
                    m
                    for m in mem
                    if (m.get("mode"), m.get("steps"), m.get("levels")) != (mode, n_steps, lev)
                ] + [rec]
                save()
    if not args.skip_horizon:
        hor = horizon(args.horizon_steps, args.piece, args.horizon_side)
        save()
    save()
    print(_markdown(mem, hor, args))


if __name__ == "__main__":
    main()
