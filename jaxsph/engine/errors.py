"""Run-time failure reporting: error codes set inside jit, decoded on the host."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

NAN = 1
DENSITY = 2
TEMPERATURE = 4
H_SOLVE = 8
TIMESTEP = 16
DT_FORCED = 64
SUPPORT = 128

MESSAGES = {
    NAN: "NaN or Inf in the particle state",
    DENSITY: "density reached 1/b (van der Waals excluded volume)",
    TEMPERATURE: "temperature fell to <= 0 (u <= u_min)",
    H_SOLVE: "smoothing-length iteration did not converge",
    TIMESTEP: "timestep collapsed below dt_min",
    DT_FORCED: (
        "the forced step dt_max (fixed_dt) exceeds the Eq. 13 criteria by more than "
        "dt_overshoot; lower dt_max, raise dt_overshoot or drop fixed_dt"
    ),
    SUPPORT: (
        "a kernel support (h, or cohesion_range h with the cohesion option) reached half the "
        "box, where the minimum image misses pairs; use more particles, a smaller n_ngb or "
        "a smaller cohesion_range"
    ),
}

N_REPORTED = 5


class Status(NamedTuple):
    """Failure record carried through the scan (code 0: healthy).

    On failure the step is not committed: the carried state is the last good one.
    """

    code: jnp.ndarray
    step: jnp.ndarray
    time: jnp.ndarray
    count: jnp.ndarray
    first: jnp.ndarray

    @staticmethod
    def healthy(dtype=jnp.float64) -> Status:
        return Status(
            code=jnp.zeros((), jnp.int32),
            step=jnp.zeros((), jnp.int32),
            time=jnp.zeros((), dtype),
            count=jnp.zeros((), jnp.int32),
            first=jnp.full((N_REPORTED,), -1, jnp.int32),
        )


class SimulationError(RuntimeError):
    """A run stopped by a numerical failure; names the step, time and particles."""

    def __init__(self, message, *, code, step, time, count, particles):
        super().__init__(message)
        self.code, self.step, self.time = code, step, time
        self.count, self.particles = count, particles


def raise_if_failed(status: Status) -> None:
    """Raise :class:`SimulationError` on the host if ``status`` records a failure."""
    code = int(status.code)
    if code == 0:
        return
    first = [int(i) for i in np.asarray(status.first) if i >= 0]
    what = "; ".join(m for c, m in MESSAGES.items() if code & c)
    msg = (
        f"run stopped at step {int(status.step)}, t = {float(status.time):.6g}: {what} "
        f"({int(status.count)} particles, first {first})"
    )
    raise SimulationError(
        msg,
        code=code,
        step=int(status.step),
        time=float(status.time),
        count=int(status.count),
        particles=first,
    )


#: Not a :class:`Status` code: the neighbour list overflowed or its reach became too short
#: (reported by :class:`NeighbourListError`; the host driver grows the list and redoes a chunk).
NEIGHBOURS = 32


class NeighbourListError(SimulationError):
    """A pure run stopped because its neighbour list overflowed or became too short; rerun
    with a larger one (:meth:`~jaxsph.engine.simulation.Simulation.regrown`)."""


def raise_if_neighbour_trouble(overflow, cutoff_short, step, time) -> None:
    """Raise :class:`NeighbourListError` on the host if ``overflow`` or ``cutoff_short``."""
    overflow, short = bool(overflow), bool(cutoff_short)
    if not (overflow or short):
        return
    what = "overflowed" if overflow else "became too short (an h reached its cap)"
    if overflow and short:
        what = "overflowed and became too short"
    msg = (
        f"the neighbour list {what} at step {int(step)}, t = {float(time):.6g}; the steps "
        "after it were skipped. Rerun with a larger list: sim, start = sim.regrown(out, start)"
    )
    raise NeighbourListError(
        msg, code=NEIGHBOURS, step=int(step), time=float(time), count=0, particles=[]
    )
