"""Where the full-physics step spends its time: its pieces timed alone.

    python benchmarks/profile_step.py [--n-side 27] [--dim 3] [--n-ngb 64] [--dtype float32]
        [--steps 10] [--warm 100] [--repeat 20] [--trace DIR]

Each piece is the engine's own function, jitted alone and called on a realistic state (after
``--warm`` steps of the spinodal lattice of ``step_throughput.py``), timed with
``jax.block_until_ready`` in ``--repeat`` rounds that also time a compiled chunk of ``--steps``
steps (every piece once per round, best of the rounds), so a busy machine slows all alike:

- ``density``: :func:`jaxsph.physics.density.solve_h` as the step calls it (linearised: one
  summation and one Newton step, the full solve only when the linearisation is not good enough);
- ``force`` / ``force_visc`` / ``force_hydro``: :func:`jaxsph.physics.forces.all_rates` with
  viscosity and conduction / viscosity only / neither; the differences give the viscous and
  conduction shares of the pair pass;
- ``nbr_check``: :meth:`NeighbourBuilder.update` when no rebuild is due (the displacement and
  h checks), ``rebuild``: :meth:`NeighbourBuilder.rebuild` (jax-md update + compaction into row
  blocks; ``rebuild_search`` and ``rebuild_compact`` alone), charged at the measured rebuild rate;
- ``kick_drift``, ``eos`` (predicted T with the thermostat scaling, P, c) and ``finish``
  (thermostat, EOS refresh, Eq. 13 time step, failure checks);
- ``control_flow``: a chunk of null steps through the engine's conds (the scan's active test,
  the neighbour update with no rebuild due, the commit) on the real carry: what passing the
  carry through them costs;
- ``host``: what :func:`jaxsph.engine.simulation.advance` does between chunks (a chunk call whose
  steps are all skipped, the scalar reads), per step at 2000 steps per chunk.

The step itself is the compiled chunk's wall time per step; the remainder (step - sum of the
pieces) is fusion across pieces and noise.
``--trace DIR`` also writes a ``jax.profiler`` trace of one chunk.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import step_setup as st

#: steps of the control-flow chunk (its time is divided by this)
NULL_STEPS = 20

#: numba (2 threads) density + momentum over a 65-neighbour list on this CPU
NUMBA_CEILING = 6.2e8


class Timing(NamedTuple):
    best: float
    median: float
    reps: int


def bench(fn, *args, repeat: int = 20) -> Timing:
    """Best and median wall seconds of ``fn(*args)`` after one compiling call."""
    jax.block_until_ready(fn(*args))
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    return Timing(min(ts), statistics.median(ts), repeat)


def step_inputs(sim, carry, params):
    """The quantities the step feeds its pieces, computed as :func:`make_dynamic_step` does."""
    from jaxsph.engine.step import predicted_temperature
    from jaxsph.physics import eos
    from jaxsph.physics.density import solve_h

    cfg, spec = sim.cfg, sim.spec

    @jax.jit
    def prepare(carry, params):
        s = carry.state
        dt = s.dt
        dudt = s.dudt + s.dudt_cond if cfg.use_conduction else s.dudt
        vel_half = s.vel + 0.5 * dt * s.acc
        u_half = s.u + 0.5 * dt * dudt
        pos = jnp.mod(s.pos + dt * vel_half, cfg.box)
        vel_pred = vel_half + 0.5 * dt * s.acc
        u_pred = u_half + 0.5 * dt * dudt
        h_guess = s.h * jnp.exp(-dt * s.drho_dt / (s.rho * pos.shape[1]))
        h_cap = carry.nbrs.h_ref * (1.0 + spec.margin)
        h_guess = jnp.minimum(h_guess, h_cap)
        dens = solve_h(
            pos, s.mass, h_guess, carry.nbrs.hydro, cfg.box, params.n_ngb, cfg, h_cap,
            cfg.h_iters, cfg.h_extra_iters, linearised=cfg.h_linearised,
        )  # fmt: skip
        T = predicted_temperature(u_pred, s._replace(rho=dens.rho), params, cfg)
        P = eos.pressure(dens.rho, T, params.a, params.b, params.k_B)
        c = eos.sound_speed(dens.rho, T, params.a, params.b, params.k_B)
        return dict(
            pos=pos, vel_pred=vel_pred, u_pred=u_pred, h_guess=h_guess, h_cap=h_cap, dens=dens,
            T=T, P=P, c=c,
        )  # fmt: skip

    return prepare(carry, params)


#: pieces too slow to repeat every round: timed ``HEAVY_REPEAT`` times
HEAVY = ("rebuild", "rebuild_search", "rebuild_compact")
HEAVY_REPEAT = 3


def time_pieces(
    sim, carry, params, *, repeat: int = 20, which=None, extra=None
) -> dict[str, Timing]:
    """{piece: Timing} of the step's pieces at ``carry`` (``which``: a subset of the names;
    ``extra``: more {name: zero-argument callable}, e.g. a chunk of steps), timed in rounds
    (every piece once per round) so that a busy machine slows them alike."""
    fns = piece_fns(sim, carry, params, which)
    fns.update(extra or {})
    for f in fns.values():
        jax.block_until_ready(f())  # compile
    ts = {k: [] for k in fns}
    for i in range(repeat):
        for k, f in fns.items():
            if k in HEAVY and i >= HEAVY_REPEAT:
                continue
            t0 = time.perf_counter()
            jax.block_until_ready(f())
            ts[k].append(time.perf_counter() - t0)
    return {k: Timing(min(v), statistics.median(v), len(v)) for k, v in ts.items()}


def piece_fns(sim, carry, params, which=None) -> dict:
    """{piece: zero-argument jitted callable} of the step's pieces at ``carry``."""
    from jaxsph.engine import step as stepmod
    from jaxsph.engine.scan import make_chunk
    from jaxsph.neighbours.cell_search import search
    from jaxsph.physics import eos, forces
    from jaxsph.physics.density import density_sums, solve_h

    cfg, spec, builder = sim.cfg, sim.spec, sim.builder
    s, nbrs = carry.state, carry.nbrs
    x = step_inputs(sim, carry, params)
    pairs, box = nbrs.hydro, cfg.box
    want = set(which) if which else None
    out = {}

    def add(name, fn, *args):
        if want is None or name in want:
            jf = jax.jit(fn)
            out[name] = lambda jf=jf, args=args: jf(*args)

    def kick_drift(s, dt):
        vel_half = s.vel + 0.5 * dt * s.acc
        u_half = s.u + 0.5 * dt * (s.dudt + s.dudt_cond)
        pos = jnp.mod(s.pos + dt * vel_half, box)
        h_guess = s.h * jnp.exp(-dt * s.drho_dt / (s.rho * pos.shape[1]))
        return pos, vel_half, u_half, vel_half + 0.5 * dt * s.acc, h_guess

    add("kick_drift", kick_drift, s, s.dt)

    # the decision only (the cond's pass-through is in "remainder")
    add("nbr_check", builder.due, nbrs, x["pos"], x["h_guess"])
    add("rebuild", builder.rebuild, nbrs, x["pos"], x["dens"].h)
    add("recompact", builder.recompact, nbrs, x["pos"], x["dens"].h)

    def cell_search(p, h):
        return search(p, spec.radius(h), spec.grid)

    add("rebuild_search", cell_search, x["pos"], x["dens"].h)
    big = jax.jit(cell_search)(x["pos"], x["dens"].h)
    add("rebuild_compact", builder.compact, big, x["pos"], x["dens"].h)

    def density(p, m, h, prs, cap):
        return solve_h(
            p, m, h, prs, box, params.n_ngb, cfg, cap, cfg.h_iters, cfg.h_extra_iters,
            linearised=cfg.h_linearised,
        )  # fmt: skip

    add("density", density, x["pos"], s.mass, x["h_guess"], pairs, x["h_cap"])
    add(
        "density_sum",
        lambda h, p, m, prs: density_sums(h, p, m, params.n_ngb, prs, box, cfg),
        x["h_guess"],
        x["pos"],
        s.mass,
        pairs,
    )

    def eos_piece(u_pred, rho):
        T = stepmod.predicted_temperature(u_pred, s._replace(rho=rho), params, cfg)
        return (
            eos.pressure(rho, T, params.a, params.b, params.k_B),
            eos.sound_speed(rho, T, params.a, params.b, params.k_B),
        )

    add("eos", eos_piece, x["u_pred"], x["dens"].rho)
    d = x["dens"]
    fargs = (x["pos"], x["vel_pred"], s.mass, d.h, d.rho, d.f, x["T"], x["P"], x["c"], box)
    for name, visc, cond in (
        ("force", cfg.use_viscosity, cfg.use_conduction),
        ("force_visc", cfg.use_viscosity, False),
        ("force_hydro", False, False),
    ):
        add(
            name,
            lambda prs, *a, v=visc, c=cond: forces.all_rates(
                prs, *a, params, use_viscosity=v, use_conduction=c
            ),
            pairs,
            *fargs,
        )

    def finish(new_state, residual):  # the commit's lax.cond is in "remainder"
        new, dt_i = stepmod.finish_step(new_state, residual, params, cfg)
        code, bad = stepmod.failure_checks(new, residual, dt_i, params, cfg)
        return new, code, bad

    new_state = s._replace(pos=x["pos"], h=d.h, rho=d.rho, f=d.f, time=s.time + s.dt)
    add("finish", finish, new_state, d.residual)

    # the step's control flow alone: the scan's active cond, the neighbour update's cond (no
    # rebuild due), the commit's cond, on the real carry; nothing else
    def null_step(c, prm, t_target):
        nbrs = builder.update(c.nbrs, c.nbrs.ref_pos, c.nbrs.h_ref)
        new = c.state._replace(time=c.state.time + c.state.dt, step=c.state.step + 1)
        zero = jnp.zeros((), jnp.int32)
        return stepmod.commit_step(c, new, nbrs, zero, jnp.zeros(new.u.shape, bool))

    null = make_chunk(null_step, NULL_STEPS)
    add("control_flow", lambda c: null(c, params, jnp.asarray(1e9, c.state.time.dtype)), carry)
    return out


