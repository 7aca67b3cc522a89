"""The host loop shared by single runs (:func:`jaxsph.engine.simulation.advance`) and ensembles
(:func:`jaxsph.engine.ensemble.advance_ensemble`): chunks to a time, the redos and the stops.

Every guarantee of a run lives here once, for one member or many:

- a chunk whose neighbour list overflowed (or reached too short) in any member is redone from
  its start for every member with a larger list, whose fresh allocation passes the memory
  guard (:func:`jaxsph.engine.memory.guard_search`, inside the engine's ``fresh_neighbours``);
- a chunk that overflows again after ``max_grows`` enlargements in a row stops the run with
  :class:`~jaxsph.engine.errors.NeighbourListError`;
- a chunk that failed in the h solve is redone up to ``retries`` times with wider lists;
- any other failure raises :class:`~jaxsph.engine.errors.SimulationError` (naming the member of an
  ensemble).

The loop sees an *engine*: an object with ``spec``, ``chunk_fn(n)``, ``grown(out, members)``,
``widened(carry, member)``, ``fresh_neighbours(carry)`` and ``batched`` (see
:class:`SingleEngine` and :class:`jaxsph.engine.ensemble.Ensemble`). Redos are deterministic, so
restarts stay bitwise equal.
"""

from __future__ import annotations

import math

import jax
import numpy as np

from jaxsph.engine import errors
from jaxsph.engine.placement import on_host
from jaxsph.engine.step import Carry, neighbour_trouble


class SingleEngine:
    """A :class:`~jaxsph.engine.simulation.Simulation` as the loop sees it (one member)."""

    batched = False

    def __init__(self, sim):
        self.sim = sim
        self.spec = sim.spec

    def chunk_fn(self, n_steps: int, donate: bool = False):
        if donate:
            return self.sim.chunk_fn(n_steps, donate=True)
        return self.sim.chunk_fn(n_steps)

    def grown(self, out: Carry, members) -> SingleEngine:
        return SingleEngine(self.sim.grown(out.nbrs, out.state))

    def widened(self, carry: Carry, member: int) -> SingleEngine:
        return SingleEngine(self.sim.widened(carry.nbrs))

    def fresh_neighbours(self, carry: Carry):
        return self.sim.fresh_neighbours(carry.state)


def chunk_length(carry: Carry, t_target: float, dt_max: float) -> int:
    """Steps per chunk that reach ``t_target`` from the earliest member at ``dt_max`` (at most
    2000)."""
    remaining = t_target - float(np.min(np.asarray(carry.state.time)))
    return max(1, min(2000, math.ceil(remaining / dt_max * (1 + 1e-9))))


def run_to(
    engine,
    carry: Carry,
    params,
    t_target: float,
    steps_per_chunk: int | None = None,
    retries: int = 2,
    max_grows: int = 8,
    donate: bool = False,
):
    """Run every member of ``carry`` to ``t_target`` with ``engine`` (see the module
    docstring); ``steps_per_chunk`` None: :func:`chunk_length` at the largest ``dt_max``.
    ``donate``: the chunks re-use the lists of the carry they are given (an engine whose
    ``chunk_fn`` takes ``donate``); a redo never reads the donated lists, it allocates fresh
    ones from the chunk's start state.
    **Returns:** ``(engine, carry)``; ``engine`` may be re-sized."""
    if steps_per_chunk is None:
        steps_per_chunk = chunk_length(carry, t_target, float(np.max(np.asarray(params.dt_max))))
    dtype = np.asarray(carry.state.time).dtype
    target = np.asarray(t_target, dtype)
    redos = grows = 0
    while bool(np.any(np.asarray(carry.state.time) < target)):  # in the run's dtype
        if donate:
            chunk = engine.chunk_fn(steps_per_chunk, donate=True)
        else:
            chunk = engine.chunk_fn(steps_per_chunk)
        out = chunk(carry, params, target)
        trouble = np.atleast_1d(np.asarray(neighbour_trouble(out.nbrs)))
        if trouble.any():
            grows += 1
            if grows > max_grows:
                _raise_runaway(engine, out, grows - 1, int(np.flatnonzero(trouble)[0]))
            engine = engine.grown(out, [int(b) for b in np.flatnonzero(trouble)])
            carry = carry._replace(nbrs=engine.fresh_neighbours(carry))
            continue
        grows = 0
        codes = np.atleast_1d(np.asarray(out.status.code))
        solve = np.flatnonzero(codes & errors.H_SOLVE)
        if solve.size and redos < retries:
            redos += 1
            engine = engine.widened(carry, int(solve[0]))
            carry = carry._replace(nbrs=engine.fresh_neighbours(carry))
            continue
        for b in np.flatnonzero(codes):
            status = on_host(_member(out, int(b), engine.batched).status)
            _named(engine, int(b), lambda s=status: errors.raise_if_failed(s))
        carry = out
    return engine, carry


def _member(carry: Carry, b: int, batched: bool) -> Carry:
    """Member ``b`` of a batched carry; the carry itself for a single run."""
    return jax.tree_util.tree_map(lambda x: x[b], carry) if batched else carry


def _named(engine, b: int, fn):
    """Run ``fn``; a :class:`~jaxsph.engine.errors.SimulationError` it raises names ensemble member
    ``b`` (and carries ``.member``)."""
    try:
        fn()
    except errors.SimulationError as err:
        if engine.batched:
            err.args = (f"ensemble member {b}: {err}",)
            err.member = b
        raise


def _raise_runaway(engine, out: Carry, grows: int, b: int):
    """Stop a run whose neighbour list overflows again and again (see :func:`run_to`)."""
    s = _member(out, b, engine.batched).state
    step, time = int(s.step), float(s.time)

    def stop():
        raise errors.NeighbourListError(
            f"the neighbour list still overflowed after {grows} enlargements (up to "
            f"{engine.spec.k_max} neighbours per particle) in the chunk ending at step {step}, "
            f"t = {time:.6g}: particles are piling up, which is a blow-up rather than a dense "
            "phase; lower dt_max or check the initial state",
            code=errors.NEIGHBOURS,
            step=step,
            time=time,
            count=0,
            particles=[],
        )

    _named(engine, b, stop)
