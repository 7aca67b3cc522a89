"""The pure, differentiable run: exactly ``n`` steps, reverse-mode memory sub-linear in ``n``.

:func:`rollout` is ``sim.run_steps`` with nested :func:`jax.checkpoint`. With ``levels = 2``
(the default) the steps are grouped into chunks of ``k ~ sqrt(n)``; the outer ``lax.scan`` over
the chunks keeps only the carry at each chunk start, and inside a chunk only the carry before
each step, so ``jax.grad`` holds ~2 sqrt(n) carries plus the internals of a single step (without
checkpointing it holds the internals of every step: ~55 MB a step at 400 particles in 2D).
The price is recomputation: every step runs forward three times (``levels + 1``) before its
backward pass. ``levels = 3`` holds ~3 n^(1/3) carries for very long runs.

Like the chunk of the host driver, a step is skipped once the carry records a failure or
neighbour-list trouble, so the returned carry is the last good state. :func:`check` turns that
into an exception on the host; traced code can test :func:`healthy`.

**Compiled-out parameters.** κ = 0 (or ``conduction=False``) compiles no conduction pass,
α = 0 (or ``viscosity=False``) no viscosity, and T0 acts only through the thermostat. The
derivative of a run with respect to such a parameter would be a silent zero, which is wrong
(the term would act at any κ > 0). :func:`rollout` therefore passes these parameters through
an identity whose JVP rule raises :class:`~jaxsph.config.ConfigError` whenever a non-zero
tangent reaches it (``jax.jvp``, ``jax.jacfwd``, ``jax.grad``, ``jax.jacrev`` alike).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxsph.config import ConfigError, Params
from jaxsph.core.batching import member
from jaxsph.core.state import State
from jaxsph.engine import errors
from jaxsph.engine.step import Carry, neighbour_trouble


def trouble(carry: Carry):
    """True (a traced bool) when the neighbour list overflowed or its reach became too short."""
    return neighbour_trouble(carry.nbrs)


def healthy(carry: Carry):
    """True (a traced bool) when no failure and no neighbour trouble was recorded."""
    return (carry.status.code == 0) & ~trouble(carry)


def check(carry: Carry, n_steps: int | None = None, *, start: Carry | None = None) -> Carry:
    """Raise on the host if a rollout did not complete; return ``carry`` otherwise.

    **Arguments:** ``carry``: the output of :func:`rollout` or :func:`trajectory` (concrete,
    not traced), or a
    batched carry of an ensemble (each member is checked, the error names the member);
    ``n_steps`` and ``start`` (optional): the requested number of steps and the input carry,
    to also check that ``carry.state.step == start.state.step + n_steps``.

    **Returns:** ``carry``. **Raises:** :class:`~jaxsph.engine.errors.SimulationError` for a
    numerical failure (the step, time and particles),
    :class:`~jaxsph.engine.errors.NeighbourListError` when the neighbour list overflowed or became
    too short (grow the simulation and rerun). A :class:`Trajectory` is checked by its
    carry and returned whole.
    """
    if isinstance(carry, Trajectory):
        check(carry.carry, n_steps, start=start)
        return carry
    if jnp.ndim(carry.status.code) > 0:  # a batched carry: each member in turn
        for b in range(carry.status.code.shape[0]):
            one = member(carry, b)
            first = None if start is None else member(start, b)
            try:
                check(one, n_steps, start=first)
            except errors.SimulationError as err:
                raise type(err)(
                    f"member {b}: {err}", code=err.code, step=err.step, time=err.time,
                    count=err.count, particles=err.particles,
                ) from None  # fmt: skip
        return carry
    errors.raise_if_failed(carry.status)
    errors.raise_if_neighbour_trouble(
        carry.nbrs.overflow, carry.nbrs.cutoff_short, carry.state.step, carry.state.time
    )
    if n_steps is not None and start is not None:
        done = int(carry.state.step) - int(start.state.step)
        if done != n_steps:
            raise errors.SimulationError(
                f"rollout took {done} of {n_steps} steps",
                code=0,
                step=int(carry.state.step),
                time=float(carry.state.time),
                count=0,
                particles=[],
            )
    return carry


# ---------------------------------------------------------------------------------------------
# compiled-out parameters


def _zero_guard(name: str, reason: str):
    """Identity on a parameter whose JVP rule refuses a non-zero tangent."""

    @jax.custom_jvp
    def ident(x):
        return x

    def jvp(primals, tangents):
        (x,), (dx,) = primals, tangents
        if not isinstance(dx, jax.custom_derivatives.SymbolicZero):
            raise ConfigError(
                f"d/d {name} is identically zero because {reason}; differentiate only with "
                f"respect to parameters whose term is compiled, or build the simulation with it "
                f"on (e.g. Config({name}=<a non-zero value>, ...))"
            )
        return x, jnp.zeros_like(x)

    ident.defjvp(jvp, symbolic_zeros=True)
    return ident


def compiled_out(cfg) -> dict[str, str]:
    """``{parameter: reason}`` for the parameters the configuration ``cfg`` compiles out."""
    out = {}
    if not cfg.use_conduction:
        why = "conduction=False" if not cfg.conduction else "kappa = 0"
        out["kappa"] = f"the conduction pass was compiled out ({why})"
    if cfg.fixed_particles or not cfg.use_viscosity:
        why = (
            "fixed_particles=True"
            if cfg.fixed_particles
            else ("viscosity=False" if not cfg.viscosity else "alpha = 0")
        )
        out["alpha"] = f"artificial viscosity was compiled out ({why})"
    if not cfg.thermostat:
        out["T0"] = "T0 acts only through the thermostat, which is off (thermostat=False)"
    if not cfg.use_berendsen:
        why = "thermostat=False" if not cfg.thermostat else "thermostat_tau is None or 0"
        out["thermostat_tau"] = f"the Berendsen relaxation was compiled out ({why})"
    if not cfg.use_quench:
        why = "thermostat=False" if not cfg.thermostat else "quench_from is None"
        for k in ("quench_from", "quench_time"):
            out[k] = f"the quench schedule was compiled out ({why})"
    return out


def guard_params(cfg, params: Params) -> Params:
    """``params`` with every compiled-out parameter behind a raising-JVP identity."""
    changes = {k: _zero_guard(k, why)(getattr(params, k)) for k, why in compiled_out(cfg).items()}
    return params._replace(**changes)


# ---------------------------------------------------------------------------------------------
# the checkpointed scan


def _chunk_sizes(n: int, levels: int, checkpoint_every: int | None) -> list[int]:
    """Steps per checkpointed block, outermost first (``levels - 1`` entries)."""
    sizes, m = [], n
    for lev in range(levels, 1, -1):
        if checkpoint_every is not None and lev == levels:
            k = checkpoint_every
        else:
            k = math.ceil(m ** ((lev - 1) / lev))
        k = max(1, min(k, m))
        sizes.append(k)
        m = k
    return sizes


class Trajectory(NamedTuple):
    """What :func:`trajectory` returns (a pytree).

    - ``carry``: the final :class:`~jaxsph.engine.step.Carry` (as :func:`rollout` returns);
    - ``integral``: the time integral of ``integrand`` over the run (None without one);
    - ``ts`` [S]: the time of each sample, taken after every ``save_every`` steps;
    - ``ys``: ``observe(state, params)`` of each sample, stacked on a leading axis [S];
    - ``ok`` [S]: whether the run was :func:`healthy` at each sample (after a failure the
      steps are skipped, so the later samples repeat the last good state).

    ``ts``, ``ys`` and ``ok`` are None without ``observe``.
    """

    carry: Carry
    integral: Any = None
    ts: Any = None
    ys: Any = None
    ok: Any = None


def rollout(
    sim,
    carry: Carry,
    params: Params,
    n_steps: int,
    *,
    checkpoint_every: int | None = None,
    levels: int = 2,
    guard: bool = True,
    integrand=None,
) -> Carry:
    """Exactly ``n_steps`` steps of ``sim`` from ``carry``; pure and differentiable in
    ``params`` (forward and reverse mode), with reverse-mode memory sub-linear in ``n_steps``.

    **Arguments:**

    - ``sim``: a :class:`~jaxsph.engine.simulation.Simulation` (its ``step`` is used);
      ``carry``: the start; ``params``: a :class:`~jaxsph.config.Params` (e.g.
      ``sim.cfg.params()``); ``n_steps``: a Python int.
    - ``levels``: checkpoint nesting. 0: no checkpointing (the plain scan of ``run_steps``);
      1: every step checkpointed (n carries kept); 2 (default): chunks of ~sqrt(n) steps, each
      chunk and each step checkpointed (~2 sqrt(n) carries); 3: ~3 n^(1/3) carries.
    - ``checkpoint_every``: steps per outermost chunk (default ceil(n^((L-1)/L))).
    - ``guard``: wrap compiled-out parameters so that differentiating with respect to them
      raises :class:`~jaxsph.config.ConfigError` (see the module docstring).

    **Returns:** the final :class:`~jaxsph.engine.step.Carry`, always (a time integral or
    samples over the run come from :func:`trajectory`). A failed step is not committed and the
    steps after a failure or after neighbour-list trouble are skipped: check
    ``carry.status.code`` and ``carry.nbrs.overflow | carry.nbrs.cutoff_short``
    (:func:`healthy`), or call :func:`check` on the host, before trusting the result.
    """
    if integrand is not None:
        raise TypeError(
            "rollout returns the final carry only: for a time integral use "
            "jaxsph.trajectory(sim, carry, params, n_steps, integrand=f).integral"
        )
    return trajectory(
        sim, carry, params, n_steps, checkpoint_every=checkpoint_every, levels=levels, guard=guard
    ).carry


def trajectory(
    sim,
    carry: Carry,
    params: Params,
    n_steps: int,
    *,
    observe: Callable[[State, Params], object] | None = None,
    save_every: int = 1,
    integrand: Callable[[State, Params], object] | None = None,
    checkpoint_every: int | None = None,
    levels: int = 2,
    guard: bool = True,
) -> Trajectory:
    """:func:`rollout` that also samples and integrates observables; returns a
    :class:`Trajectory`, whatever is asked.

    **Arguments:** those of :func:`rollout`, and

    - ``observe``: optional ``f(state, params) -> pytree``, sampled after every
      ``save_every`` steps (a Python int; ``n_steps // save_every`` samples, the remaining
      steps run after the last one). One ``lax.scan`` runs the segments, so the compile time
      does not grow with the number of samples; each segment is checkpointed as a rollout of
      ``save_every`` steps (``levels``, ``checkpoint_every``), and reverse mode keeps one carry
      per sample besides.
    - ``integrand``: optional ``f(state, params) -> pytree``; the time integral
      sum_n f(state_{n+1}) (t_{n+1} - t_n) over the run. Skipped steps add nothing (their Δt
      is 0). E.g. ``lambda s, p: jnp.var(s.rho)``.
    """
    if levels not in (0, 1, 2, 3):
        raise ValueError(f"levels = {levels!r}: allowed 0, 1, 2 or 3")
    if not (isinstance(save_every, int) and save_every >= 1):
        raise ValueError(f"save_every = {save_every!r}: allowed a whole number of steps >= 1")
    if guard:
        params = guard_params(sim.cfg, params)
    advance, acc0 = _advancer(sim, carry, params, integrand)

    def steps(n):
        if levels == 0:
            return _build(advance, n, [], False)
        return _build(advance, n, _chunk_sizes(n, levels, checkpoint_every), True)

    if observe is None:
        out, acc = steps(n_steps)((carry, acc0))
        return Trajectory(out, acc)
    n_samples, rest = divmod(n_steps, save_every)
    segment = steps(save_every)

    def sample(x, _):
        x = segment(x)
        c = x[0]
        return x, (c.state.time, observe(c.state, params), healthy(c))

    x, (ts, ys, ok) = jax.lax.scan(
        jax.checkpoint(sample, prevent_cse=False), (carry, acc0), None, length=n_samples
    )
    out, acc = steps(rest)(x)
    return Trajectory(out, acc, ts, ys, ok)


def _advancer(sim, carry: Carry, params: Params, integrand):
    """(advance, acc0): one step of ``(carry, integral)``, skipped once the carry is unhealthy,
    with the integrand's running time integral (None without one)."""
    t_target = jnp.asarray(jnp.inf, carry.state.time.dtype)
    step = sim.step

    def one(c):
        return jax.lax.cond(healthy(c), lambda x: step(x, params, t_target), lambda x: x, c)

    if integrand is None:
        return (lambda x: (one(x[0]), None)), None
    acc0 = jax.tree.map(jnp.zeros_like, integrand(carry.state, params))

    def advance(x):
        c, acc = x
        new = one(c)
        dt = new.state.time - c.state.time
        val = integrand(new.state, params)
        return new, jax.tree.map(lambda a, v: a + dt * v, acc, val)

    return advance, acc0


def _scan(fn, x, length):
    if length == 0:
        return x
    if length == 1:
        return fn(x)
    return jax.lax.scan(lambda y, _: (fn(y), None), x, None, length=length)[0]


def _build(advance, n, sizes, ckpt_step):
    """x -> x over exactly n steps, with the block sizes ``sizes`` (outermost first)."""
    inner = jax.checkpoint(advance, prevent_cse=False) if ckpt_step else advance
    if not sizes:
        return lambda x: _scan(inner, x, n)
    k, rest = sizes[0], sizes[1:]
    q, r = divmod(n, k)
    full = jax.checkpoint(_build(advance, k, rest, ckpt_step), prevent_cse=False)
    tail = jax.checkpoint(_build(advance, r, _chunk_sizes(r, len(rest) + 1, None), ckpt_step))
    return lambda x: _scan(tail, _scan(full, x, q), 1 if r else 0)


__all__ = [
    "rollout",
    "trajectory",
    "Trajectory",
    "check",
    "healthy",
    "trouble",
    "compiled_out",
    "guard_params",
]