def host_between_chunks(compiled, carry, params, *, repeat: int = 20) -> Timing:
    """What :func:`jaxsph.engine.simulation.advance` does per chunk besides the steps: a chunk call
    (here with every step skipped: t_target = the current time) and the scalar reads."""
    from jaxsph.engine import errors
    from jaxsph.engine.step import neighbour_trouble

    now = carry.state.time

    def once():
        out = compiled(carry, params, now)
        _ = float(out.state.time) < float(now)  # the loop test
        bool(neighbour_trouble(out.nbrs))
        int(out.status.code)
        errors.raise_if_failed(out.status)
        return out.state.pos

    return bench(once, repeat=repeat)


def breakdown(sim, carry, params, *, repeat=20, compiled=None, steps=10, chunk_steps=2000):
    """The profile: {rows: [(name, seconds per step, note)], step_s, rebuild rate, ...}.

    The step is timed as a compiled chunk of ``steps`` steps from ``carry``, in the same
    rounds as the pieces; the rebuild rate is that chunk's (pass ``rebuild_rate`` measured
    over a longer run to :func:`rows_of` instead where it matters)."""
    if compiled is None:
        compiled = st.compile_chunk(sim, carry, params, steps)[0]
    far = jnp.asarray(1e9, carry.state.time.dtype)
    out = compiled(carry, params, far)
    k = int(out.state.step) - int(carry.state.step)
    rate = (int(out.nbrs.n_rebuilds) - int(carry.nbrs.n_rebuilds)) / k
    c_rate = (int(out.nbrs.n_compactions) - int(carry.nbrs.n_compactions)) / k
    p = time_pieces(
        sim, carry, params, repeat=repeat, extra={"chunk": lambda: compiled(carry, params, far)}
    )
    host = host_between_chunks(compiled, carry, params, repeat=repeat)
    stats = st.pair_statistics(sim, carry)
    return rows_of(p, host, stats, k, rate, chunk_steps, c_rate)


def rows_of(p, host, stats, k, rate, chunk_steps, c_rate=0.0):
    """The breakdown table from the piece timings (see :func:`breakdown`)."""
    n = stats["n"]
    real, dens_pairs, slots = stats["real_pp"] * n, stats["density_pp"] * n, stats["slots_pp"] * n

    def b(name):
        return p[name].best

    step = b("chunk") / k
    visc = b("force_visc") - b("force_hydro")
    cond = b("force") - b("force_visc")
    ctrl = b("control_flow") / NULL_STEPS
    rows = [
        ("density (h solve, linearised)", b("density"),
         f"{dens_pairs / b('density'):.3g} pairs/s (r<h_i); {slots / b('density'):.3g} slots/s"),
        ("  of which one summation", b("density_sum"), ""),
        ("force pass (all terms)", b("force"),
         f"{real / b('force'):.3g} pairs/s (r<max h); {slots / b('force'):.3g} slots/s"),
        ("  hydro (+ vsig, drho/dt)", b("force_hydro"), ""),
        ("  + viscosity", visc, "difference"),
        ("  + conduction", cond, "difference"),
        ("neighbour check", b("nbr_check"), ""),
        (f"rebuild x {rate:.3f}/step", b("rebuild") * rate,
         f"one rebuild {1e3 * b('rebuild'):.1f} ms (search {1e3 * b('rebuild_search'):.1f}, "
         f"compact {1e3 * b('rebuild_compact'):.1f})"),
        (f"re-compaction x {c_rate:.3f}/step", b("recompact") * c_rate,
         f"one re-compaction {1e3 * b('recompact'):.1f} ms (from the standing big list)"),
        ("kick/drift", b("kick_drift"), ""),
        ("EOS + predicted T", b("eos"), ""),
        ("finish (thermostat, EOS, dt, checks)", b("finish"), ""),
        ("control flow (scan + 3 conds, no work)", ctrl, f"chunk of {NULL_STEPS} null steps"),
        (f"host between chunks / {chunk_steps}", host.best / chunk_steps,
         f"{1e3 * host.best:.2f} ms per chunk"),
    ]  # fmt: skip
    counted = [t for name, t, _ in rows if not name.startswith(" ")]
    rows.append(("remainder (step - pieces)", step - sum(counted), "fusion across pieces, noise"))
    both = b("density") + b("force")
    return {
        "rows": rows,
        "step_s": step,
        "rebuild_rate": rate,
        "steps_timed": k,
        "rounds": p["chunk"].reps,
        "n": n,
        "pair_s_two_passes": (dens_pairs + real) / both,
        "pieces": {name: v._asdict() for name, v in p.items()},
        "host": host._asdict(),
    }


def print_breakdown(bd: dict) -> None:
    step = bd["step_s"]
    print(f"\nbreakdown of one step ({1e3 * step:.2f} ms: best of {bd['rounds']} chunks of "
          f"{bd['steps_timed']} steps, timed in rounds with the pieces, best of each)")  # fmt: skip
    print("| piece | ms/step | share | note |")
    print("|---|---|---|---|")
    for name, t, note in bd["rows"]:
        print(f"| {name} | {1e3 * t:.3f} | {100 * t / step:.1f}% | {note} |")
    both = bd["pair_s_two_passes"]
    share = 100 * both / NUMBA_CEILING
    print(f"density + force passes: {both:.3g} pair interactions/s = {share:.0f}% of the "
          f"numba ceiling {NUMBA_CEILING:.2g}")  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-side", type=int, default=27)
    ap.add_argument("--dim", type=int, choices=[2, 3], default=3)
    ap.add_argument("--n-ngb", type=float, default=None)
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    ap.add_argument("--steps", type=int, default=10, help="steps of the timed chunk")
    ap.add_argument("--warm", type=int, default=100, help="steps run before the profile")
    ap.add_argument("--blocks", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--trace", default=None, help="write a jax.profiler trace of one chunk here")
    args = ap.parse_args(argv)
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    dtype = jnp.float32 if args.dtype == "float32" else jnp.float64
    n_ngb = args.n_ngb or st.DEFAULT_NGB[args.dim]
    cfg, sim, carry, params, _ = st.build(args.n_side, args.dim, dtype, n_ngb, args.blocks)
    compiled, _, t_compile = st.compile_chunk(sim, carry, params, args.steps)
    warm = carry
    for _ in range(max(1, args.warm // args.steps)):
        warm, _ = st.run_chunk(compiled, warm, params)
    layout = " + ".join(f"{r}x{k}" for r, k in sim.spec.layout(sim.n))
    print(f"{jax.devices()[0].platform}, {args.dtype}, N = {sim.n}, dim {args.dim}, "
          f"n_ngb {n_ngb:g}, blocks {layout}, chunk compile {t_compile:.1f} s")  # fmt: skip
    bd = breakdown(sim, warm, params, repeat=args.repeat, compiled=compiled, steps=args.steps)
    print_breakdown(bd)
    if args.trace:
        with jax.profiler.trace(args.trace):
            st.run_chunk(compiled, warm, params)
        print(f"trace in {args.trace}")


if __name__ == "__main__":
    main()
